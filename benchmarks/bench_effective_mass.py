"""Benchmark: the effective mass M̃(ω) at 2000 frequencies (simulate.spectrum.effective_mass).

Baseline: ``effective_mass`` — one complex sparse LU (SuperLU, COLAMD) of
K − iωξB − ω²M per frequency. Fast route: ``effective_mass_lanczos`` — a
Lanczos recursion on the symmetric linearisation, all frequencies at once, no
factorisation. Each case runs in a fresh subprocess. "solve MB" is the growth
of the resident memory during the solve (Linux VmHWM after a reset, minus VmRSS
before); "process peak MB" (ru_maxrss) includes building the network, which
dominates it at N = 10 000 (random_network's own memory, not the solver's).

The systems are random Hertz-like sphere networks (``simulate.spectrum.matrices.
random_network``: jittered fcc lattice between walls, on the floor, periodic
in y; not settled packings — no settled packing of 10 000 spheres is at hand),
glass-like spheres of radius 1 mm, k ~ 1e5 N/m, B of Eq. 22, 2πξ = 0.02 ms.
The grid: 2000 frequencies from 0 to the Gershgorin bound of the highest
undamped frequency. The direct route is timed on ``--direct-freqs``
frequencies and scaled to 2000 (per-frequency cost is constant: one LU each);
above ``--direct-max`` spheres it is not run, and its 2000-frequency time is
extrapolated from the growth exponent fitted on the smaller sizes (marked
"projected"). Lanczos accuracy: max |M̃_lanczos − M̃_direct| / max |M̃| on the
directly solved frequencies.

Usage: ``python benchmarks/bench_effective_mass.py [--sizes 500 1000 2000 10000]
[--direct-max 2000] [--direct-freqs 4] [--freqs 2000]``
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import time

import numpy as np


def _status_kb(key: str) -> float:
    """A field of /proc/self/status in kB (Linux), NaN elsewhere."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith(key + ":"):
                    return float(line.split()[1])
    except OSError:
        pass
    return float("nan")


def _reset_peak() -> None:
    """Reset the peak-RSS watermark VmHWM to the current RSS (Linux clear_refs 5)."""
    try:
        with open("/proc/self/clear_refs", "w") as fh:
            fh.write("5")
    except OSError:
        pass


def _case(method: str, n_spheres: int, n_freq: int, direct_freqs: int) -> dict:
    """Run one case in this process and return its numbers."""
    from simulate.spectrum.effective_mass import effective_mass, effective_mass_lanczos
    from simulate.spectrum.matrices import damping_matrix, random_network, stiffness_matrix

    contacts, masses, _ = random_network(n_spheres, seed=0)
    K = stiffness_matrix(contacts, n_spheres)
    B = damping_matrix(contacts, n_spheres)
    m = np.repeat(masses, 3)
    w_top = float(np.sqrt(np.max(np.asarray(abs(K).sum(axis=1)).ravel() / m)))
    omega = np.linspace(0.0, w_top, n_freq)
    xi = 0.02e-3 / (2 * np.pi)
    check = np.linspace(0, n_freq - 1, direct_freqs + 2).round().astype(int)[1:-1]
    out = {"method": method, "n_spheres": n_spheres, "dof": 3 * n_spheres,
           "n_freq": n_freq, "contacts": len(contacts), "f_max_hz": w_top / (2 * np.pi)}
    setup_peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    _reset_peak()  # resets ru_maxrss too
    rss0 = _status_kb("VmRSS")
    t0 = time.perf_counter()
    if method == "direct":
        res = effective_mass(K, B, masses, omega[check], xi)
        dt = time.perf_counter() - t0
        out.update(seconds_measured=dt, freqs_measured=int(check.size),
                   seconds_per_freq=dt / check.size, seconds=dt / check.size * n_freq,
                   values=[[float(v.real), float(v.imag)] for v in res.mass])
    else:
        res = effective_mass_lanczos(K, B, masses, omega, xi)
        dt = time.perf_counter() - t0
        out.update(seconds=dt, steps=res.info["steps"], converged=res.info["converged"],
                   values=[[float(v.real), float(v.imag)] for v in res.mass[check]],
                   scale=float(np.abs(res.mass).max()))
    out["peak_rss_mb"] = max(setup_peak_mb,
                             resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0)
    out["solve_mb"] = (_status_kb("VmHWM") - rss0) / 1024.0
    return out


