"""One-off check (issue 16): a band validation's roots and root ↔ mode map against the dense route.

The band route of ``granular-dos validate --method arnoldi --band LO HI``
(:mod:`simulate.spectrum.band_truth`: the band's undamped modes by inertia-checked
shift-invert Lanczos, the band's damped roots of Eq. 23 by the shift-invert Arnoldi
windows with the depth rule of :func:`simulate.spectrum.band_truth.window_depth`, the
root ↔ mode map of :func:`simulate.spectrum.band_truth.match_band_roots`) against the
dense route on the same settled packing (``numpy.linalg.eigh`` of K̃ for the undamped
modes, LAPACK ``eig`` of the companion form of Eq. 4 for all 6N damped roots,
:func:`simulate.spectrum.truth.match_roots` for the map). Per ξ it reports:

* the band's modes: count and max |Δω0|/ω0 against the dense eigenvalues;
* the roots: dense roots with LO ≤ |ω| ≤ HI, Re ω ≥ 0 (what the band route lists) and
  Im ω ≥ −depth (the region its windows cover), band roots, roots of either side with
  no partner within 1e-8 |ω| on the other, and max |Δω|/|ω| of the paired ones;
* the map: for the paired roots, the fraction whose mode agrees (the band route's −1,
  "a mode outside the band", agrees with a dense mode outside the band).

Usage (one BLAS thread; ~10 min on 2 loaded cores at N = 1000)::

    granular-dos simulate packing --spheres 1000 --radius 4e-3 --width 0.104 \\
        --length 0.104 --seed 1 --out pk1000          # once, if no packing is at hand
    OPENBLAS_NUM_THREADS=1 python benchmarks/check_band_dense.py pk1000 \\
        --xi 0.0008 0.008 --n-modes 100 --json band_dense.json

The band defaults to ``--n-modes`` consecutive undamped modes from the 40 % rank of the
nonzero spectrum on (its edges half-way to the neighbours); ``--band LO HI`` (kHz)
chooses it instead.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

from invert.modes import ZERO
from simulate.packing.result import Packing
from simulate.spectrum.band_truth import band_modes, match_band_roots, window_depth
from simulate.spectrum.damped_windows import band_roots
from simulate.spectrum.large import damping_ratio
from simulate.spectrum.matrices import damping_matrix, mass_normalise, stiffness_matrix
from simulate.spectrum.solvers import DampedSolver, undamped
from simulate.spectrum.truth import match_roots

KHZ = 2e3 * np.pi          # rad/s per kHz of cyclic frequency
PAIR_RTOL = 1e-8


def pair_roots(a: np.ndarray, b: np.ndarray, rtol: float = PAIR_RTOL):
    """One-to-one pairs (i, j) of roots a_i, b_j with |a_i − b_j| ≤ rtol |a_i| (greedy, nearest)."""
    if a.size == 0 or b.size == 0:
        return np.zeros(0, int), np.zeros(0, int)
    d = np.abs(a[:, None] - b[None, :]) / np.abs(a)[:, None]
    ia, ib, used_a, used_b = [], [], set(), set()
    for flat in np.argsort(d, axis=None):
        i, j = divmod(int(flat), b.size)
        if d[i, j] > rtol:
            break
        if i in used_a or j in used_b:
            continue
        used_a.add(i)
        used_b.add(j)
        ia.append(i)
        ib.append(j)
    return np.asarray(ia, int), np.asarray(ib, int)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("packing", help="a settled packing folder (packing.npz, packing.json)")
    ap.add_argument("--xi", nargs="+", type=float, default=[0.0008, 0.008],
                    help="2πξ in ms (default 0.0008 0.008)")
    ap.add_argument("--band", nargs=2, type=float, metavar=("LO", "HI"),
                    help="the band in kHz (default: --n-modes modes from the 40 %% rank)")
    ap.add_argument("--n-modes", type=int, default=100)
    ap.add_argument("--windows", type=int, default=4)
    ap.add_argument("--window-roots", type=int, default=40)
    ap.add_argument("--json", help="write the numbers to this file")
    args = ap.parse_args(argv)

    pk = Packing.load(args.packing)
    K, B = stiffness_matrix(pk.contacts, pk.n), damping_matrix(pk.contacts, pk.n)
    masses = pk.masses
    Bt = mass_normalise(B, masses)
    load = os.getloadavg()
    out: dict = {"packing": str(Path(args.packing).resolve()), "n_spheres": int(pk.n),
                 "load_average_start": list(load),
                 "blas_threads": os.environ.get("OPENBLAS_NUM_THREADS", "unset"),
                 "levels": []}
    print(f"{pk.n} spheres, load {load[0]:.1f}, OPENBLAS_NUM_THREADS="
          f"{out['blas_threads']}", flush=True)

    t0 = time.perf_counter()
    und = undamped(K, masses, B=B, vectors=True)
    out["dense_undamped_s"] = time.perf_counter() - t0
    nz = und.nonzero
    w0 = und.omega0
    if args.band:
        band = (args.band[0] * KHZ, args.band[1] * KHZ)
    else:
        i = nz[int(0.4 * nz.size)]
        j = i + args.n_modes
        band = (0.5 * (w0[i - 1] + w0[i]), 0.5 * (w0[j - 1] + w0[j]))
    dense_in = nz[(w0[nz] >= band[0]) & (w0[nz] < band[1])]
    out["band_kHz"] = [band[0] / KHZ, band[1] / KHZ]
    print(f"band {band[0] / KHZ:.6g}-{band[1] / KHZ:.6g} kHz: {dense_in.size} dense modes "
          f"(dense eigh {out['dense_undamped_s']:.1f} s)", flush=True)

    t0 = time.perf_counter()
    bm = band_modes(K, masses, band, B=B, seed=1)
    out["band_modes_s"] = time.perf_counter() - t0
    same_modes = bool(np.array_equal(bm.mode, dense_in))
    dw0 = (float(np.max(np.abs(bm.omega0 - w0[bm.mode]) / w0[bm.mode])) if same_modes
           else None)
    out["modes"] = {"band": int(bm.omega0.size), "dense": int(dense_in.size),
                    "same_indices": same_modes, "max_rel_diff_omega0": dw0,
                    "n_guard": int(bm.guard_omega0.size)}
    print(f"band modes {bm.omega0.size} (+{bm.guard_omega0.size} guard) in "
          f"{out['band_modes_s']:.1f} s; same indices {same_modes}; max |dw0|/w0 {dw0}",
          flush=True)

    solver = DampedSolver.from_matrices(K, B, masses)
    ratio = damping_ratio(pk.contacts, "eq22", "all")
    for two_pi_xi_ms in args.xi:
        xi = two_pi_xi_ms * 1e-3 / (2 * np.pi)
        t0 = time.perf_counter()
        spec = solver.solve(xi, vectors=True)
        t_dense = time.perf_counter() - t0
        dmatch = match_roots(und, spec)
        t0 = time.perf_counter()
        depth = window_depth(bm, Bt, xi)
        bs = band_roots(K, B, masses, xi, band, n_windows=args.windows, k=args.window_roots,
                        damping_ratio=ratio, im_floor=-depth if depth > 0 else None, seed=1,
                        vectors=True)
        bmatch = match_band_roots(bm, bs)
        t_band = time.perf_counter() - t0
        om = spec.omega
        mag = np.abs(om)
        sel = ((spec.cls != ZERO) & (om.real >= -1e-9 * mag) & (mag >= band[0])
               & (mag <= band[1]))
        covered = sel & (om.imag >= -depth)
        d_idx = np.flatnonzero(covered)
        ia, ib = pair_roots(om[d_idx], bs.omega)
        rel = np.abs(om[d_idx][ia] - bs.omega[ib]) / np.abs(om[d_idx][ia])
        dm = dmatch.mode[d_idx][ia]
        inside = np.isin(dm, bm.mode)
        bmode = bmatch.mode[ib]
        agree = np.where(inside, bmode == dm, bmode == -1)
        # the roots whose two maps differ: each map's overlap, and the band root's squared
        # overlaps with both candidate modes (near 1/2 each: a mixed pair, either is right)
        pos = {int(m): k for k, m in enumerate(bm.mode)}
        differ = []
        for r in np.flatnonzero(~agree)[:20]:
            x = bs.vectors[:, ib[r]]
            pair = [int(dm[r]), int(bmode[r])]
            ov = [float(abs(bm.vectors[:, pos[m]] @ x) ** 2 / np.vdot(x, x).real)
                  if m in pos else None for m in pair]
            differ.append({"omega": [float(bs.omega[ib[r]].real), float(bs.omega[ib[r]].imag)],
                           "dense_mode": pair[0], "band_mode": pair[1],
                           "dense_overlap": float(dmatch.overlap[d_idx][ia][r]),
                           "band_overlap": float(bmatch.overlap[ib[r]]),
                           "band_root_overlap_with_dense_mode": ov[0],
                           "band_root_overlap_with_band_mode": ov[1],
                           "omega0_of_the_two_modes": [float(w0[m]) if m >= 0 else None
                                                       for m in pair]})
        lev = {"two_pi_xi_ms": two_pi_xi_ms, "xi_s": xi, "depth_rad_s": depth,
               "dense_roots_in_band": int(sel.sum()),
               "dense_roots_in_band_below_floor": int(np.sum(sel & ~covered)),
               "band_roots": int(bs.omega.size), "paired": int(ia.size),
               "dense_unpaired": int(d_idx.size - ia.size),
               "band_unpaired": int(bs.omega.size - ib.size),
               "max_rel_diff_omega": float(rel.max(initial=0.0)),
               "median_rel_diff_omega": float(np.median(rel)) if rel.size else None,
               "map_agree": int(agree.sum()), "map_total": int(agree.size),
               "map_agree_band_modes": int(np.sum(agree & inside)),
               "map_band_modes": int(inside.sum()),
               "map_outside_agree": int(np.sum(agree & ~inside)),
               "map_outside": int(np.sum(~inside)),
               "band_covered": bool(bs.covered), "n_windows": len(bs.windows),
               "band_inconsistent": int(bmatch.n_inconsistent),
               "map_differs": differ, "dense_s": t_dense, "band_s": t_band}
        out["levels"].append(lev)
        print(f"2πξ {two_pi_xi_ms:g} ms: dense {sel.sum()} roots in band "
              f"({lev['dense_roots_in_band_below_floor']} below the floor), band {bs.omega.size}, "
              f"paired {ia.size}, unpaired dense "
              f"{lev['dense_unpaired']} band {lev['band_unpaired']}; max |dw|/|w| "
              f"{lev['max_rel_diff_omega']:.2e}; map {agree.sum()}/{agree.size} "
              f"(band modes {lev['map_agree_band_modes']}/{lev['map_band_modes']}, outside "
              f"{lev['map_outside_agree']}/{lev['map_outside']}); {len(bs.windows)} windows, "
              f"covered {bs.covered}; dense {t_dense:.0f} s, band {t_band:.0f} s", flush=True)
    out["load_average_end"] = list(os.getloadavg())
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
