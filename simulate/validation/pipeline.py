"""A validation run: simulate → measured-frequencies CSV → invert → compare with the truth.

A validation run of the whole method of Johnson, Hu & Makse, Phys. Rev. E 91,
062208 (2015), on synthetic data whose answer is known:

1. a packing of frictionless Hertz spheres under gravity (Sec. III, Eqs. 19-20)
   is settled (:func:`simulate.packing.settle.settle`) or loaded;
2. the spectrum stage (:func:`simulate.spectrum.build.build_spectrum`, the same
   code as ``granular-dos simulate spectrum``) builds K (Eq. 21) and B (Eq. 22, or
   B = K), solves Eq. 23 at every ξ and WRITES the measured-frequencies CSVs a
   user would bring, with the truth beside them (``truth.csv``: ω0 and
   ΔB̃_nn of Eq. 15 per undamped mode; ``roots_xiK.csv``: which undamped mode
   each listed root belongs to);
3. those CSV files are READ back with :func:`invert.io.read_modes` and inverted
   with :func:`invert.analysis.analyze` (ξ from the circle of Eq. 11, ω0 from
   Eqs. 18 and 25, ΔB̃_nn from Eq. 17, the DOS of Figs. 2-4);
4. the result is compared with the truth, per damping level
   (:mod:`simulate.validation.compare`):

   * ξ: the recovered ξ against the simulated one. With Eq. 22 damping the
     circle's ξ is an effective one: to first order (Eq. 6) each mode lies on
     the circle of ξ_n = ξ B̃_nn/ω_n0², so the run also reports the
     distribution of these true ξ_n (all modes, and the modes underdamped at
     that ξ: median, p05/p16/p84/p95), the same estimator run on the
     first-order roots (ξ_eff), and checks that the 95 % interval of ξ̂
     overlaps the p16–p84 band and contains ξ_eff. With B = K (Eq. 8) ξ must
     be recovered to rounding;
   * ω0 per mode, matched through the root ↔ mode map of the spectrum stage
     (eigenvector overlap) and, independent of that map, by sorting within
     each class; median and largest relative errors for underdamped (Eq. 18,
     error O(ΔB²)) and overdamped (Eq. 25, error O(ΔB)) modes apart;
   * ΔB̃_nn deduced (Eq. 17) against the true ẽ_n0ᵀ ΔB̃ ẽ_n0 (Eq. 15):
     correlation and errors relative to ω_n0²;
   * the DOS: KS and L1 distances (L1 of the normalised histograms on common
     bins: 0 same, 2 disjoint) of each level's counted ω0 to the true ω0, in
     total and per class (true class: both damped roots of the mode, through
     the root ↔ mode map), and the largest pairwise KS distance between levels
     (the collapse of Fig. 4);
   * ΔB̃_nn against the truth re-expressed at ξ̂: RMS error, and the fractions
     of deduced and of true values inside the bounds of Fig. 6 at ξ̂;
   * counts: zero modes are left out of the CSVs; each undamped mode must be
     counted once (one ``−`` root per overdamped pair);
   * heavy damping (:mod:`simulate.validation.heavy_damping`, ``heavy_damping`` in
     validation.json, ``heavy_damping.csv``): KS and L1 of the total DOS for
     every ξ estimator, the median-ξ_n baseline and the best single ξ (oracle),
     the oracle gap, the collapse across levels and the targets, pass/fail.

5. ``validation.json`` (numbers, SI), ``validation.md`` and the self-contained
   ``validation.html`` (the same tables for people, kHz and 2πξ in ms;
   :mod:`simulate.validation.report`) and the paper's Figs. 1-6 redrawn from the
   inverted data plus two truth-comparison figures
   (:mod:`simulate.plots.validation`); with ``--paper`` the paper's claims
   beside ours and the animation (:mod:`simulate.validation.paper`). ``--packings K``
   or ``--scheduler`` run an ensemble instead (:mod:`simulate.validation.ensemble`).

Output folder (built in a temporary folder beside ``--out``, then renamed)::

    validation.json  validation.md  validation.html  comparison.csv  heavy_damping.csv
    fig1_complex_plane.png ... fig6_deviation.png  fig_truth.png  fig_degradation.png
    animation.gif (--paper)
    packing/    packing.npz, packing.json (when settled here; truth.json names it
                relative, ../packing)
    spectrum/   K.npz, B.npz, frequencies_xiK.csv, roots_xiK.csv, truth.csv, truth.json
    inversion/  modes.csv, dos.csv (the inversion's per-mode table and DOS)

``method="arnoldi"`` (``--method arnoldi --band LO HI``, and ``auto`` above
:data:`simulate.spectrum.large.AUTO_DENSE_MAX_SPHERES` spheres) is a band validation:
step 2 computes the truth of the band only (:mod:`simulate.spectrum.band_truth`: the
band's undamped modes by inertia-checked shift-invert Lanczos, ΔB̃_nn of Eq. 15, the
band's damped roots by shift-invert Arnoldi windows with eigenvectors and the root ↔
mode map) and writes the same files restricted to the band; steps 3-5 are unchanged and
compare the band alone (``band`` in validation.json says what was and was not compared).

The library call is :func:`run_validation` (``granular-dos validate`` is
:mod:`simulate.cli.validate`: its options → :class:`ValidationParams` → this
call); the files are described in docs/outputs.md.
"""

