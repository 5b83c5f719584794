"""``granular-dos poles SPECTRUM.csv --out DIR``: effective-mass spectrum -> poles with 1σ.

Reads one or several spectra M̃(ω) (:mod:`invert.poles.spectrum`), extracts
their poles (:mod:`invert.poles.extract`: vector fitting or AAA, clean-up of
spurious poles, model order by AICc/BIC, lmfit refinement with covariance) and
writes into DIR, built in a temporary folder and moved into place:
``poles.csv`` (a measured-frequencies CSV ``granular-dos invert`` reads as it
is), ``report.json``, ``report.md``, ``report.html`` and the figures ``fit``,
``stabilisation``, ``poles`` (one of each per dataset). The poles are the
damped frequencies of Eq. 4 of Johnson, Hu & Makse, PRE 91, 062208 (2015), in
its convention e^{-iωt}.

:func:`get_parser` builds the parser, :func:`main` runs it and returns the exit
status (0 success, 2 bad input or usage, 1 any other failure).
:func:`extract_for_invert` is the step ``granular-dos invert --spectrum`` runs.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import warnings
from collections.abc import Sequence
from dataclasses import replace
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from invert.cli.common import (
    ALL_FORMATS,
    DEFAULT_FORMATS,
    check_out,
    parse_and_run,
    parse_formats,
    publish,
)
from invert.common.errors import UsageError
from invert.common.figure_files import figure_bytes
from invert.common.files import file_sha256, write_bytes, write_text
from invert.common.jsonio import dumps_json
from invert.common.output import interruptible
from invert.common.versions import software_versions
from invert.poles.extract import extract_poles
from invert.poles.figures import make_figures
from invert.poles.rational import HAVE_AAA
from invert.poles.report import (
    build_report,
    display_units,
    format_summary,
    poles_csv,
    render_html,
    render_markdown,
)
from invert.poles.spectrum import looks_like_spectrum, read_spectrum

PROG = "granular-dos poles"
DEFAULT_OUT = "granular-dos-poles"

DESCRIPTION = """\
Extract the complex resonance frequencies (poles) of a measured effective-mass
spectrum M~(omega) of a grain-filled cup, with 1-sigma uncertainties and the
modal mass of each, and write them as a CSV that `granular-dos invert` reads.

SPECTRUM is a CSV: a frequency column (f, freq, frequency with '# unit: kHz' /
'# quantity: f', or frequency_hz, f_khz, omega_rad_s, omega), M~ as re,im (also
re_kg,im_kg or re_norm,im_norm) or abs with phase ('# phase_unit: deg|rad',
or phase_deg, phase_rad), optional 1-sigma columns re_err,im_err (or err),
an optional dataset column. The simulator's effective_mass.csv is read as
written ('# convention: exp(-iwt) ...'); e^{+iwt} data are conjugated with a
note. Method: vector fitting over a scan of model orders (or AAA with --start
aaa), removal of spurious poles (wrong half-plane, Froissart doublets,
residues below the noise; out-of-band poles kept as background), the order by
AICc (or BIC), then an lmfit refinement and its covariance."""

EPILOG = """\
examples:
  granular-dos poles effmass314/effective_mass.csv --out poles314
  granular-dos poles sweep.csv --unit kHz --phase-unit deg --max-order 30 --out p
  granular-dos invert sweep.csv --spectrum --out dos     # poles, then the inversion

exit status: 0 success; 2 bad input or usage (one line on stderr naming the
file, row, column or flag); 1 any other failure (--verbose for a traceback)."""


def get_parser() -> argparse.ArgumentParser:
    """The argument parser of ``granular-dos poles``.

    Returns
    -------
    argparse.ArgumentParser
    """
    p = argparse.ArgumentParser(prog=PROG, description=DESCRIPTION, epilog=EPILOG,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("files", nargs="+", metavar="SPECTRUM", help="CSV file(s) of M~(omega)")
    add_reading_options(p)
    add_fit_options(p)
    g = p.add_argument_group("output")
    g.add_argument("--out", "-o", default=DEFAULT_OUT, metavar="DIR",
                   help="output folder, must be new or empty [default: ./%(default)s]")
    g.add_argument("--format", "-f", action="append", metavar="LIST", dest="formats",
                   help="comma list (or repeat) of " + ",".join(ALL_FORMATS)
                        + " [default: " + ",".join(DEFAULT_FORMATS) + "]")
    g.add_argument("--force", action="store_true",
                   help="replace a non-empty DIR (only once the new one is complete)")
    v = g.add_mutually_exclusive_group()
    v.add_argument("--quiet", "-q", action="store_true", help="no summary or progress")
    v.add_argument("--verbose", "-v", action="store_true",
                   help="a traceback on unexpected failures")
    return p


def add_reading_options(p: argparse.ArgumentParser, *, with_common: bool = True) -> None:
    """The spectrum reader's flags (shared with ``granular-dos invert --spectrum``)."""
    g = p.add_argument_group("reading the spectrum (override its '# key: value' header)")
    if with_common:
        g.add_argument("--unit", metavar="UNIT",
                       help="frequency unit of a generic column: Hz, kHz, MHz or rad/s")
        g.add_argument("--quantity", choices=("f", "omega"),
                       help="f = cyclic frequency, omega = angular")
        g.add_argument("--convention", metavar="CONV",
                       help='sign convention of M~: "exp(-iwt)" (passive: Im M~ >= 0, the '
                            'default), "exp(+iwt)" or "laplace" (converted)')
        g.add_argument("--dataset", action="append", metavar="NAME", default=None,
                       help="use only this dataset (repeatable; default: all)")
    g.add_argument("--phase-unit", choices=("deg", "rad"),
                   help="unit of a 'phase' column (magnitude/phase form)")
    g.add_argument("--mass-unit", metavar="UNIT",
                   help="unit of M~ for generic columns (e.g. kg, g); reports only")


