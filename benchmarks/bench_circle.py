"""Time the circle fits (invert/circle.py) on many modes against a bare pandas.read_csv.

Usage: python benchmarks/bench_circle.py [n_modes] [n_boot]

Writes a CSV of n_modes noisy modes (Eq. 9 plus Gaussian noise with given σ) to a
temporary folder, times pandas.read_csv on it (the baseline of issue 2's speed
target) and each fit of invert.circle on the same modes, and prints a table of
seconds and ratios to the baseline. The bootstrap is timed on its own.
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

from invert import circle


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
    best = np.inf
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best


def main(argv: list[str] | None = None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    n = int(argv[0]) if argv else 1_000_000
    n_boot = int(argv[1]) if len(argv) > 1 else 1000
    om, s = _modes(n)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "modes.csv"
        pd.DataFrame({"re": om.real, "im": om.imag, "re_err": s, "im_err": s}).to_csv(
            path, index=False)
        t_csv = _time(lambda: pd.read_csv(path))
    rows = [("pandas.read_csv (baseline)", t_csv)]
    for name, fn in [
        ("xi_per_mode", lambda: circle.xi_per_mode(om)),
        ("fit_xi_wls (sigma)", lambda: circle.fit_xi_wls(om, s, s)),
        ("fit_xi_wls (no sigma)", lambda: circle.fit_xi_wls(om)),
        ("fit_xi_robust (sigma)", lambda: circle.fit_xi_robust(om, s, s)),
        ("fit_rayleigh (sigma)", lambda: circle.fit_rayleigh(om, s, s)),
        ("fit_free_circle (sigma)", lambda: circle.fit_free_circle(om, s, s)),
        ("xi_trend (sigma)", lambda: circle.xi_trend(om, s, s)),
    ]:
        rows.append((name, _time(fn)))
    total = sum(t for name, t in rows[2:] if "no sigma" not in name)
    rows.append(("all non-bootstrap fits (sigma)", total))
    rows.append((f"fit_xi_bootstrap n_boot={n_boot}",
                 _time(lambda: circle.fit_xi_bootstrap(om, s, s, n_boot=n_boot), repeat=1)))
    print(f"n_modes = {n}")
    print(f"{'step':40s} {'seconds':>9s} {'x read_csv':>10s}")
    for name, t in rows:
        print(f"{name:40s} {t:9.3f} {t / t_csv:10.2f}")


if __name__ == "__main__":
    main()
