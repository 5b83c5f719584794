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

The exit statuses and error lines are every command's
(:func:`invert.cli.common.guarded`).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence

from invert.cli.common import add_xi_unit_option, parse_and_run
from invert.common.output import interruptible
from simulate.cli.common import (
    add_matrix_options,
    add_no_progress_option,
    add_out_options,
    command_parser,
    finish_parser,
    packing_call,
    params_of,
)
from simulate.spectrum.build import COMMAND, KNOWN_UNITS, SpectrumParams, build_spectrum
from simulate.spectrum.ordering import ORDERINGS
from simulate.spectrum.stochastic_dos import AMG_MIN_DOFS, DENSE_ZERO_MAX, ZERO_METHODS

__all__ = ["COMMAND", "KNOWN_UNITS", "PROG", "get_parser", "main", "params_from_args", "run"]

PROG = "granular-dos simulate spectrum"


def get_parser() -> argparse.ArgumentParser:
    """The argument parser of ``granular-dos simulate spectrum``."""
    p = command_parser(
        PROG,
        "K, B, undamped and damped spectra of a settled packing, with the truth "
        "and the measured-frequencies CSVs (Johnson, Hu & Makse 2015, Sec. III). "
        "The damped spectra are quick; the mode trajectories of the complex-plane "
        "figure (--trajectories, followed through critical damping) are the slow "
        "part: --trajectories 0 or --no-figures skips them.",
        "example: granular-dos simulate spectrum packing314 --xi 0.0008 0.08 0.4 "
        "--unit kHz --out spectrum314   (2*pi*xi in ms).")
    p.add_argument("packing", metavar="PACKING_DIR",
                   help="folder with packing.npz and packing.json")
    p.add_argument("--xi", type=float, nargs="+", default=None,
                   help="damping parameters, in --xi-unit (default 2*pi*xi in ms, as the paper); "
                        "each > 0 and xi at most 1000 s, at most 100 of them; required except "
                        "with --method kpm")
    add_xi_unit_option(p, dest="xi_form")
    add_matrix_options(p, damping_help="B of Eq. 22 (default) or B = K exactly",
                       mean_over_help="contacts in <k^N> of Eq. 22: all incl. walls (default) "
                                      "or pairs")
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
    add_no_progress_option(p)
    add_out_options(p)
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
    g.add_argument("--zero-method", choices=ZERO_METHODS, default="auto",
                   help="kpm/arnoldi: search of the zero modes projected out of the KPM DOS. "
                        "lu: shift-invert Lanczos on one sparse LU (exact, cost ~n^2 in the "
                        "DOFs n); amg: LOBPCG with an algebraic-multigrid preconditioner "
                        "(~n per iteration, for very large packings; needs the optional "
                        "pyamg: pip install \".[large]\"); auto (default): amg from "
                        f"{AMG_MIN_DOFS} DOFs on when pyamg is installed, else lu. Below "
                        f"{DENSE_ZERO_MAX} DOFs a dense eigh runs whatever the choice; "
                        "truth.json records the one that ran (undamped_dos.zero_method)")
    g.add_argument("--lu-ordering", choices=ORDERINGS, default="auto",
                   help="arnoldi: fill-reducing ordering of each window's sparse LU. nd: "
                        "METIS nested dissection of the sphere graph (needs the optional "
                        "pymetis: pip install \".[large]\"; half the fill and 3-6 x less "
                        "time than mmd from 10^4 spheres on); mmd: SuperLU's minimum degree; "
                        "auto (default): nd when pymetis is installed, else mmd. truth.json "
                        "records the one that ran (xi[].band.lu_ordering)")
    g.add_argument("--windows", type=int, default=4,
                   help="arnoldi: windows of the first round (more are added until the band "
                        "is covered; default 4)")
    g.add_argument("--window-roots", type=int, default=40,
                   help="arnoldi: roots per window (default 40)")
    g.add_argument("--workers", type=int, default=1,
                   help="arnoldi: local processes for the windows (default 1)")
    g.add_argument("--scheduler", default=None,
                   help="arnoldi: address of a dask.distributed scheduler for the windows")
    return finish_parser(p)


def params_from_args(args: argparse.Namespace) -> SpectrumParams:
    """The :class:`SpectrumParams` of parsed arguments (raises ParameterError naming an option)."""
    return params_of(SpectrumParams, args)


def run(args: argparse.Namespace) -> dict:
    """:func:`~simulate.spectrum.build.build_spectrum` of parsed arguments (what main runs).

    Returns
    -------
    dict
        The content of truth.json.
    """
    return packing_call(build_spectrum, params_from_args(args), args)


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
        0 success, 2 bad input or usage, 1 any other failure (the one handler of
        :func:`invert.cli.common.guarded`).
    """
    return parse_and_run(PROG, get_parser(), argv, run, _report)


def _report(args: argparse.Namespace, doc: dict) -> int:
    """The warning and the summary lines of a finished run."""
    if doc.get("critical_damping_warning"):
        sys.stderr.write(f"{PROG}: warning: {doc['critical_damping_warning']}\n")
    if args.quiet:
        return 0
    if not args.no_progress and doc.get("method", "dense") == "dense":
        c = [e["counts"] for e in doc["xi"]]
        sys.stdout.write(f"wrote {args.out}: {doc['n_modes']} modes, "
                         f"{len(c)} xi values, truth.json\n")
    sys.stdout.write(json.dumps({"out": str(args.out), "n_modes": doc["n_modes"],
                                 "zero_modes": doc["zero_modes"]["count"]}) + "\n")
    return 0