from __future__ import annotations

import json
import os
import time
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from tqdm.auto import tqdm

from invert.analysis import Analysis, analyze
from invert.common.errors import InputError, ParameterError, UsageError
from invert.common.files import file_sha256, write_text
from invert.common.jsonio import jsonable
from invert.common.output import check_out, publish
from invert.common.versions import __version__
from invert.io import read_modes
from invert.io.columns import DOS_COLUMNS, MODES_COLUMNS
from invert.modes import ModeSet, classify
from invert.report import table_csv
from invert.xi import MIN_MODES
from simulate.packing.params import PackingParams
from simulate.packing.result import Packing, shallow_bed_note
from simulate.packing.settle import settle
from simulate.plots.validation import make_validation_figures
from simulate.spectrum.band_truth import BandModes
from simulate.spectrum.build import SpectrumParams, band_truth_spectrum, build_spectrum
from simulate.spectrum.matrices import load_matrix
from simulate.spectrum.trajectories import trajectories
from simulate.validation.compare import DatasetComparison, compare_dataset
from simulate.validation.heavy_damping import exact_numbers, heavy_damping_measures, level_rows
from simulate.validation.paper import paper_extras
from simulate.validation.params import PAPER_TWO_PI_XI_MS, ValidationParams
from simulate.validation.poles import poles_stage
from simulate.validation.report import render_html, render_markdown

__all__ = ["COMMAND", "PAPER_TWO_PI_XI_MS", "SCHEMA", "ValidationParams", "ValidationResult",
           "run_validation"]

#: The command recorded in the output folder's marker (:mod:`invert.common.output`).
COMMAND = "validate"
SCHEMA = "granular-dos/validation/1"


# --------------------------------------------------------------------------- the result


@dataclass(frozen=True)
class ValidationResult:
    """What a validation run produced (its files are in ``out``).

    Attributes
    ----------
    out : pathlib.Path
        The output folder.
    params : ValidationParams
        The parameters the run used.
    comparisons : tuple of DatasetComparison
        One per inverted damping level: the per-mode rows of ``comparison.csv``
        and the level's entry of ``validation.json`` (SI units).
    analysis : invert.analysis.Analysis
        The inversion of the measured-frequencies CSVs.
    truth : pandas.DataFrame
        ``spectrum/truth.csv``: ω0 (rad/s), B̃_nn and ΔB̃_nn ((rad/s)²) per mode.
    notes : tuple of str
        Remarks for the user (e.g. a shallow bed), not warnings.
    document : dict
        The content of ``validation.json`` (:meth:`to_json`).
    """

    out: Path
    params: ValidationParams
    comparisons: tuple[DatasetComparison, ...]
    analysis: Analysis
    truth: pd.DataFrame
    notes: tuple[str, ...]
    document: dict

    def to_json(self) -> dict:
        """The content of ``validation.json`` (a plain, JSON-ready dict; SI units)."""
        return self.document

    @property
    def datasets(self) -> dict[str, dict]:
        """Per inverted level name, its entry of ``validation.json`` (``xi``, ``dos``, ...)."""
        return {c.name: c.summary for c in self.comparisons}

    @property
    def spectrum_warnings(self) -> list[str]:
        """The spectrum stage's warnings (e.g. modes near critical damping)."""
        return list(self.document.get("spectrum_warnings") or [])