def add_fit_options(p: argparse.ArgumentParser) -> None:
    """The pole-extraction flags (shared with ``granular-dos invert --spectrum``)."""
    g = p.add_argument_group("pole extraction")
    g.add_argument("--max-order", type=int, metavar="N",
                   help="largest number of trial pole pairs scanned [default: min(40, "
                        "frequencies/5)]")
    g.add_argument("--orders", metavar="LIST",
                   help="comma list of trial orders to scan instead (e.g. 10,20,30)")
    g.add_argument("--criterion", choices=("aicc", "bic"), default="aicc",
                   help="information criterion choosing the order [default: %(default)s]")
    g.add_argument("--start", choices=("vf", "aaa"), default="vf",
                   help="vf: vector fitting over the order scan; aaa: the AAA "
                        "approximant's poles, then vector fitting [default: %(default)s]")
    g.add_argument("--snr-min", type=float, default=25.0, metavar="X",
                   help="a pole whose term has sum |t|^2/sigma^2 below X is noise "
                        "[default: %(default)s]")
    g.add_argument("--no-model-sigma", dest="model_sigma", action="store_false",
                   help="re_err/im_err from the fit covariance alone, without the model-order "
                        "term (the refits at 2-4 more pole pairs; about 2-3x faster)")


def fit_kwargs(args: argparse.Namespace) -> dict[str, Any]:
    """Keyword arguments of :func:`invert.poles.extract.extract_poles` from the flags."""
    orders = None
    if args.orders:
        try:
            orders = sorted({int(x) for x in str(args.orders).split(",") if x.strip()})
        except ValueError:
            raise UsageError(f"--orders: cannot read {args.orders!r} as a comma list of "
                             "integers") from None
        if not orders or orders[0] < 1:
            raise UsageError(f"--orders: orders must be integers >= 1, got {args.orders!r}")
    if args.max_order is not None and args.max_order < 1:
        raise UsageError(f"--max-order: must be >= 1, got {args.max_order}")
    if args.start == "aaa":
        if not HAVE_AAA:
            raise UsageError("--start aaa: needs scipy >= 1.15 (scipy.interpolate.AAA); "
                             "use --start vf")
    if not (args.snr_min >= 0 and args.snr_min < float("inf")):
        raise UsageError(f"--snr-min: must be a finite number >= 0, got {args.snr_min}")
    return {"orders": orders, "max_pairs": args.max_order, "criterion": args.criterion,
            "start": args.start, "snr_min": float(args.snr_min),
            "model_sigma": bool(args.model_sigma)}


