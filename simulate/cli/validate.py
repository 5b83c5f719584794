"""``granular-dos validate``: the command line of a validation run.

Parse the options → :class:`simulate.validation.params.ValidationParams` (with
the paper's preset of :func:`simulate.validation.paper.apply_paper_preset` under
``--paper``) → one library call, :func:`simulate.validation.pipeline.run_validation`
(or :func:`simulate.validation.ensemble.run_ensemble` for ``--packings K`` /
``--scheduler``) → a short summary. The run itself (Johnson, Hu & Makse, Phys.
Rev. E 91, 062208 (2015): simulate, write the measured-frequencies CSVs, invert,
compare with the truth) is described in :mod:`simulate.validation.pipeline`, its
files in docs/outputs.md.

Exit status 0 on success, 2 on bad input (one line on stderr), 1 when the
packing does not converge or on any other failure.
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import sys
from collections.abc import Sequence
from typing import Any

from invert.analysis import ESTIMATOR_CHOICES
from invert.cli.common import (
    CommandFailed,
    add_standard_options,
    add_threads_option,
    add_xi_unit_option,
    parse_and_run,
)
from invert.common.output import interruptible, one_line_usage_errors
from simulate.cli.common import add_out_options, command_parser, progress_of
from simulate.model.material import PRESETS
from simulate.packing.settle import NotConvergedError
from simulate.spectrum.large import AUTO_DENSE_MAX_SPHERES, VALIDATE_METHODS
from simulate.spectrum.ordering import ORDERINGS
from simulate.validation.ensemble import run_ensemble
from simulate.validation.paper import apply_paper_preset
from simulate.validation.params import CSV_UNITS, PAPER_TWO_PI_XI_MS, ValidationParams
from simulate.validation.pipeline import ValidationResult, run_validation

PROG = "granular-dos validate"
_FIELDS = {f.name for f in dataclasses.fields(ValidationParams)}


def _positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {v}")
    return v


def add_ensemble_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the "ensembles" group (``--packings``, ``--workers``, ``--scheduler``) to a parser.

    Adding it twice is a no-op (the options are detected).

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The parser of ``granular-dos validate``.
    """
    if "--packings" in parser._option_string_actions:
        return
    g = parser.add_argument_group(
        "ensembles", "K independent packings x the xi list, statistics over packings "
                     "(ensemble.json, ensemble.md, ensemble.html)")
    g.add_argument("--packings", type=_positive_int, default=1, metavar="K",
                   help="number of independent packings, member seeds spawned from --seed "
                        "(default 1: a single run)")
    g.add_argument("--workers", type=_positive_int, default=1, metavar="W",
                   help="local processes running the members (default 1: in this process)")
    g.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="run the members on a dask.distributed scheduler, e.g. "
                        "tcp://host:8786 (needs the optional extra 'dist')")