# --------------------------------------------------------------------------- stages


def _settle_packing(params: ValidationParams, folder: Path, progress: bool) -> str:
    """Settle the run's packing into ``folder``; the shallow-bed note ('' when none)."""
    pp = PackingParams.from_options(spheres=params.spheres, material=params.material,
                                    radius=params.radius, width=params.width,
                                    length=params.length, polydispersity=params.polydispersity,
                                    seed=params.seed, tol=params.tol)
    packing = settle(pp, progress=progress)
    folder.mkdir()
    packing.write_files(folder)
    return shallow_bed_note(packing)


def _spectrum(params: ValidationParams, method: str, packing_dir: Path, out: Path,
              progress: bool) -> tuple[dict, BandModes | None]:
    """The spectrum stage into ``out``: ``granular-dos simulate spectrum``'s library call
    (dense), or the band's truth and roots (arnoldi, :mod:`simulate.spectrum.band_truth`)."""
    if method == "arnoldi":
        arguments = {"method": "arnoldi", "band": list(params.band), "unit": params.unit,
                     "xi": list(params.xi), "xi_form": params.xi_form,
                     "damping": params.damping, "windows": params.windows,
                     "window_roots": params.window_roots, "seed": params.seed,
                     "im_floor": params.im_floor, "lu_ordering": params.lu_ordering}
        return band_truth_spectrum(packing_dir, out, xi=params.xi, xi_form=params.xi_form,
                                   damping=params.damping, unit=params.unit, band=params.band,
                                   windows=params.windows, window_roots=params.window_roots,
                                   seed=params.seed, progress=progress, arguments=arguments,
                                   im_floor=params.im_floor, lu_ordering=params.lu_ordering)
    sp = SpectrumParams(xi=params.xi, xi_form=params.xi_form, damping=params.damping,
                        unit=params.unit, no_figures=True, no_progress=params.quiet,
                        method="dense")
    return build_spectrum(sp, packing_dir, out, progress=progress), None


def _band_entry(doc: dict, truth: pd.DataFrame) -> dict:
    """validation.json's ``band``: what a band validation compared, and what it did not."""
    b = doc["band"]
    return {
        "range_rad_s": b["band_rad_s"], "given": doc.get("band_given"),
        "unit": doc.get("band_unit"), "n_modes": int(len(truth)),
        "first_mode_index": b["first_mode_index"],
        "n_modes_below_band": b["n_modes_below_band"],
        "count_check": {"inertia_count": b["inertia_count"], "found": b["n_modes"],
                        "how": b["count_check"]},
        "truth_route": b["truth_route"],
        "im_floor_given": (doc.get("arguments") or {}).get("im_floor"),
        "lu_ordering_given": (doc.get("arguments") or {}).get("lu_ordering", "auto"),
        "levels": [{k: lev[k] for k in ("xi", "n_roots", "modes_without_root",
                                        "overdamped_modes_one_root", "roots_from_outside",
                                        "im_floor_rad_s", "im_floor_rule", "lu_ordering")}
                   | {"covered": lev["windows"]["covered"],
                      "n_windows": lev["windows"]["n_windows"]}
                   for lev in doc["band_levels"]],
        "compared": "within the band only: xi (circle fit of the band's roots), omega0 and "
                    "dB_nn per mode through the root-mode map, the DOS of the band's roots "
                    "against the true omega0 of the band's modes",
        "not_compared": "modes outside the band; the DOS outside the band; roots of the "
                        "band's modes that left it (counted in levels, modes_without_root)",
        "xi_nc": {"truth_csv": "first order, 2 omega0 / B~_nn, for every band mode (as the "
                               "dense validation's truth.csv)",
                  "continuation": "the modes followed for Fig. 1 (--trajectories), from the "
                                  "band's own eigenvectors (Eq. 7; no diagonalisation): "
                                  "validation.json trajectories.xi_nc"},
    }