def read_spectra(paths: Sequence[str], args: argparse.Namespace
                 ) -> tuple[list, list[dict], list[str]]:
    """Read every spectrum file.

    Returns
    -------
    spectra : list of Spectrum
        Every dataset of every file (labels made distinct with the file stem when
        several files share one).
    inputs : list of dict
        Per file: path, sha256, unit, quantity, datasets.
    notes : list of str
        The reader's warnings and notes, one line each.
    """
    spectra, inputs, notes = [], [], []
    seen: set[str] = set()
    for path in paths:
        pth = Path(path)
        if not pth.is_file():
            raise UsageError(f"{path}: cannot read input: "
                             f"{'no such file' if not pth.exists() else 'not a file'}")
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            got = read_spectrum(pth, unit=args.unit, quantity=args.quantity,
                                convention=args.convention, phase_unit=args.phase_unit,
                                mass_unit=args.mass_unit)
        for w in caught:
            text = " ".join(str(w.message).split())
            if text not in notes:
                notes.append(text)
        fixed = []
        for s in got:
            if s.name in seen:
                s = replace(s, name=f"{pth.stem}:{s.name}")
            seen.add(s.name)
            fixed.append(s)
        spectra += fixed
        inputs.append({"path": os.fspath(path), "sha256": file_sha256(pth),
                       "unit": fixed[0].unit, "quantity": fixed[0].quantity,
                       "convention": "exp(-iwt)", "n_rows": int(sum(len(s) for s in fixed)),
                       "datasets": [s.name for s in fixed], "kind": "effective-mass spectrum"})
    if getattr(args, "dataset", None):
        names = [s.name for s in spectra]
        missing = [d for d in args.dataset if d not in names]
        if missing:
            raise UsageError(f"--dataset: no dataset named {missing[0]!r} in the input "
                             f"(available: {', '.join(names)})")
        spectra = [s for s in spectra if s.name in args.dataset]
    return spectra, inputs, notes


def _slug(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in name)


def extract_all(spectra: Sequence, kw: dict[str, Any], *, progress: bool) -> list:
    """:func:`~invert.poles.extract.extract_poles` of every spectrum."""
    out = []
    for s in spectra:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            out.append(extract_poles(s, progress=progress, **kw))
    return out


def write_outputs(folder: Path, results: Sequence, report: dict, units: Any,
                  formats: Sequence[str]) -> list[str]:
    """Write poles.csv, report.json, the figures and the reports into ``folder``."""
    written: list[str] = []
    if "csv" in formats:
        write_text(folder / "poles.csv", poles_csv(results, units))
        written.append("poles.csv")
    if "json" in formats:
        write_text(folder / "report.json", dumps_json(report))
        written.append("report.json")
    images = [f for f in ("png", "svg", "pdf") if f in formats]
    png: dict[str, bytes] = {}
    names: dict[str, str] = {}
    if images or "html" in formats:
        several = len(results) > 1
        for res in results:
            for kind, fig in make_figures(res, units).items():
                key = f"{kind}_{res.spectrum.name}" if several else kind
                stem = f"{kind}_{_slug(res.spectrum.name)}" if several else kind
                for fmt in images:
                    data = figure_bytes(fig, fmt)
                    write_bytes(folder / f"{stem}.{fmt}", data)
                    written.append(f"{stem}.{fmt}")
                    if fmt == "png":
                        png[key] = data
                if "html" in formats and key not in png:
                    png[key] = figure_bytes(fig, "png")
                if images:
                    names[key] = f"{stem}.{images[0]}"
    if "md" in formats:
        write_text(folder / "report.md", render_markdown(report, units, names))
        written.append("report.md")
    if "html" in formats:
        write_text(folder / "report.html", render_html(report, units, png))
        written.append("report.html")
    return written


def settings_of(args: argparse.Namespace, kw: dict[str, Any]) -> dict[str, Any]:
    """The settings recorded in report.json."""
    return {**kw, "phase_unit": args.phase_unit, "mass_unit": args.mass_unit,
            "unit": args.unit, "quantity": args.quantity, "convention": args.convention}


def run(args: argparse.Namespace) -> int:
    """Run ``granular-dos poles`` on parsed arguments (exceptions map to exit statuses)."""
    formats = parse_formats(args.formats)
    kw = fit_kwargs(args)
    out = Path(args.out)
    check_out(out, args.force, protect=[*args.files, os.getcwd()])   # OutputError: exit 2
    spectra, inputs, notes = read_spectra(args.files, args)
    for n in notes:
        sys.stderr.write(f"{PROG}: note: {n}\n")
    progress = not args.quiet and sys.stderr.isatty()
    results = extract_all(spectra, kw, progress=progress)
    units = display_units(spectra)
    report = build_report(results, inputs=inputs, settings=settings_of(args, kw),
                          software=software_versions(), warnings=notes,
                          created=datetime.now(timezone.utc).replace(microsecond=0).isoformat())
    written = publish(out, lambda tmp: write_outputs(tmp, results, report, units, formats),
                      force=args.force)
    if not args.quiet:
        sys.stdout.write(format_summary(report, units, out=os.fspath(args.out),
                                        written=written))
    return 0


