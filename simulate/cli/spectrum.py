"""``granular-dos simulate spectrum PACKING_DIR --xi ... --out DIR``.

From a settled packing: K (Eq. 21, or the full Hessian), B (Eq. 22, or B = K),
the undamped spectrum of K̃, all 6N damped roots (Eq. 23) at every ξ, and the
truth (ω0, ΔB̃_nn of Eq. 15, ξ_nc) beside the measured-frequencies CSVs in
invert's format. Writes into DIR:

``K.npz``, ``B.npz``; per ξ ``frequencies_xiK.csv`` (what an experiment lists)
and ``roots_xiK.csv`` (all 6N roots with class, matched mode, CSV row);
``truth.csv``, ``truth.json``; ``fig_complex_plane.png`` (Fig. 1 with the
circles of Eq. 11 and mode trajectories) and ``fig_dos.png``.

``--method kpm`` / ``arnoldi`` (large packings, :mod:`simulate.spectrum.large`):
``dos_undamped.csv`` (KPM cumulative DOS with its errors), the band's roots in
``frequencies_xiK.csv`` (arnoldi), ``truth.json`` without per-mode truth.

Exit status 0 on success, 2 on bad input (one-line message on stderr), 1 on any
other failure.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import warnings
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from invert.common.files import file_sha256
from invert.common.output import check_out, interruptible, one_line_usage_errors, publish
from invert.common.text import error_line

KNOWN_UNITS = ("rad/s", "Hz", "kHz", "MHz")
PROG = "granular-dos simulate spectrum"
#: The command recorded in the output folder's marker (:mod:`invert.common.output`).
COMMAND = "simulate spectrum"


def get_parser() -> argparse.ArgumentParser:
    """The argument parser of ``granular-dos simulate spectrum``."""
    from invert.cli.common import (
        add_standard_options,
        add_threads_option,
        add_xi_unit_option,
        exit_status_text,
    )

    p = argparse.ArgumentParser(
        prog=PROG,
        description="K, B, undamped and damped spectra of a settled packing, with the truth "
                    "and the measured-frequencies CSVs (Johnson, Hu & Makse 2015, Sec. III). "
                    "The damped spectra are quick; the mode trajectories of the complex-plane "
                    "figure (--trajectories, followed through critical damping) are the slow "
                    "part: --trajectories 0 or --no-figures skips them.",
        epilog="example: granular-dos simulate spectrum packing314 --xi 0.0008 0.08 0.4 "
               "--unit kHz --out spectrum314   (2*pi*xi in ms). " + exit_status_text())
    p.add_argument("packing", metavar="PACKING_DIR",
                   help="folder with packing.npz and packing.json")
    p.add_argument("--xi", type=float, nargs="+", default=None,
                   help="damping parameters, in --xi-unit (default 2*pi*xi in ms, as the paper); "
                        "each > 0 and xi at most 1000 s, at most 100 of them; required except "
                        "with --method kpm")
    add_xi_unit_option(p, dest="xi_form")
    p.add_argument("--damping", choices=("eq22", "proportional"), default="eq22",
                   help="B of Eq. 22 (default) or B = K exactly")
    p.add_argument("--mean-over", choices=("all", "pairs"), default="all",
                   help="contacts in <k^N> of Eq. 22: all incl. walls (default) or pairs")
    p.add_argument("--full-hessian", action="store_true",
                   help="add the pre-stress term -(F/r)(I - nn) to K")
    p.add_argument("--all-roots", action="store_true",
                   help="write all 6N roots to the measured CSVs (default: 4th-quadrant "
                        "member of each pair and every overdamped root, zero roots left out)")
    p.add_argument("--unit", choices=KNOWN_UNITS, default="rad/s",
                   help="unit of the measured CSVs: rad/s (omega) or Hz/kHz/MHz (f)")
    p.add_argument("--no-match", action="store_true",
                   help="skip the damped eigenvectors and the root-mode matching (faster)")
    p.add_argument("--xi-nc-modes", default="",
                   help="modes whose actual xi_nc is found by continuation: 'all' or "
                        "comma-separated indices (default: none, first-order values)")
    p.add_argument("--trajectories", type=int, default=3,
                   help="number of mode trajectories in the complex-plane figure (default 3); "
                        "following them is the slow part of a run, done last (0 skips it)")
    p.add_argument("--no-figures", action="store_true", help="write no figures")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.add_argument("--out", required=True,
                   help="output folder: new, empty, or an earlier output of this command "
                        "(replaced); never PACKING_DIR, the current folder or a parent of "
                        "either")
    p.add_argument("--force", action="store_true",
                   help="replace a non-empty folder granular-dos did not write for this "
                        "command (only once the new output is complete)")
    g = p.add_argument_group("large packings (simulate.spectrum.large)")
    g.add_argument("--method", choices=("auto", "dense", "kpm", "arnoldi"), default="auto",
                   help="dense: all roots and the per-mode truth; kpm: undamped DOS by the "
                        "kernel polynomial method (no --xi); arnoldi: KPM DOS + the damped roots "
                        "of --band by shift-invert windows; auto (default): dense up to 2000 "
                        "spheres, else kpm or arnoldi")
    g.add_argument("--band", type=float, nargs=2, metavar=("LO", "HI"), default=None,
                   help="arnoldi: roots with LO <= |omega| <= HI, in the unit of --unit")
    g.add_argument("--im-floor", type=float, default=None,
                   help="arnoldi: cover only Im omega >= this (< 0, unit of --unit); default: "
                        "the proven bound Im omega >= -xi c |omega|^2 / 2, c = max b_c/k_c, "
                        "which needs slow windows far from the roots")
    g.add_argument("--moments", type=int, default=256,
                   help="KPM Chebyshev moments (resolution ~ pi/moments of the band; default 256)")
    g.add_argument("--vectors", type=int, default=16,
                   help="KPM random vectors (statistical error ~ vectors^-1/2; default 16)")
    g.add_argument("--seed", type=int, default=0, help="seed of the random vectors (default 0)")
    g.add_argument("--windows", type=int, default=4,
                   help="arnoldi: windows of the first round (more are added until the band "
                        "is covered; default 4)")
    g.add_argument("--window-roots", type=int, default=40,
                   help="arnoldi: roots per window (default 40)")
    g.add_argument("--workers", type=int, default=1,
                   help="arnoldi: local processes for the windows (default 1)")
    g.add_argument("--scheduler", default=None,
                   help="arnoldi: address of a dask.distributed scheduler for the windows")
    add_threads_option(p)
    add_standard_options(p)
    return one_line_usage_errors(p)


def _parse_modes(spec: str, nonzero: np.ndarray) -> np.ndarray:
    spec = spec.strip()
    if not spec:
        return np.zeros(0, dtype=int)
    if spec == "all":
        return nonzero.copy()
    try:
        modes = np.array([int(s) for s in spec.split(",") if s.strip()], dtype=int)
    except ValueError:
        raise ValueError(f"--xi-nc-modes: {spec!r} is not 'all' or a list of integers") from None
    bad = [int(m) for m in modes if m not in set(nonzero.tolist())]
    if bad:
        raise ValueError(f"--xi-nc-modes: modes {bad[:5]} are near-zero or out of range")
    return modes


def run(args: argparse.Namespace) -> dict:
    """Do the work of the command (raises ValueError on bad input).

    Parameters
    ----------
    args : argparse.Namespace
        Parsed arguments of :func:`get_parser`.

    Returns
    -------
    dict
        The content of truth.json.
    """
    from tqdm.auto import tqdm

    import simulate
    from invert.cli.common import critical_damping_warning, progress_enabled
    from simulate.packing.result import Packing, software_versions
    from simulate.spectrum.large import choose_method
    from simulate.spectrum.matrices import (
        damping_matrix,
        mass_normalise,
        mean_stiffness,
        save_matrix,
        stiffness_matrix,
    )
    from simulate.spectrum.solvers import (
        AXIS_RTOL,
        NULL_RTOL,
        ZERO_OMEGA_RTOL,
        ZERO_RTOL,
        DampedSolver,
        prestress_effect,
        undamped,
        xi_to_seconds,
    )
    from simulate.spectrum.truth import match_roots, mode_truth, write_spectrum_files

    progress = progress_enabled(getattr(args, "quiet", False) or args.no_progress)
    try:
        xis = xi_to_seconds(args.xi if args.xi is not None else [], args.xi_form)
    except ValueError as exc:
        raise ValueError(f"--xi: {exc}") from None
    if args.trajectories < 0:
        raise ValueError(f"--trajectories must be >= 0, got {args.trajectories}")
    from simulate.limits import check_memory, check_xi_seconds

    check_xi_seconds(list(xis), allow_zero=True)
    folder = Path(args.packing)
    pk = Packing.load(folder)
    pk.require_converged()
    method = choose_method(args.method, pk.n, args.xi is not None, args.band is not None)
    if method != "dense":
        _check_large_args(args, method)
    else:
        check_memory(pk.n, f"PACKING_DIR {folder}")
    out = Path(args.out)
    protect = [folder / "packing.npz", folder / "packing.json"]
    check_out(out, command=COMMAND, force=args.force, protect=protect)

    t0 = time.perf_counter()
    n, masses, contacts = pk.n, pk.masses, pk.contacts
    K = stiffness_matrix(contacts, n, full_hessian=args.full_hessian)
    B = damping_matrix(contacts, n, law=args.damping, mean_over=args.mean_over,
                       full_hessian=args.full_hessian)
    if method != "dense":
        def build_large(tmp: Path) -> dict:
            save_matrix(tmp / "K.npz", K)
            save_matrix(tmp / "B.npz", B)
            doc = _run_large(args, method, tmp, folder, pk, K, B, xis)
            doc["elapsed_s"] = time.perf_counter() - t0
            return doc

        return publish(out, build_large, command=COMMAND, version=simulate.__version__,
                       force=args.force, protect=protect)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", RuntimeWarning)
        und = undamped(K, masses, B=B, vectors=True)
    Bt = mass_normalise(B, masses)
    xi_nc_modes = _parse_modes(args.xi_nc_modes, und.nonzero)
    truth = mode_truth(und, Bt, continuation=xi_nc_modes, K=K, B=B, masses=masses,
                       progress=progress)
    solver = DampedSolver.from_matrices(K, B, masses)
    spectra, matches = [], []
    for xi in tqdm(xis, desc="damped spectra", unit="xi", leave=False, disable=not progress):
        spec = solver.solve(float(xi), vectors=not args.no_match)
        matches.append(None if args.no_match else match_roots(und, spec))
        spectra.append(spec if args.no_match else _drop_vectors(spec))
    effect = prestress_effect(contacts, masses).summary()
    unit, quantity = (args.unit, "omega") if args.unit == "rad/s" else (args.unit, "f")

    static = {
        "packing": {"path": str(folder.resolve()), "n_spheres": n,
                    "sha256": {p.name: file_sha256(p) for p in protect},
                    "rattlers_packing_rule": [int(r) for r in np.flatnonzero(pk.rattlers)]},
        "matrices": {"K": "K.npz", "B": "B.npz", "order": "x0, y0, z0, x1, ...",
                     "unit": "N/m", "stiffness": "Eq. 21 k n n"
                     + (" + pre-stress -(F/r)(I - n n) (pairs; none at walls)"
                        if args.full_hessian else ""),
                     "full_hessian": bool(args.full_hessian), "damping_law": args.damping,
                     "mean_over": args.mean_over,
                     "kbar": mean_stiffness(contacts, mean_over=args.mean_over)
                     if args.damping == "eq22" else None},
        "prestress_effect_on_omega0": {**effect, "meaning": "relative change of ranked omega0 "
                                       "when -(F/r)(I - n n) is added to K of Eq. 21"},
        "thresholds": {"zero_rtol_omega0_sq": ZERO_RTOL, "zero_omega_rtol": ZERO_OMEGA_RTOL,
                       "omega_ref": und.omega_ref, "axis_rtol": AXIS_RTOL,
                       "null_rtol": NULL_RTOL,
                       "rules": "zero: omega0^2 <= zero_rtol_omega0_sq * ||Kt||_inf, "
                                "|omega| <= zero_omega_rtol * omega_ref (omega_ref = "
                                "||Kt||_inf^1/2); overdamped: |Re w| <= axis_rtol |w|"},
        "warnings": [str(w.message) for w in caught],
        "method": "dense",
        "deflated_problem_size": solver.size,
        "xi_form_given": args.xi_form, "xi_given": [float(x) for x in args.xi],
        "measured_csv_unit": unit,
        "software": {**software_versions(), "simulate": simulate.__version__},
        "arguments": {k: v for k, v in vars(args).items()},
    }
    side = critical_damping_warning([s.counts() for s in spectra], [s.xi for s in spectra],
                                    args.xi_form)
    if side:
        static["warnings"].append(side)

    def meta(trajs: list) -> dict:
        return {**static, "trajectories": [
            {"mode": tr.mode, "omega0": tr.omega0, "xi_nc": tr.xi_nc, "lambda_n": tr.lambda_n,
             "g_n": tr.g_n} for tr in trajs]}

    def build(tmp: Path) -> dict:
        save_matrix(tmp / "K.npz", K)
        save_matrix(tmp / "B.npz", B)

        def write(trajs: list) -> dict:
            return write_spectrum_files(tmp, spectra=spectra, matches=matches, truth=truth,
                                        undamped=und, meta=meta(trajs),
                                        all_roots=args.all_roots, unit=unit,
                                        quantity=quantity)

        doc = write([])
        if not args.no_figures:
            _dos_figure(tmp, und)
            # the trajectories are the slow part: last, once everything else is written
            trajs, note = _trajectories(K, B, masses, und, args.trajectories, progress)
            if trajs:
                _merge_trajectories(truth, trajs)
                doc = write(trajs)
            _complex_plane_figure(tmp, spectra, trajs, note)
        if side:
            doc["critical_damping_warning"] = side
        doc["elapsed_s"] = time.perf_counter() - t0
        return doc

    return publish(out, build, command=COMMAND, version=simulate.__version__,
                   force=args.force, protect=protect)


def _check_large_args(args: argparse.Namespace, method: str) -> None:
    """Refuse the options the KPM / Arnoldi routes cannot honour (one clear message)."""
    asked = [name for name, on in (("--xi-nc-modes", bool(args.xi_nc_modes.strip())),
                                   ("--all-roots", args.all_roots)) if on]
    if asked:
        raise ValueError(f"{', '.join(asked)}: needs the per-mode truth, which --method "
                         f"{method} does not compute (use --method dense)")
    for name, val, lo in (("--moments", args.moments, 8), ("--vectors", args.vectors, 2),
                          ("--windows", args.windows, 1), ("--window-roots", args.window_roots, 2),
                          ("--workers", args.workers, 1)):
        if val < lo:
            raise ValueError(f"{name} must be >= {lo}, got {val}")
    if args.moments % 2:
        raise ValueError(f"--moments must be even, got {args.moments}")
    if args.band is not None and not (0 < args.band[0] < args.band[1] < np.inf):
        raise ValueError(f"--band {args.band[0]} {args.band[1]}: need 0 < LO < HI")


def _run_large(args, method, out, folder, pk, K, B, xis) -> dict:
    """The kpm / arnoldi routes (:mod:`simulate.spectrum.large`)."""
    import simulate
    from simulate.packing.result import software_versions
    from simulate.spectrum.large import damping_ratio, write_large
    from simulate.validation.executor import make_executor

    unit, quantity = (args.unit, "omega") if args.unit == "rad/s" else (args.unit, "f")
    to_rad = {"rad/s": 1.0, "Hz": 2 * np.pi, "kHz": 2e3 * np.pi, "MHz": 2e6 * np.pi}[args.unit]
    band = None if args.band is None else (args.band[0] * to_rad, args.band[1] * to_rad)
    im_floor = None if args.im_floor is None else args.im_floor * to_rad
    meta = {"packing": {"path": str(folder.resolve()), "n_spheres": pk.n,
                        "sha256": {f: file_sha256(folder / f)
                                   for f in ("packing.npz", "packing.json")}},
            "matrices": {"K": "K.npz", "B": "B.npz", "order": "x0, y0, z0, x1, ...",
                         "unit": "N/m", "full_hessian": bool(args.full_hessian),
                         "damping_law": args.damping, "mean_over": args.mean_over},
            "band_rad_s": None if band is None else list(band),
            "xi_form_given": args.xi_form,
            "xi_given": None if args.xi is None else [float(x) for x in args.xi],
            "measured_csv_unit": unit,
            "software": {**software_versions(), "simulate": simulate.__version__},
            "arguments": {k: v for k, v in vars(args).items()}}
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", RuntimeWarning)
        with make_executor(args.workers, args.scheduler) as ex:
            doc = write_large(out, K, B, pk.masses, method=method, xis=xis, band=band,
                              unit=unit, quantity=quantity, n_moments=args.moments,
                              n_vectors=args.vectors, seed=args.seed, n_windows=args.windows,
                              window_roots=args.window_roots, im_floor=im_floor,
                              ratio=damping_ratio(pk.contacts, args.damping, args.mean_over),
                              executor=ex, figures=not args.no_figures,
                              progress=not args.no_progress,
                              meta={**meta, "warnings": []})
    if caught:
        doc["warnings"] = doc.get("warnings", []) + [str(w.message) for w in caught]
    return doc


def _drop_vectors(spec):
    from dataclasses import replace

    return replace(spec, vectors=None)


def _trajectories(K, B, masses, und, n_traj: int, progress: bool) -> tuple[list, str | None]:
    """Trajectories of ``n_traj`` modes spread over the spectrum (Fig. 1's dashed lines)."""
    if not n_traj:
        return [], None
    try:
        from simulate.spectrum.trajectories import trajectories
    except ImportError:
        return [], "trajectories: simulate.spectrum.trajectories not available"
    nz = und.nonzero
    pick = nz[np.unique(np.linspace(0, nz.size - 1, n_traj + 2).round().astype(int))[1:-1]]
    return trajectories(K, B, masses, modes=[int(m) for m in pick], progress=progress), None


def _merge_trajectories(truth, trajs) -> None:
    """Put the continuation ξ_nc and λ_n of the followed modes into the truth table."""
    tab = truth.table
    for tr in trajs:
        if tr.mode is None or not tr.critical:
            continue
        row = np.flatnonzero(tab["mode"].to_numpy() == tr.mode)
        if row.size:
            tab.loc[row[0], ["xi_nc", "lambda_nc"]] = [tr.xi_nc, tr.lambda_n]
            tab.loc[row[0], "xi_nc_method"] = "continuation"


def _dos_figure(out: Path, und) -> None:
    from simulate.plots.spectrum import dos_figure, save_figure

    save_figure(dos_figure(und.omega0[und.nonzero]), out / "fig_dos.png")


def _complex_plane_figure(out: Path, spectra, trajs, note) -> None:
    from simulate.plots.spectrum import complex_plane_figure, save_figure

    paths = [tr.path() for tr in trajs]
    shown = [s.omega[s.measured()] for s in spectra]
    save_figure(complex_plane_figure(shown, [s.xi for s in spectra], trajectories=paths,
                                     note=note), out / "fig_complex_plane.png")


@interruptible(PROG)
def main(argv: Sequence[str] | None = None) -> int:
    """Run ``granular-dos simulate spectrum``.

    Parameters
    ----------
    argv : sequence of str, optional
        Arguments after ``spectrum`` (``sys.argv[1:]`` style); None: the process's.

    Returns
    -------
    int
        0 success, 2 bad input.
    """
    from invert.cli.common import limit_threads

    prog = "granular-dos simulate spectrum"
    parser = get_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:
        return int(exc.code or 0)
    try:
        with limit_threads(args.threads):
            doc = run(args)
    except (ValueError, OSError, KeyError) as exc:          # KeyError: malformed packing.json
        msg = error_line(exc)
        sys.stderr.write(f"{PROG}: error: {msg}\n")
        return 2
    except (MemoryError, ArithmeticError, RuntimeError, np.linalg.LinAlgError) as exc:
        sys.stderr.write(f"{PROG}: failed: {type(exc).__name__}: {error_line(exc)}\n")
        return 1
    except Exception as exc:  # noqa: BLE001 - the CLI's last line of defence
        if args.verbose:
            raise
        sys.stderr.write(f"{prog}: failed: {type(exc).__name__}: {error_line(exc)} (run with "
                         "--verbose for details)\n")
        return 1
    if doc.get("critical_damping_warning"):
        sys.stderr.write(f"{prog}: warning: {doc['critical_damping_warning']}\n")
    if args.quiet:
        return 0
    if not args.no_progress and doc.get("method", "dense") == "dense":
        c = [e["counts"] for e in doc["xi"]]
        sys.stdout.write(f"wrote {args.out}: {doc['n_modes']} modes, "
                         f"{len(c)} xi values, truth.json\n")
    sys.stdout.write(json.dumps({"out": str(args.out), "n_modes": doc["n_modes"],
                                 "zero_modes": doc["zero_modes"]["count"]}) + "\n")
    return 0
