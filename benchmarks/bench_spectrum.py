"""Benchmark: all 6N damped frequencies at one ξ (Eq. 23) against two LAPACK baselines.

For each packing (or, without one, a random Hertz-like contact network of the
same N) and one ξ, in the same run:

* ``ours``: :class:`simulate.spectrum.solvers.DampedSolver` from the sparse K and B to all
  6N roots (mass normalisation, deflation of exact zero modes, build of A, LAPACK
  eigenvalues-only call, zeros put back, sort, classification) — everything;
* ``bare``: only ``scipy.linalg.eigvals(A, overwrite_a=True, check_finite=False)``
  on the already prepared full mass-normalised 6N × 6N A (the physical limit of
  the dense route); the copy of A is made before the clock starts;
* ``eig``: the straightforward route, ``scipy.linalg.eig`` of Eq. 23 built densely
  as [[0, I], [−M⁻¹K, −ξM⁻¹B]] (eigenvectors computed, the default), build included.

Targets (issue 5): ours / bare ≤ 1.2 and eig / ours ≥ 3. Every timing is the
minimum over ``--repeat`` runs. On a shared machine wall-clock time measures the
neighbours as much as the code, so the table gives process CPU time (run with
``OPENBLAS_NUM_THREADS=1`` it is the work done) and, beside it, wall time;
``--clock wall`` makes the ratios use wall time. The roots of ``ours``
and ``bare`` are compared (largest distance after sorting, relative to max |ω|).

Usage::

    python benchmarks/bench_spectrum.py --packing /path/p314 --packing /path/p1000 \
        --two-pi-xi-ms 0.08 --repeat 3
    python benchmarks/bench_spectrum.py --random 314 1000      # no packing at hand
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np
import scipy
import scipy.linalg as sla

from simulate.spectrum.matrices import (
    damping_matrix,
    mass_diagonal,
    random_network,
    stiffness_matrix,
)
from simulate.spectrum.solvers import DampedSolver, xi_to_seconds


def _best(fn, repeat: int) -> tuple[tuple[float, float], object]:
    """(min CPU s, min wall s) over ``repeat`` calls, and the last result."""
    cpu, wall, out = np.inf, np.inf, None
    for _ in range(repeat):
        c, t = time.process_time(), time.perf_counter()
        out = fn()
        cpu, wall = min(cpu, time.process_time() - c), min(wall, time.perf_counter() - t)
    return (cpu, wall), out


def _systems(args):
    for path in args.packing or []:
        from simulate.packing.result import Packing

        pk = Packing.load(path)
        yield f"packing {os.path.basename(os.path.normpath(path))}", pk.contacts, pk.masses
    for n in args.random or []:
        c, m, _ = random_network(n, seed=0, n_rattlers=max(1, n // 100))
        yield f"random network N={n}", c, m


def bench(label, contacts, masses, xi, repeat, skip_eig_above):
    n = masses.size
    K, B = stiffness_matrix(contacts, n), damping_matrix(contacts, n)

    def ours():
        return DampedSolver.from_matrices(K, B, masses).solve(xi)

    t_ours, spec = _best(ours, repeat)
    full = DampedSolver.from_matrices(K, B, masses, deflate=False)
    A0 = full.companion(xi)

    def bare_once():
        A = np.array(A0, order="F", copy=True)
        c, t = time.process_time(), time.perf_counter()
        w = sla.eigvals(A, overwrite_a=True, check_finite=False)
        return (time.process_time() - c, time.perf_counter() - t), w

    runs = [bare_once() for _ in range(repeat)]
    t_bare = (min(r[0][0] for r in runs), min(r[0][1] for r in runs))
    w_bare = 1j * runs[0][1]
    del runs
    a, b = np.sort_complex(spec.omega), np.sort_complex(w_bare)
    big = np.abs(b) > 1e-3 * full.omega_ref
    agree = np.abs(np.sort_complex(a[np.abs(a) > 1e-3 * full.omega_ref]) - np.sort_complex(
        b[big])).max() / np.abs(b).max() if big.sum() == (np.abs(a) > 1e-3 * full.omega_ref).sum() \
        else np.nan

    t_eig = (np.nan, np.nan)
    if 6 * n <= skip_eig_above:
        m3 = mass_diagonal(masses)
        Kd, Bd = K.toarray(), B.toarray()

        def eig():
            A = np.block([[np.zeros((3 * n, 3 * n)), np.eye(3 * n)],
                          [-Kd / m3[:, None], -xi * Bd / m3[:, None]]])
            return sla.eig(A)

        t_eig, _ = _best(eig, max(1, repeat if 6 * n <= 2500 else 1))
    return {"label": label, "N": n, "size": 6 * n, "deflated": 2 * (3 * n - spec_size(spec, n)),
            "ours": t_ours, "bare": t_bare, "eig": t_eig, "agree": agree,
            "counts": spec.counts()}


def spec_size(spec, n):
    return 3 * n - spec.n_deflated // 2


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--packing", action="append", help="packing folder (repeatable)")
    p.add_argument("--random", type=int, nargs="*", help="random networks of these N")
    p.add_argument("--two-pi-xi-ms", type=float, default=0.08, help="2πξ in ms (default 0.08)")
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--skip-eig-above", type=int, default=20000,
                   help="skip the eig baseline for 6N above this")
    p.add_argument("--clock", choices=("cpu", "wall"), default="cpu",
                   help="time used for the ratios (default: process CPU time)")
    args = p.parse_args(argv)
    if not args.packing and not args.random:
        args.random = [314]
    xi = float(xi_to_seconds(args.two_pi_xi_ms, "2pi-ms")[0])
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"load avg {os.getloadavg()[0]:.1f}; python {platform.python_version()}, "
          f"numpy {np.__version__}, scipy {scipy.__version__}; "
          f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS', 'unset')}")
    print(f"xi = {xi:.4g} s (2πξ = {args.two_pi_xi_ms} ms), best of {args.repeat}\n")
    k = 0 if args.clock == "cpu" else 1
    print(f"ratios from {args.clock} time; times as cpu/wall in s\n")
    head = (f"| {'system':<22} | {'6N':>6} | {'defl.':>5} | {'ours s':>13} | {'bare s':>13} | "
            f"{'eig s':>15} | {'ours/bare':>9} | {'eig/ours':>8} | {'max dw/w_max':>13} |")
    print(head)
    print("".join("|" if ch == "|" else "-" for ch in head))
    rows = []

    def ct(t):
        return f"{t[0]:.2f}/{t[1]:.2f}"

    for label, c, m in _systems(args):
        r = bench(label, c, m, xi, args.repeat, args.skip_eig_above)
        rows.append(r)
        print(f"| {r['label']:<22} | {r['size']:>6} | {r['deflated']:>5} | {ct(r['ours']):>13} | "
              f"{ct(r['bare']):>13} | {ct(r['eig']):>15} | {r['ours'][k] / r['bare'][k]:>9.3f} | "
              f"{r['eig'][k] / r['ours'][k]:>8.2f} | {r['agree']:>13.2e} |", flush=True)
    if len(rows) >= 2:
        s = np.log([r["size"] for r in rows])
        for key in ("ours", "bare", "eig"):
            t = np.array([r[key][k] for r in rows])
            ok = np.isfinite(t)
            if ok.sum() >= 2:
                print(f"growth exponent of {key} ({args.clock} time vs 6N): "
                      f"{np.polyfit(s[ok], np.log(t[ok]), 1)[0]:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