def _usable_underdamped(ms: Any) -> int:
    """Underdamped modes of one read-back CSV that the circle fit of ξ can use."""
    code = classify(ms).code
    return int(np.count_nonzero((code == 0) & (ms.partner < 0)))


def _read_inversion(spec_dir: Path, doc: dict):
    """Read every measured-frequencies CSV back with invert.io.read_modes; one ModeSet.

    A damping level with fewer underdamped modes than the fit of ξ needs
    (:data:`invert.xi.MIN_MODES`) cannot be inverted without being told ξ; it
    is left out of the inversion and listed in ``skipped`` (never handed the truth).

    Returns
    -------
    modes : ModeSet
        The invertible levels, one dataset each.
    inputs : list of dict
        One entry per CSV read (file, sha256, unit, ...).
    skipped : list of dict
        ``dataset``, ``two_pi_xi_ms``, ``file``, ``reason`` of every level left out.

    Raises
    ------
    ValueError
        When no level can be inverted.
    """
    parts, inputs, skipped = [], [], []
    for e in doc["xi"]:
        path = spec_dir / e["file"]
        ms = read_modes(path)
        inputs.append({"file": f"spectrum/{e['file']}", "sha256": file_sha256(path),
                       "unit": ms.unit, "quantity": ms.quantity, "convention": ms.convention,
                       "n_rows": len(ms), "datasets": ms.names})
        n_ud = _usable_underdamped(ms)
        if n_ud < MIN_MODES["xi"]:
            skipped.append({
                "dataset": e["dataset"], "two_pi_xi_ms": 2e3 * np.pi * float(e["xi"]),
                "file": f"spectrum/{e['file']}",
                "reason": f"{n_ud} underdamped mode(s): the circle fit of ξ needs at least "
                          f"{MIN_MODES['xi']}, and the inversion is not told ξ"})
            continue
        parts.append(ms)
    if not parts:
        files = ", ".join(str(spec_dir / e["file"]) for e in doc["xi"])
        raise ParameterError(f"no damping level can be inverted: {files}: each has fewer than "
                             f"{MIN_MODES['xi']} underdamped modes for the circle fit of ξ (give "
                             "smaller --xi values)")
    modes = ModeSet.concat(parts)
    return modes, inputs, skipped



