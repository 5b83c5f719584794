"""Time the circle fits (invert/circle.py) on many modes against a bare pandas.read_csv.

Usage: python benchmarks/bench_circle.py [n_modes] [n_boot]

Writes a CSV of n_modes noisy modes (Eq. 9 plus Gaussian noise with given σ) to a
temporary folder, times pandas.read_csv on it (the baseline of issue 2's speed
target) and each fit of invert.xi on the same modes, and prints a table of
seconds and ratios to the baseline. The bootstrap is timed on its own.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

from invert import xi as circle


def _modes(n: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    xi = 1e-3
    w0 = rng.uniform(10.0, 1.9 / xi, n)
    om = -0.5j * xi * w0**2 + w0 * np.sqrt(1.0 - (0.5 * xi * w0) ** 2)
    s = 1e-3 * w0
    om = om + s * (rng.standard_normal(n) + 1j * rng.standard_normal(n))
    om = om.real + 1j * np.minimum(om.imag, 0.0)
    return om, s


def _time(fn, repeat: int = 3) -> float:
    """Best CPU time (s) of ``repeat`` calls: CPU time, not wall time, so that other
    processes on a shared machine disturb the comparison less."""
    best = np.inf
    for _ in range(repeat):
        t = time.process_time()
        fn()
        best = min(best, time.process_time() - t)
    return best


def get_parser() -> argparse.ArgumentParser:
    """Command-line options."""
    p = argparse.ArgumentParser(
        prog="python benchmarks/bench_circle.py",
        description="Time the circle fits of invert.xi on n_modes noisy modes against "
                    "pandas.read_csv of the same modes (CPU seconds, best of 3).")
    p.add_argument("n_modes", nargs="?", type=int, default=1_000_000,
                   help="number of modes [default: %(default)s]")
    p.add_argument("n_boot", nargs="?", type=int, default=1000,
                   help="bootstrap replicates [default: %(default)s]")
    return p


def main(argv: list[str] | None = None) -> None:
    args = get_parser().parse_args(sys.argv[1:] if argv is None else argv)
    n, n_boot = args.n_modes, args.n_boot
    om, s = _modes(n)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "modes.csv"
        pd.DataFrame({"re": om.real, "im": om.imag, "re_err": s, "im_err": s}).to_csv(
            path, index=False)
        t_csv = _time(lambda: pd.read_csv(path))
    rows = [("pandas.read_csv (baseline)", t_csv)]
    rows.append(("xi_per_mode", _time(lambda: circle.xi_per_mode(om))))
    rows.append(("fit_xi_wls (arrays, no sigma)", _time(lambda: circle.fit_xi_wls(om))))
    rows.append(("fit_xi_wls (arrays, sigma)", _time(lambda: circle.fit_xi_wls(om, s, s))))

    def everything():
        d = circle.CircleData.from_arrays(om, s, s)
        est = {"wls": circle.fit_xi_wls(d), "robust": circle.fit_xi_robust(d)}
        circle.recommend(est)
        circle.proportional_verdict(circle.fit_rayleigh(d), circle.fit_free_circle(d),
                                    circle.xi_trend(d))

    d = circle.CircleData.from_arrays(om, s, s)
    steps = [("CircleData.from_arrays (sigma)", lambda: circle.CircleData.from_arrays(om, s, s)),
             # the self-consistent weights are computed once per CircleData (cached on it,
             # shared by the other fits): time them here, with the WLS fit
             ("fit_xi_wls (incl. the weights)", lambda: (d._cache.clear(), circle.fit_xi_wls(d))),
             ("fit_xi_robust", lambda: circle.fit_xi_robust(d)),
             ("fit_rayleigh", lambda: circle.fit_rayleigh(d)),
             ("fit_free_circle", lambda: circle.fit_free_circle(d)),
             ("xi_trend", lambda: circle.xi_trend(d))]
    for name, fn in steps:
        rows.append((f"  {name}", _time(fn)))
    rows.append(("all non-bootstrap (one CircleData)", _time(everything)))
    rows.append((f"fit_xi_bootstrap n_boot={n_boot}",
                 _time(lambda: circle.fit_xi_bootstrap(d, n_boot=n_boot), repeat=1)))
    print(f"n_modes = {n}")
    print(f"{'step':40s} {'CPU s':>9s} {'x read_csv':>10s}")
    for name, t in rows:
        print(f"{name:40s} {t:9.3f} {t / t_csv:10.2f}")


if __name__ == "__main__":
    main()