def _run(method: str, n: int, n_freq: int, direct_freqs: int) -> dict:
    cmd = [sys.executable, os.path.abspath(__file__), "--case", method, str(n),
           "--freqs", str(n_freq), "--direct-freqs", str(direct_freqs)]
    proc = subprocess.run(cmd, capture_output=True, text=True, check=True)
    return json.loads(proc.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark and print the table (markdown)."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--sizes", type=int, nargs="+", default=[500, 1000, 2000, 10000])
    p.add_argument("--direct-max", type=int, default=2000,
                   help="largest N for which the direct route is run")
    p.add_argument("--direct-freqs", type=int, default=4)
    p.add_argument("--freqs", type=int, default=2000)
    p.add_argument("--case", nargs=2, metavar=("METHOD", "N"), help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.case:
        print(json.dumps(_case(args.case[0], int(args.case[1]), args.freqs,
                               args.direct_freqs)))
        return 0
    rows = []
    for n in args.sizes:
        lz = _run("lanczos", n, args.freqs, args.direct_freqs)
        dr = _run("direct", n, args.freqs, args.direct_freqs) if n <= args.direct_max else None
        rows.append((n, lz, dr))
        print(f"# N={n}: lanczos {lz['seconds']:.3g} s" + (
            f", direct {dr['seconds_per_freq']:.3g} s/freq" if dr else ""), flush=True)
    measured = [(n, dr["seconds_per_freq"]) for n, _, dr in rows if dr]
    expo = None
    if len(measured) >= 2:
        x, y = np.log([a for a, _ in measured]), np.log([b for _, b in measured])
        expo, logc = np.polyfit(x, y, 1)
    lz_pts = [(n, lz["seconds"]) for n, lz, _ in rows]
    expo_lz = np.polyfit(np.log([a for a, _ in lz_pts]), np.log([b for _, b in lz_pts]), 1)[0] \
        if len(lz_pts) >= 2 else None
    print(f"\nmachine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"python {platform.python_version()}, load average {os.getloadavg()[0]:.1f}")
    print(f"M~(omega) at {args.freqs} frequencies, 2 pi xi = 0.02 ms, random Hertz-like "
          f"networks (simulate.spectrum.matrices.random_network), B of Eq. 22\n")
    print(f"| N | DOF | direct s/freq | direct, {args.freqs} freq (s) | direct solve MB | "
          "Lanczos (s) | Lanczos steps | Lanczos solve MB | process peak MB | speed-up | "
          "Lanczos error |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for n, lz, dr in rows:
        if dr:
            per, total, mem = dr["seconds_per_freq"], dr["seconds"], f"{dr['solve_mb']:.0f}"
            a = np.array(lz["values"]) @ [1, 1j]
            b = np.array(dr["values"]) @ [1, 1j]
            err = f"{np.abs(a - b).max() / lz['scale']:.1e}"
            tag = ""
        elif expo is not None:
            per = float(np.exp(logc) * n ** expo)
            total, mem, err, tag = per * args.freqs, "—", "—", " (projected)"
        else:
            per = total = float("nan")
            mem, err, tag = "—", "—", ""
        print(f"| {n} | {3 * n} | {per:.3g}{tag} | {total:.3g}{tag} | {mem} | "
              f"{lz['seconds']:.3g} | {lz['steps']} | {lz['solve_mb']:.0f} | "
              f"{max(lz['peak_rss_mb'], dr['peak_rss_mb'] if dr else 0):.0f} | "
              f"{total / lz['seconds']:.3g}{tag} | {err} |")
    if expo is not None:
        print(f"\ngrowth exponents (time ~ N^p): direct per frequency p = {expo:.2f}, "
              f"Lanczos (all frequencies) p = {expo_lz:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
