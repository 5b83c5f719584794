"""``granular-dos simulate effective-mass PACKING_DIR --xi ... --freq START:STOP:N --out DIR``.

The effective mass M̃(ω) of the grains of a settled packing in a cup driven
vertically (see :mod:`simulate.spectrum.effective_mass`; the matrices are K of Eq. 21
and B of Eq. 22 or B = K, Eq. 8), on a linear frequency grid, at one or more ξ.
``--method lanczos`` computes all frequencies at once without factorisation (see
:func:`simulate.spectrum.effective_mass.effective_mass_lanczos`), for large packings. Writes into
DIR:

``effective_mass.csv`` (``xi_s, frequency_hz, omega_rad_s, re_kg, im_kg, abs_kg,
re_norm, im_norm``, convention e^{-iωt}), ``effective_mass.json`` (inputs,
grain mass, rattler mass, timing) and ``fig_effective_mass.png``.

``--freq START:STOP:N`` is a linear grid of N frequencies from START to STOP in
the unit of ``--freq-unit`` (Hz or kHz, default kHz), e.g. ``--freq 0:5:2000``.

Exit status 0 on success, 2 on bad input (one-line message on stderr), 1 on any
other failure.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from invert.common.output import check_out, interruptible, one_line_usage_errors, publish
from invert.common.text import error_line

PROG = "granular-dos simulate effective-mass"
#: The command recorded in the output folder's marker (:mod:`invert.common.output`).
COMMAND = "simulate effective-mass"


def get_parser() -> argparse.ArgumentParser:
    """The command's argument parser.

    Returns
    -------
    argparse.ArgumentParser
        Parser of ``granular-dos simulate effective-mass``.
    """
    from invert.cli.common import (
        add_standard_options,
        add_threads_option,
        add_xi_unit_option,
        exit_status_text,
    )

    p = argparse.ArgumentParser(
        prog=PROG, description="Effective mass M~(omega) of the grains in a vertically "
        "driven cup: M~ = M_grains + w^2 1^T M (K - i w xi B - w^2 M)^-1 M 1, "
        "convention exp(-iwt) (Im M~ >= 0).",
        epilog="example: granular-dos simulate effective-mass packing314 --xi 0.008 "
               "--freq 0.1:40:2000 --out effmass314   (2*pi*xi in ms, f in kHz). "
               + exit_status_text())
    p.add_argument("packing", metavar="PACKING_DIR",
                   help="folder with packing.npz and packing.json (a converged packing)")
    p.add_argument("--xi", type=float, nargs="+", required=True,
                   help="damping parameter(s), in --xi-unit (default 2*pi*xi in ms, as the "
                        "paper)")
    add_xi_unit_option(p, dest="xi_form")
    p.add_argument("--freq", required=True, metavar="START:STOP:N",
                   help="linear frequency grid: N points (2 to 1000000) from START to STOP "
                        "(in --freq-unit, at most 1e9 Hz)")
    p.add_argument("--freq-unit", choices=("Hz", "kHz"), default="kHz",
                   help="unit of START and STOP (default kHz)")
    p.add_argument("--damping", choices=("eq22", "proportional"), default="eq22",
                   help="B of Eq. 22 (default) or B = K (Eq. 8)")
    p.add_argument("--mean-over", choices=("all", "pairs"), default="all",
                   help="contacts entering <k^N> of Eq. 22 (default all, walls included)")
    p.add_argument("--full-hessian", action="store_true",
                   help="add the pre-stress term -(F/r)(I - n n) to K")
    p.add_argument("--method", choices=("direct", "lanczos"), default="direct",
                   help="direct: one sparse LU per frequency (exact, default); lanczos: a "
                        "recursion for all frequencies at once (no factorisation, for large "
                        "packings; needs xi > 0; typically 1e-8 of max |M~|)")
    p.add_argument("--lanczos-tol", type=float, default=1e-10,
                   help="relative change between Lanczos checkpoints that stops it")
    p.add_argument("--figure-kg", action="store_true",
                   help="plot M~ in kg instead of normalised by the grain mass")
    p.add_argument("--no-figure", action="store_true", help="write no figure")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.add_argument("--out", required=True,
                   help="output folder: new, empty, or an earlier output of this command "
                        "(replaced); never PACKING_DIR, the current folder or a parent of "
                        "either")
    p.add_argument("--force", action="store_true",
                   help="replace a non-empty folder granular-dos did not write for this "
                        "command (only once the new output is complete)")
    add_threads_option(p)
    add_standard_options(p)
    return one_line_usage_errors(p)


def parse_freq(spec: str, unit: str) -> np.ndarray:
    """Parse ``START:STOP:N`` into angular frequencies.

    Parameters
    ----------
    spec : str
        ``START:STOP:N`` with START, STOP in ``unit`` and N an integer ≥ 2.
    unit : {"Hz", "kHz"}
        Unit of START and STOP.

    Returns
    -------
    ndarray of float, shape (N,)
        ω in rad/s.
    """
    from simulate.spectrum.effective_mass import frequency_grid

    parts = spec.split(":")
    if len(parts) != 3:
        raise ValueError(f"--freq {spec!r}: expected START:STOP:N, e.g. 0:5:2000")
    try:
        start, stop = float(parts[0]), float(parts[1])
        num = int(parts[2])
    except ValueError:
        raise ValueError(f"--freq {spec!r}: START and STOP must be numbers and N an "
                         "integer") from None
    from simulate.limits import MAX_FREQUENCIES, MAX_FREQUENCY_HZ

    if num > MAX_FREQUENCIES:
        raise ValueError(f"--freq {spec!r}: N must be at most {MAX_FREQUENCIES}")
    hz = {"Hz": 1.0, "kHz": 1e3}.get(unit, 1.0)
    if not (np.isfinite(stop) and abs(stop) * hz <= MAX_FREQUENCY_HZ):
        raise ValueError(f"--freq {spec!r}: STOP must be at most {MAX_FREQUENCY_HZ:g} Hz")
    try:
        return frequency_grid(start, stop, num, unit=unit)
    except ValueError as exc:
        raise ValueError(f"--freq {spec!r}: {exc}") from None


def _write_json(path: Path, doc: dict) -> None:
    from invert.common.files import write_text

    write_text(path, json.dumps(doc, indent=2) + "\n")


def _grid_warnings(xis: np.ndarray, omega: np.ndarray, unit: str) -> list[str]:
    """Say when every ξ puts the whole grid on one side of critical damping.

    With B ≈ K (Eq. 22 scales B to the mean stiffness) a mode of frequency ω is
    critically damped near ξω = 2: above 2/ξ the grid sees no resonance peaks.
    """
    w_lo = float(omega.min())
    x = np.asarray(xis, dtype=float)
    x = x[x > 0]
    if not x.size:
        return []
    read = "2*pi*xi in ms" if unit == "2pi-ms" else unit
    if np.all(2.0 / x < max(w_lo, 1e-300)):
        return [f"at every xi ({', '.join(f'{v:.3g}' for v in x)} s) the whole frequency grid "
                f"lies above 2/xi, where modes with B ~ K are overdamped: M~ shows no "
                f"resonance peaks (the levels were read in --xi-unit {unit}: {read})"]
    return []


def run(args: argparse.Namespace) -> dict:
    """Do the work of the command (raises ValueError or OSError on bad input).

    Parameters
    ----------
    args : argparse.Namespace
        Parsed arguments of :func:`get_parser`.

    Returns
    -------
    dict
        The content of effective_mass.json.
    """
    import simulate
    from invert.cli.common import progress_enabled
    from simulate.limits import check_xi_seconds
    from simulate.packing.result import Packing, software_versions
    from simulate.spectrum.effective_mass import (
        SCHEMA,
        effective_mass,
        effective_mass_lanczos,
        write_csv,
    )
    from simulate.spectrum.matrices import damping_matrix, stiffness_matrix
    from simulate.spectrum.solvers import xi_to_seconds

    try:
        xis = xi_to_seconds(args.xi, args.xi_form)
    except ValueError as exc:
        raise ValueError(f"--xi: {exc}") from None
    check_xi_seconds(list(xis), allow_zero=True)
    omega = parse_freq(args.freq, args.freq_unit)
    progress = progress_enabled(getattr(args, "quiet", False) or args.no_progress)
    if args.method == "lanczos" and np.any(xis <= 0):
        raise ValueError("--method lanczos needs every --xi > 0")
    if not (np.isfinite(args.lanczos_tol) and args.lanczos_tol >= 0):
        raise ValueError(f"--lanczos-tol must be >= 0, got {args.lanczos_tol}")
    folder = Path(args.packing)
    pk = Packing.load(folder)
    pk.require_converged()
    out = Path(args.out)
    protect = [folder / "packing.npz", folder / "packing.json"]
    check_out(out, command=COMMAND, force=args.force, protect=protect)
    t0 = time.perf_counter()
    K = stiffness_matrix(pk.contacts, pk.n, full_hessian=args.full_hessian)
    B = damping_matrix(pk.contacts, pk.n, law=args.damping, mean_over=args.mean_over,
                       full_hessian=args.full_hessian)
    t_matrices = time.perf_counter() - t0
    results = []
    for xi in xis:
        if args.method == "lanczos":
            results.append(effective_mass_lanczos(K, B, pk.masses, omega, float(xi),
                                                  tol=args.lanczos_tol,
                                                  progress=progress))
        else:
            results.append(effective_mass(K, B, pk.masses, omega, float(xi),
                                          progress=progress))
    t_solve = time.perf_counter() - t0 - t_matrices
    isolated = np.flatnonzero(np.asarray(abs(K).sum(axis=1)).ravel().reshape(-1, 3).sum(1)
                              == 0)

    def build(tmp: Path) -> dict:
        csv = write_csv(results, tmp / "effective_mass.csv",
                        extra_header={"packing": str(folder.resolve()),
                                      "damping_law": args.damping})
        figure = None
        if not args.no_figure:
            from simulate.plots.effective_mass import effective_mass_figure, save_figure

            figure = save_figure(effective_mass_figure(results, unit=args.freq_unit,
                                                       normalise=not args.figure_kg),
                                 tmp / "fig_effective_mass.png").name
        doc = {
            "schema": SCHEMA,
            "formula": "M~(omega) = M_grains + omega^2 1^T M (K - i omega xi B - omega^2 M)^-1 M 1",
            "convention": "exp(-iwt); Im M~ >= 0 for passive damping",
            "packing": {"path": str(folder.resolve()), "n_spheres": pk.n},
            "grain_mass_kg": results[0].grain_mass,
            "isolated_spheres": {"count": int(isolated.size),
                                 "mass_kg": float(pk.masses[isolated].sum()),
                                 "meaning": "spheres without contacts do not follow the cup: "
                                            "M~(0+) = M_grains - their mass (M~(0) = M_grains "
                                            "by definition)"},
            "matrices": {"stiffness": "Eq. 21" + (" + pre-stress" if args.full_hessian else ""),
                         "damping_law": args.damping, "mean_over": args.mean_over},
            "xi_s": [float(x) for x in xis], "xi_given": [float(x) for x in args.xi],
            "xi_form_given": args.xi_form,
            "frequency": {"spec": args.freq, "unit": args.freq_unit, "n": int(omega.size),
                          "omega_min_rad_s": float(omega[0]), "omega_max_rad_s": float(omega[-1])},
            "method": [r.info for r in results],
            "warnings": _grid_warnings(xis, omega, args.xi_form),
            "files": {"csv": csv.name, "figure": figure},
            "timing_s": {"matrices": t_matrices, "solves": t_solve,
                         "per_frequency": t_solve / max(1, omega.size * len(xis))},
            "software": {**software_versions(), "simulate": simulate.__version__},
            "arguments": dict(vars(args)),
        }
        _write_json(tmp / "effective_mass.json", doc)
        return doc

    return publish(out, build, command=COMMAND, version=simulate.__version__,
                   force=args.force, protect=protect)


@interruptible(PROG)
def main(argv: Sequence[str] | None = None) -> int:
    """Run ``granular-dos simulate effective-mass``.

    Parameters
    ----------
    argv : sequence of str, optional
        Arguments after ``effective-mass``; None: the process's.

    Returns
    -------
    int
        0 success, 2 bad input.
    """
    from invert.cli.common import limit_threads

    parser = get_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:
        return int(exc.code or 0)
    try:
        with limit_threads(args.threads):
            doc = run(args)
    except (ValueError, OSError) as exc:
        msg = error_line(exc)
        sys.stderr.write(f"{PROG}: error: {msg}\n")
        return 2
    except (MemoryError, ArithmeticError, RuntimeError, np.linalg.LinAlgError) as exc:
        sys.stderr.write(f"{PROG}: failed: {type(exc).__name__}: {error_line(exc)}\n")
        return 1
    except Exception as exc:  # noqa: BLE001 - the CLI's last line of defence
        if args.verbose:
            raise
        sys.stderr.write(f"{PROG}: failed: {type(exc).__name__}: {error_line(exc)} (run with "
                         "--verbose for details)\n")
        return 1
    for text in doc.get("warnings") or []:
        sys.stderr.write(f"{PROG}: warning: {text}\n")
    if args.quiet:
        return 0
    sys.stdout.write(json.dumps({"out": str(args.out), "n_frequencies": doc["frequency"]["n"],
                                 "xi_s": doc["xi_s"],
                                 "grain_mass_kg": doc["grain_mass_kg"]}) + "\n")
    return 0