def run_validation(params: ValidationParams, out: str | os.PathLike, *, force: bool = False,
                   progress: bool = True) -> ValidationResult:
    """Do one validation run into ``out`` (built in a temporary folder beside it, then renamed).

    Parameters
    ----------
    params : ValidationParams
        What to simulate, invert and compare (``params.check()`` is called first).
        An ensemble (``packings`` > 1 or a ``scheduler``) is
        :func:`simulate.validation.ensemble.run_ensemble`.
    out : path-like
        The output folder: new, empty, or an earlier output of ``validate``
        (replaced); never the input packing folder, the current folder or a parent.
    force : bool, optional
        Replace a non-empty folder granular-dos did not write for this command
        (only once the new output is complete).
    progress : bool, optional
        Show tqdm progress bars (default True).

    Returns
    -------
    ValidationResult
        ``to_json()`` is the content of ``validation.json``.

    Raises
    ------
    ValueError
        Bad parameters (:class:`simulate.validation.params.ParameterError`, naming
        the option) or input files (also :class:`invert.io.InputError`).
    simulate.packing.settle.NotConvergedError
        The packing did not settle (nothing written).
    """
    if params.is_ensemble:
        raise ParameterError(f"--packings {params.packings} / --scheduler: an ensemble is run by "
                             "simulate.validation.ensemble.run_ensemble, not run_validation")
    params.check()
    loaded = None if params.packing is None else Packing.load(params.packing)
    n_spheres = params.spheres if loaded is None else loaded.n
    # a periodic cell (simulate packing --container periodic) has no walls and no gravity:
    # the same pipeline, its zero modes the three free translations (and the rattlers)
    container = "periodic" if loaded is not None and loaded.periodic else "box"
    method = params.resolved_method(n_spheres)
    check_out(out, command=COMMAND, force=force, protect=params.input_files())
    t_start = time.perf_counter()
    out = Path(out)
    stages = ["packing", "spectrum", "inversion", "comparison", "heavy_damping"]
    paper = bool(params.paper)
    if paper:
        stages.append("paper")
    if not params.no_figures:
        stages.append("figures")
    timing: dict[str, float] = {}
    bar = tqdm(total=len(stages), desc="validate", unit="stage", disable=not progress,
               leave=False)
    tmps: list[Path] = []
    notes: list[str] = []

    def build(tmp: Path) -> ValidationResult:
        tmps.append(tmp)

        def stage(name: str) -> float:
            bar.set_postfix_str(name)
            return time.perf_counter()

        t0 = stage("packing")
        if params.packing is None:
            note = _settle_packing(params, tmp / "packing", progress)
            if note:
                notes.append(note)
            packing_dir, packing_src = tmp / "packing", "settled"
        else:
            packing_dir, packing_src = Path(params.packing), "loaded"
        # the packing's own seed (placement, radii): a loaded packing's is not --seed
        packing_info = {"source": packing_src, "container": container,
                        "seed": params.seed if loaded is None else int(loaded.params.seed),
                        "path": "packing" if packing_src == "settled" else str(packing_dir),
                        "sha256": {f: file_sha256(packing_dir / f)
                                   for f in ("packing.npz", "packing.json")}}
        timing["packing"] = time.perf_counter() - t0
        bar.update()

        t0 = stage("spectrum")
        spec_dir = tmp / "spectrum"
        spec_dir.mkdir()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            doc, band = _spectrum(params, method, packing_dir, spec_dir, progress)
        doc = _relocate_truth_json(spec_dir, doc, tmp, out, settled=packing_src == "settled")
        timing["spectrum"] = time.perf_counter() - t0
        bar.update()

        t0 = stage("inversion")
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            modes, inputs, skipped = _read_inversion(spec_dir, doc)
            analysis = analyze(modes, estimator=params.estimator, n_boot=params.n_boot,
                               seed=params.seed, progress=progress)
        messages = list(dict.fromkeys(
            " ".join(str(w.message).replace(str(tmp), str(out)).split()) for w in caught
            if issubclass(w.category, UserWarning)))
        inv_dir = tmp / "inversion"
        inv_dir.mkdir()
        write_text(inv_dir / "modes.csv", table_csv(analysis.table, MODES_COLUMNS))
        write_text(inv_dir / "dos.csv", table_csv(analysis.dos, DOS_COLUMNS))
        timing["inversion"] = time.perf_counter() - t0
        bar.update()

        t0 = stage("comparison")
        truth = pd.read_csv(spec_dir / "truth.csv")
        comps = []
        left_out = {d["dataset"] for d in skipped}
        for e in doc["xi"]:
            if e["dataset"] in left_out:
                continue
            roots = pd.read_csv(spec_dir / e["roots_file"])
            comp = compare_dataset(analysis.datasets[e["dataset"]], float(e["xi"]), roots,
                                   truth)
            comp.summary["csv"] = f"spectrum/{e['file']}"
            match = e.get("matching") or {}
            comp.summary["matching"] = {"method": match.get("method"),
                                        "median_overlap": match.get("median_overlap"),
                                        "n_inconsistent": match.get("n_inconsistent")}
            comp.summary["truth_root_counts"] = e["counts"]
            comps.append(comp)
        rows = pd.concat([c.rows for c in comps], ignore_index=True)
        write_text(tmp / "comparison.csv", table_csv(rows, list(rows.columns)))
        timing["comparison"] = time.perf_counter() - t0
        bar.update()
        poles_path = None
        if params.poles_noise:
            t0 = time.perf_counter()
            poles_path = poles_stage(tmp / "poles_path", packing_dir, doc["xi"],
                                     damping=params.damping, noise=list(params.poles_noise),
                                     n_freq=params.poles_freq, seed=params.seed,
                                     progress=progress)
            timing["poles_path"] = time.perf_counter() - t0

        result = {
            "schema": SCHEMA,
            "software": doc.get("software"),
            "setup": {
                "packing": {**packing_info, "n_spheres": int(doc["packing"]["n_spheres"])},
                "damping": params.damping, "xi_given": [float(x) for x in params.xi],
                "xi_form": params.xi_form, "csv_unit": params.unit,
                "estimator": params.estimator,
                "method": method,
                "paper": paper,
                "n_boot": params.n_boot, "seed": params.seed,
                "inputs": inputs,
            },
            "truth": {
                "n_modes": int(len(truth)), "zero_modes": doc["zero_modes"],
                "omega0_range": [float(truth["omega0"].min()), float(truth["omega0"].max())],
                "dB_nn_over_omega0_sq_median_abs":
                    float(np.median(np.abs(truth["dB_nn"] / truth["omega0"] ** 2))),
            },
            "datasets": [c.summary for c in comps],
            "skipped_levels": skipped,
            "collapse": analysis.collapse,
            "inversion_warnings": messages,
            "spectrum_warnings": ([doc["critical_damping_warning"]]
                                  if doc.get("critical_damping_warning") else [])
                                 + (list(doc.get("warnings") or []) if band is not None
                                    else []),
            "units": {"xi": "s", "omega0": "rad/s", "dB_nn": "(rad/s)^2",
                      "errors": "relative (dimensionless); dB_nn errors relative to omega0^2"},
            "files": {},
        }
        if band is not None:
            result["band"] = _band_entry(doc, truth)
        if poles_path is not None:
            result["poles_path"] = poles_path
            result["files"]["poles_path"] = "poles_path/summary.md"

        t0 = stage("heavy_damping")
        result["heavy_damping"] = heavy_damping_measures(
            analysis, {c.name: c.xi_true for c in comps}, truth["omega0"].to_numpy(float),
            n_boot=params.n_boot, seed=params.seed, progress=progress,
            exact=exact_numbers(result["datasets"]) if params.damping == "proportional"
            else None)
        heavy_rows = level_rows(result["heavy_damping"])
        write_text(tmp / "heavy_damping.csv", table_csv(heavy_rows, list(heavy_rows.columns)))
        timing["heavy_damping"] = time.perf_counter() - t0
        bar.update()

        if paper:
            t0 = stage("paper")
            result["paper"] = paper_extras(tmp, params, spec_dir, packing_dir, result,
                                           progress=progress)
            timing["paper"] = time.perf_counter() - t0
            bar.update()
        if not params.no_figures:
            t0 = stage("figures")
            traj = _trajectories(params, spec_dir, packing_dir, truth, result, progress,
                                 band=band)
            written = make_validation_figures(tmp, analysis, rows, truth, result,
                                              trajectories=traj)
            result["files"]["figures"] = written
            timing["figures"] = time.perf_counter() - t0
            bar.update()
        result["files"].update({"comparison": "comparison.csv",
                                "heavy_damping": "heavy_damping.csv",
                                "inversion": ["inversion/modes.csv",
                                "inversion/dos.csv"], "spectrum": "spectrum/",
                                "markdown": "validation.md", "html": "validation.html"})
        timing["total"] = time.perf_counter() - t_start
        result["timing_s"] = timing
        result = jsonable(result)
        write_text(tmp / "validation.json",
                   json.dumps(result, indent=1, allow_nan=False) + "\n")
        write_text(tmp / "validation.md", render_markdown(result))
        write_text(tmp / "validation.html", render_html(result, tmp))
        bar.close()
        return ValidationResult(out=out, params=params, comparisons=tuple(comps),
                                analysis=analysis, truth=truth, notes=tuple(notes),
                                document=result)

    try:
        return publish(out, build, command=COMMAND, version=__version__,
                       force=force, protect=params.input_files())
    except BaseException as exc:
        bar.close()
        # the files a message names were in the temporary folder, which is gone: name them
        # as they would have been in --out
        text = str(exc)
        if isinstance(exc, ValueError) and tmps and str(tmps[0]) in text:
            # bad input stays bad input (exit status 2), anything else keeps its kind
            kind = InputError if isinstance(exc, (InputError, UsageError)) else ValueError
            raise kind(text.replace(str(tmps[0]), str(out)) + " (nothing was written)") from exc
        raise