def extract_for_invert(paths: Sequence[str], args: argparse.Namespace, tmpdir: Path
                       ) -> tuple[list[str], list, dict, Any, list[str]]:
    """The pole step of ``granular-dos invert --spectrum``.

    Each spectrum file is read, its poles extracted and written as a
    measured-frequencies CSV in ``tmpdir`` for the inversion to read.

    Parameters
    ----------
    paths : sequence of str
        The spectrum files.
    args : argparse.Namespace
        ``granular-dos invert``'s arguments (with the reading and fit flags).
    tmpdir : Path
        Where the intermediate poles CSVs go.

    Returns
    -------
    mode_files : list of str
        One poles CSV per input file, in order.
    results : list of PoleResult
        Every dataset's extraction.
    report : dict
        The poles report.json dict.
    units : DisplayUnits
        The spectra's frequency units.
    notes : list of str
        The reader's notes.
    """
    kw = fit_kwargs(args)
    spectra, inputs, notes = read_spectra(paths, args)
    results = extract_all(spectra, kw, progress=False)
    units = display_units(spectra)
    files = []
    for k, inp in enumerate(inputs):
        mine = [r for r in results if r.spectrum.name in inp["datasets"]]
        if not mine:
            continue
        path = tmpdir / f"poles_{k}_{_slug(Path(inp['path']).stem)}.csv"
        write_text(path, poles_csv(mine, units))
        files.append(os.fspath(path))
    report = build_report(results, inputs=inputs, settings=settings_of(args, kw),
                          software=software_versions(), warnings=notes,
                          created=datetime.now(timezone.utc).replace(microsecond=0).isoformat())
    return files, results, report, units, notes


@interruptible(PROG)
def main(argv: Sequence[str] | None = None) -> int:
    """Run ``granular-dos poles``.

    Parameters
    ----------
    argv : sequence of str, optional
        Arguments after ``poles``; ``sys.argv[1:]`` when None.

    Returns
    -------
    int
        0 success; 2 bad input or usage; 1 any other failure.
    """
    return parse_and_run(PROG, get_parser(), argv, run)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())


class _PolesStep:
    """What ``invert --spectrum`` extracted, to be written into DIR/poles/."""

    def __init__(self, results, report, units):
        self.results, self.report, self.units = results, report, units

    def write(self, folder: Path, formats: Sequence[str]) -> list[str]:
        sub = folder / "poles"
        sub.mkdir()
        fm = tuple(f for f in formats if f != "svg" and f != "pdf") or DEFAULT_FORMATS
        return [f"poles/{n}" for n in write_outputs(sub, self.results, self.report,
                                                     self.units, fm)]


def spectrum_step(args: argparse.Namespace, read_inputs, usage_error, prog: str):
    """``granular-dos invert``'s reading step: mode files as they are, spectra via poles.

    Parameters
    ----------
    args : argparse.Namespace
        ``granular-dos invert``'s arguments.
    read_inputs : callable
        :func:`invert.cli.invert.read_inputs`.
    usage_error : type
        The invert CLI's usage-error class (exit status 2).
    prog : str
        Program name for the notes on stderr.

    Returns
    -------
    modes : ModeSet
        The modes to invert (from the files, or the poles of the spectra with σ).
    inputs : list of dict
        The inputs as report.json records them (the spectrum files, for spectra).
    step : _PolesStep or None
        The extraction, to write into DIR/poles/ (None without spectra).
    """
    kinds = [bool(args.spectrum) or (Path(f).is_file() and looks_like_spectrum(f))
             for f in args.files]
    if not any(kinds):
        modes, inputs = read_inputs(args.files, unit=args.unit, quantity=args.quantity,
                                    convention=args.convention)
        return modes, inputs, None
    if not all(kinds):
        bad = [f for f, k in zip(args.files, kinds, strict=True) if not k]
        raise usage_error(f"{bad[0]}: a list of modes given with effective-mass spectra; "
                          "invert spectra and mode lists in separate runs")
    if not args.spectrum:
        sys.stderr.write(f"{prog}: note: {', '.join(args.files)}: effective-mass spectrum "
                         "M~(omega) detected; its poles are extracted first (as `granular-dos "
                         "poles`, written to DIR/poles/) and inverted with their 1-sigma "
                         "(--spectrum says so explicitly)\n")
    try:
        with tempfile.TemporaryDirectory(prefix="granular-dos-poles-") as td:
            files, results, report, units, notes = extract_for_invert(args.files, args,
                                                                      Path(td))
            for n in notes:
                sys.stderr.write(f"{prog}: note: {n}\n")
            if not files:
                raise usage_error("no spectrum to invert")
            modes, _ = read_inputs(files, unit=None, quantity=None, convention=None)
    except UsageError as exc:
        raise usage_error(str(exc)) from None
    if sum(len(r.table()) for r in results) == 0:
        raise usage_error("no poles were found in the band of the spectra; nothing to invert")
    return modes, report["inputs"], _PolesStep(results, report, units)