def get_parser() -> argparse.ArgumentParser:
    """The argument parser of ``granular-dos validate``."""
    p = command_parser(
        PROG,
        "Validation run: settle (or load) a Hertz packing, simulate its damped "
        "spectrum at each xi, write the measured-frequencies CSVs, read them back, "
        "invert them and compare with the truth (Johnson, Hu & Makse 2015).",
        "examples: granular-dos validate --paper --seed 1 --out validation; "
        "granular-dos validate --spheres 60 --radius 4e-3 --width 0.032 --length 0.032 "
        "--xi 0.0008 0.08 --out small   (2*pi*xi in ms).",
        {1: "the packing did not settle (nothing written), or any other failure"})
    p.add_argument("packing", metavar="PACKING_DIR", nargs="?", default=None,
                   help="folder with packing.npz and packing.json (default: settle one "
                        "from --spheres, --seed, ...)")
    g = p.add_argument_group("packing (when no PACKING_DIR is given)")
    g.add_argument("--spheres", type=int, default=314, help="number of spheres (default 314)")
    g.add_argument("--radius", type=float, default=1e-3, help="mean radius in m (default 1e-3)")
    g.add_argument("--width", type=float, default=None,
                   help="distance between the walls in m (default 20 radii)")
    g.add_argument("--length", type=float, default=None,
                   help="periodic length along y in m (default 20 radii)")
    g.add_argument("--material", default="glass", choices=sorted(PRESETS),
                   help="grain material preset (default glass)")
    g.add_argument("--polydispersity", type=float, default=0.0,
                   help="relative standard deviation of the radii (default 0)")
    g.add_argument("--tol", type=float, default=1e-10,
                   help="force tolerance in units of m_i g (default 1e-10)")
    p.add_argument("--seed", type=int, default=1,
                   help="seed of the packing and of the bootstrap (default 1)")
    p.add_argument("--xi", type=float, nargs="+", default=list(PAPER_TWO_PI_XI_MS),
                   help="damping levels in --xi-unit (default: the paper's 2*pi*xi = 0.0008 "
                        "0.008 0.08 0.4 0.8 1.6 ms)")
    add_xi_unit_option(p, dest="xi_form")
    p.add_argument("--damping", choices=("eq22", "proportional"), default="eq22",
                   help="B of Eq. 22 (default) or B = K exactly")
    p.add_argument("--unit", choices=CSV_UNITS, default="kHz",
                   help="unit of the written CSVs (default kHz, cyclic f as the paper)")
    p.add_argument("--estimator", choices=ESTIMATOR_CHOICES,
                   default="auto", help="estimate of xi used downstream (default auto)")
    p.add_argument("--n-boot", type=int, default=200,
                   help="bootstrap replicates of the xi fit (default 200; 0: none)")
    p.add_argument("--trajectories", type=int, default=3,
                   help="mode trajectories drawn in Fig. 1 (default 3; 0: none)")
    p.add_argument("--no-figures", action="store_true", help="write no figures")
    p.add_argument("--poles-noise", type=float, nargs="+", default=None, metavar="EPS",
                   help="also take the experimental path at each level: M~(omega) with "
                        "complex noise EPS*|M~| (e.g. 0.001 0.01 0.05), its poles by "
                        "granular-dos poles, their inversion (poles_path/; small packings)")
    p.add_argument("--poles-freq", type=int, default=1000, metavar="N",
                   help="frequencies of the pole path's M~ grid [default: %(default)s]")
    add_out_options(p)
    add_threads_option(p)
    add_standard_options(p, quiet_help="no progress bars or summary (warnings and errors still "
                                       "go to stderr)")
    p.add_argument("--paper", action="store_true",
                   help="the paper's case (314 spheres, its six damping levels, kHz material), "
                        "its claims beside ours and the animation; flags given explicitly win")
    add_ensemble_arguments(p)
    g = p.add_argument_group(
        "large packings (a band validation: simulate.spectrum.band_truth)")
    g.add_argument("--method", choices=VALIDATE_METHODS, default="auto",
                   help="dense: every mode, the full truth; arnoldi: validate the band "
                        "--band only (its undamped modes by inertia-checked shift-invert "
                        "Lanczos, its damped roots by shift-invert Arnoldi windows); auto "
                        f"(default): dense up to {AUTO_DENSE_MAX_SPHERES} spheres, else "
                        "arnoldi (then --band is required)")
    g.add_argument("--band", type=float, nargs=2, metavar=("LO", "HI"), default=None,
                   help="arnoldi: the band LO <= omega0, |omega| <= HI validated, in the "
                        "unit of --unit")
    g.add_argument("--windows", type=int, default=4,
                   help="arnoldi: windows of the first round (default 4)")
    g.add_argument("--window-roots", type=int, default=40,
                   help="arnoldi: roots per window (default 40)")
    g.add_argument("--im-floor", type=float, default=None,
                   help="arnoldi: cover only Im omega >= this (< 0, unit of --unit); default: "
                        "-min(HI, xi max B~_nn) over the band's modes (twice their first-order "
                        "depth)")
    g.add_argument("--lu-ordering", choices=ORDERINGS, default="auto",
                   help="arnoldi: fill-reducing ordering of each window's sparse LU. nd: "
                        "METIS nested dissection of the sphere graph (needs the optional "
                        "pymetis: pip install \".[large]\"); mmd: SuperLU's minimum degree; "
                        "auto (default): nd when pymetis is installed, else mmd. "
                        "validation.json records the one that ran (band.levels[].lu_ordering)")
    return one_line_usage_errors(p)


def explicit_dests(parser: argparse.ArgumentParser, argv: Sequence[str]) -> set[str]:
    """The destinations the user set on the command line (so that presets do not override them).

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The parser ``argv`` was parsed with (it is not modified).
    argv : sequence of str
        The arguments.

    Returns
    -------
    set of str
        ``dest`` names of every argument that appears in ``argv`` (with any value,
        the default included).
    """
    probe = copy.deepcopy(parser)
    for action in probe._actions:
        action.default = argparse.SUPPRESS
        action.required = False
    probe._defaults.clear()
    ns, _ = probe.parse_known_args(list(argv))
    return set(vars(ns))


def params_from_args(args: argparse.Namespace) -> ValidationParams:
    """The :class:`ValidationParams` of parsed ``granular-dos validate`` arguments.

    Parameters
    ----------
    args : argparse.Namespace
        From :func:`get_parser` (``out``, ``force``, ``threads``,
        ``verbose`` are not parameters of the run and are left out).

    Returns
    -------
    ValidationParams
    """
    return ValidationParams(**{k: v for k, v in vars(args).items() if k in _FIELDS})