def _relocate(obj: Any, old: str, new: str) -> Any:
    """``obj`` with every string that starts with the path ``old`` re-rooted at ``new``."""
    if isinstance(obj, dict):
        return {k: _relocate(v, old, new) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_relocate(v, old, new) for v in obj]
    if isinstance(obj, str) and (obj == old or obj.startswith(old + os.sep)):
        return new + obj[len(old):]
    return obj


def _relocate_truth_json(spec_dir: Path, doc: dict, tmp: Path, out: Path, *,
                         settled: bool) -> dict:
    """Rewrite ``spectrum/truth.json`` so that it names no path of the temporary folder.

    The spectrum stage records the packing folder and its own arguments with
    absolute paths; while the run builds its output in ``tmp`` those point into
    a folder that is renamed at the end. A packing settled by the run is
    recorded relative to truth.json (``../packing``), every other path inside
    ``tmp`` as the same path inside the final ``out``.
    """
    final = str(out.resolve())
    olds = list(dict.fromkeys([str(tmp.resolve()), str(tmp)]))
    on_disk = json.loads((spec_dir / "truth.json").read_text())
    fixed = []
    for d in (on_disk, doc):
        for old in olds:
            d = _relocate(d, old, final)
        if settled and isinstance(d.get("packing"), dict):
            d["packing"] = {**d["packing"], "path": "../packing",
                            "path_relative_to": "the folder of truth.json"}
        fixed.append(d)
    write_text(spec_dir / "truth.json", json.dumps(fixed[0], indent=1) + "\n")
    return fixed[1]