def summary_lines(result: dict[str, Any]) -> list[str]:
    """The short terminal summary of a validation run: one line per damping level.

    Parameters
    ----------
    result : dict
        The ``validation.json`` dict.

    Returns
    -------
    list of str
        A heading, then per level 2πξ (ms), ξ̂/ξ − 1, the median |ω0| error of the
        under- and overdamped modes, the KS distance of the total DOS to the truth, the
        ΔB̃_nn correlation and whether the 95 % interval of ξ̂ holds the first-order ξ.
    """
    def pct(x: Any) -> str:
        return "–" if x is None else f"{100 * float(x):+.1f} %"

    def num(x: Any, f: str = ".2g") -> str:
        return "–" if x is None else format(float(x), f)

    n_true = (result.get("truth") or {}).get("n_modes")
    band = result.get("band")
    where = ""
    if band:
        lo, hi = band["range_rad_s"]
        where = (f" in the band {lo:.6g}-{hi:.6g} rad/s (a BAND validation, --method "
                 "arnoldi: nothing outside the band is compared)")
    lines = [f"{PROG}: {len(result.get('datasets', []))} damping level(s), {n_true} true modes"
             f"{where}; per level: 2πξ, ξ̂/ξ−1, median |ω0 error| under/over, KS(total DOS, "
             "truth), r(ΔB̃)"]
    for d in result.get("datasets", []):
        xi = d.get("xi") or {}
        om = d.get("omega0") or {}
        med = [((om.get(p) or {}).get("matched") or {}).get("median_abs")
               for p in ("underdamped", "overdamped")]
        ks = (d.get("dos") or {}).get("ks_total_vs_truth")
        r = (d.get("dB_nn") or {}).get("pearson")
        lines.append(f"  2πξ = {float(d['two_pi_xi_ms']):g} ms: ξ̂/ξ−1 {pct(xi.get('rel_err'))},"
                     f" ω0 err {num(med[0])}/{num(med[1])}, KS {num(ks, '.3f')}, r {num(r, '.3f')}")
    for s in result.get("skipped_levels") or []:
        lines.append(f"  2πξ = {float(s['two_pi_xi_ms']):g} ms: left out ({s['reason']})")
    return lines


@interruptible(PROG)
def main(argv: Sequence[str] | None = None) -> int:
    """Run ``granular-dos validate``.

    Parameters
    ----------
    argv : sequence of str, optional
        Arguments after ``validate``; None: ``sys.argv[1:]``.

    Returns
    -------
    int
        0 success, 2 bad input (one-line message), 1 packing not converged or another
        failure (the one handler of :func:`invert.cli.common.guarded`).
    """
    parser = get_parser()
    argv = list(sys.argv[1:] if argv is None else argv)
    return parse_and_run(PROG, parser, argv, lambda args: _run(args, parser, argv), _report)


def _run(args: argparse.Namespace, parser: argparse.ArgumentParser, argv: list[str]
         ) -> ValidationResult | None:
    """Options → parameters → the library call; None for an ensemble (its folder written)."""
    progress = progress_of(args)
    try:
        params = params_from_args(args)
        if params.paper:
            params = apply_paper_preset(params, explicit_dests(parser, argv))
        if params.is_ensemble:
            run_ensemble(params, args.out, force=args.force, progress=progress)
            return None
        if params.workers > 1 and not args.quiet:
            sys.stderr.write(f"{PROG}: note: --workers {params.workers} has no effect on a "
                             "single packing (--packings 1); it runs in this process\n")
        return run_validation(params, args.out, force=args.force, progress=progress)
    except NotConvergedError as exc:
        sys.stderr.write(f"{PROG}: {exc}; nothing written\n")
        raise CommandFailed(1) from None


def _report(args: argparse.Namespace, run: ValidationResult | None) -> int:
    """The notes, warnings and summary of a finished run."""
    if run is None:
        if not args.quiet:
            sys.stdout.write(f"wrote {args.out}\n")
        return 0
    result = run.to_json()
    if not args.quiet:
        for note in run.notes:
            sys.stderr.write(f"{PROG}: note: {note}\n")
    for text in run.spectrum_warnings:
        sys.stderr.write(f"{PROG}: warning: {text}\n")
    if not args.quiet:
        sys.stdout.write("\n".join(summary_lines(result)) + "\n")
        tg = (result.get("heavy_damping") or {}).get("targets")
        if tg:
            def pf(v: Any) -> str:
                return "–" if v is None else ("pass" if v else "FAIL")
            sys.stdout.write(
                f"heavy damping (validation.md, 'Heavy damping'): recommended not worse than "
                f"the median-xi_n baseline {pf(tg['overall'].get('not_worse_than_baseline'))}, "
                f"oracle gap <= 0.01 {pf(tg['overall'].get('gap_ok'))}, collapse "
                f"{pf(tg['collapse'].get('pass'))}\n")
        sys.stdout.write(f"wrote {args.out}/validation.json, validation.md, "
                         "validation.html (all the numbers)\n")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