def _trajectories(params: ValidationParams, spec_dir: Path, packing_dir: Path,
                  truth: pd.DataFrame, result: dict, progress: bool,
                  band: BandModes | None = None) -> list:
    """Paths ω_n(ξ) (rad/s) of ``params.trajectories`` modes for Fig. 1, or [] with a note.

    A band validation follows modes of the band, from their eigenvectors (no
    diagonalisation)."""
    if params.trajectories == 0:
        return []
    masses = Packing.load(packing_dir).masses
    K = load_matrix(spec_dir / "K.npz", 3 * masses.size)
    B = load_matrix(spec_dir / "B.npz", 3 * masses.size)
    w = truth.sort_values("omega0")
    # modes spread over the lower half of the spectrum: they reach critical damping
    # inside the xi range and stay in the frame of Fig. 1
    pick = [int(w["mode"].iloc[int(q * (len(w) - 1))]) for q in
            np.linspace(0.1, 0.5, params.trajectories)]
    extra: dict = {}
    if band is not None:
        pos = {int(m): k for k, m in enumerate(band.mode)}
        pick = list(dict.fromkeys(pick))
        inv_sqrt_m = 1.0 / np.sqrt(np.repeat(masses, 3))
        extra = {"omega0": band.omega0, "vectors": inv_sqrt_m[:, None] * band.vectors}
        local = [pos[m] for m in pick]
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            # each followed through its own critical damping to 1.5 ξ_nc (Fig. 1's dashes)
            trs = trajectories(K, B, masses, modes=local if band is not None else pick,
                               progress=progress, **extra)
    except (ValueError, RuntimeError, np.linalg.LinAlgError) as exc:
        result["trajectories"] = {"note": f"trajectories failed: {exc}"}
        return []
    result["trajectories"] = {"modes": pick, "xi_max": [float(t.xi_max) for t in trs],
                              "xi_nc": [float(t.xi_nc) for t in trs],
                              "omega0": [float(t.omega0) for t in trs]}
    return trs
