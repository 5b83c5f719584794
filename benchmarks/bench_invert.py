"""Benchmark: the whole inversion of many modes vs a bare ``pandas.read_csv`` of them.

For each size N the script writes a synthetic measured-modes CSV (rad/s,
e^{-iωt}, columns re, im, re_err, im_err): undamped frequencies ω0 drawn
log-normally, underdamped modes from Eq. 9 (proportional damping) with
Gaussian noise of the stated relative σ, and, for modes with ξω0 > 2, both
overdamped roots of Eq. 24 on the negative imaginary axis. It then times, in
one run and on the same file:

* ``read_csv``   — ``pandas.read_csv(path, comment="#")`` (the baseline);
* ``read_modes`` — :func:`invert.io.read_modes` (parse, convert, validate, mirrors);
* ``analyze``    — :func:`invert.analysis.analyze` without bootstrap (classify,
  WLS + robust ξ, Rayleigh, free circle, trend, branches, ω0, ΔB̃, DOS, table);
* ``total``      — read_modes + analyze, and ``ratio`` = total / read_csv (target ≤ 3),
  in CPU time and in wall time;
* ``bootstrap``  — :func:`invert.xi.fit_xi_bootstrap` on its own (``--n-boot``);
* memory        — in a fresh subprocess per size: tracemalloc's peak of the
  Python/numpy allocations of read_modes + analyze (and per mode, to show
  linear growth), and the process's peak resident set size (``ru_maxrss``,
  interpreter and imports included).

Times are the best of ``--repeat`` runs, as CPU time (``time.process_time``: all
threads of the process, so other processes on a shared machine disturb it less)
and as wall time; the ratios use the read_csv time of the same kind. The machine
(CPU model, cores, load average) is printed with the table. On a loaded machine
fresh memory can cost more than the arithmetic (page faults of the first touch):
``--repeat`` ≥ 3 lets the heap warm up, as it does in any longer session. Usage::

    python benchmarks/bench_invert.py                     # 1e5, 3e5, 1e6 modes
    python benchmarks/bench_invert.py --sizes 1e6 --profile
"""

from __future__ import annotations

import argparse
import cProfile
import io
import json
import os
import pstats
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd


def make_modes(n: int, *, xi: float = 1e-4, rel_sigma: float = 1e-3, over_frac: float = 0.05,
               seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``n`` synthetic measured modes: ω (rad/s), σ(Re ω), σ(Im ω).

    A fraction ``over_frac`` of the rows are overdamped roots (both members of
    each pair, Eq. 24); the rest are underdamped 4th-quadrant modes from Eq. 9
    with Gaussian noise of relative 1σ ``rel_sigma``.
    """
    rng = np.random.default_rng(seed)
    n_pairs = int(round(over_frac * n / 2))
    n_under = n - 2 * n_pairs
    w_crit = 2.0 / xi
    w_u = w_crit * rng.uniform(0.02, 0.98, n_under)
    u = xi * w_u / 2
    under = w_u * np.sqrt(1 - u**2) - 0.5j * xi * w_u**2
    sig = rel_sigma * np.abs(under)
    under = under + sig * rng.standard_normal(n_under) + 1j * sig * rng.standard_normal(n_under)
    w_o = w_crit * rng.uniform(1.05, 5.0, n_pairs)
    u = xi * w_o / 2
    root = w_o * np.sqrt(u**2 - 1)
    over = np.concatenate([-1j * (xi * w_o**2 / 2 - root), -1j * (xi * w_o**2 / 2 + root)])
    s_over = rel_sigma * np.abs(over)
    over = over - 1j * s_over * rng.standard_normal(over.size) * 0.1
    omega = np.concatenate([under, over])
    sigma = np.concatenate([sig, s_over])
    perm = rng.permutation(n)
    omega = omega[perm]
    omega = np.where(omega.imag > 0, omega.real - 1j * omega.imag, omega)
    return omega, sigma[perm], sigma[perm]


def write_file(path: Path, n: int, seed: int) -> Path:
    from invert.io import write_modes_csv

    omega, sre, sim = make_modes(n, seed=seed)
    return write_modes_csv(path, omega, sigma_re=sre, sigma_im=sim)


def best_of(fn, repeat: int) -> tuple[float, float, object]:
    """Best CPU time (process_time: all threads of this process) and best wall time of
    ``repeat`` calls of ``fn``, and its last result."""
    cpu, wall, out = np.inf, np.inf, None
    for _ in range(repeat):
        out = None                        # the previous result is not kept alive meanwhile
        w0, c0 = time.perf_counter(), time.process_time()
        out = fn()
        cpu = min(cpu, time.process_time() - c0)
        wall = min(wall, time.perf_counter() - w0)
    return cpu, wall, out


def machine() -> str:
    """CPU model (lscpu / /proc/cpuinfo), cores and the load average, for the record."""
    model = "unknown CPU"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    return (f"{model}, {os.cpu_count()} cpu(s), load average {load[0]:.2f} {load[1]:.2f} "
            f"{load[2]:.2f}")


def memory_child(path: str) -> None:
    """Subprocess entry: peak memory of read_modes + analyze, printed as JSON.

    ``trace_mb``: tracemalloc's peak of Python and numpy allocations during the
    call; ``rss_mb``: peak resident set size of the process (ru_maxrss) and
    ``rss_base_mb`` the same after the imports.
    """
    import tracemalloc

    from invert.analysis import analyze
    from invert.io import read_modes

    base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    tracemalloc.start()
    res = analyze(read_modes(path), n_boot=0)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    print(json.dumps({"trace_mb": peak / 2**20, "rss_mb": rss / 1024, "rss_base_mb": base / 1024,
                      "rows": len(res.table)}))


def peak_memory(path: Path) -> dict:
    out = subprocess.run([sys.executable, __file__, "--memory-child", str(path)],
                         check=True, capture_output=True, text=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def breakdown(path: Path, repeat: int) -> pd.DataFrame:
    """Best-of-``repeat`` CPU and wall time of every step of read_modes + analyze, on its own."""
    from invert import xi as circle
    from invert.analysis import analyze
    from invert.deviation import deviation
    from invert.dos import dos_histogram
    from invert.io import read_modes
    from invert.modes import classify
    from invert.undamped import omega0_underdamped
    from invert.xi.linfit import _orear

    t_csv = best_of(lambda: pd.read_csv(path, comment="#"), repeat)[:2]
    steps = []
    c, w, modes = best_of(lambda: read_modes(path), repeat)
    steps.append(("io.read_modes", c, w))
    c, w, cl = best_of(lambda: classify(modes), repeat)
    steps.append(("modes.classify", c, w))
    ud = cl.code == 0
    om, sre, sim = modes.omega[ud], modes.sigma_re[ud], modes.sigma_im[ud]
    c, w, d = best_of(lambda: circle.CircleData.from_arrays(om, sre, sim), repeat)
    steps.append(("circle.CircleData.from_arrays", c, w))
    c, w, _ = best_of(lambda: _orear(circle.CircleData.from_arrays(om, sre, sim)), repeat)
    steps.append(("circle: self-consistent weights (incl. from_arrays)", c, w))
    _orear(d)
    for name in ("fit_xi_wls", "fit_xi_robust", "fit_rayleigh", "fit_free_circle", "xi_trend"):
        fn = getattr(circle, name)
        c, w, _ = best_of(lambda: fn(d), repeat)  # noqa: B023
        steps.append((f"circle.{name} (shared CircleData)", c, w))
    xi = circle.fit_xi_wls(d)
    c, w, w0 = best_of(lambda: omega0_underdamped(om, sre, sim), repeat)
    steps.append(("undamped.omega0_underdamped", c, w))
    c, w, _ = best_of(lambda: deviation(om, xi.value, sigma_re=sre, sigma_im=sim,
                                        xi_err=xi.stderr), repeat)
    steps.append(("deviation.deviation", c, w))
    c, w, _ = best_of(lambda: dos_histogram({"0": {"underdamped": w0[0]}}), repeat)
    steps.append(("dos.dos_histogram", c, w))
    c, w, _ = best_of(lambda: analyze(modes, n_boot=0), repeat)
    steps.append(("analysis.analyze (all of it)", c, w))
    df = pd.DataFrame(steps, columns=["step", "CPU s", "wall s"])
    df["CPU / read_csv"] = df["CPU s"] / t_csv[0]
    df["wall / read_csv"] = df["wall s"] / t_csv[1]
    return df


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--sizes", default="1e5,3e5,1e6",
                   help="comma-separated numbers of modes (default 1e5,3e5,1e6)")
    p.add_argument("--n-boot", type=int, default=1000,
                   help="bootstrap replicates (default 1000; 0: no bootstrap)")
    p.add_argument("--repeat", type=int, default=3, help="best of this many runs (default 3)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--workdir", type=Path, default=None,
                   help="folder for the CSV files (default: a temporary folder, removed)")
    p.add_argument("--no-memory", action="store_true", help="skip the memory subprocesses")
    p.add_argument("--breakdown", action="store_true",
                   help="time each step of the analysis on its own at the largest size")
    p.add_argument("--profile", action="store_true",
                   help="cProfile read_modes + analyze at the largest size (top 25 by cumtime)")
    p.add_argument("--memory-child", help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.memory_child:
        memory_child(args.memory_child)
        return 0

    from invert import xi as circle
    from invert.analysis import analyze
    from invert.io import read_modes

    sizes = [int(float(s)) for s in args.sizes.split(",")]
    tmp = None
    if args.workdir is None:
        tmp = tempfile.TemporaryDirectory(prefix="bench_invert_")
        workdir = Path(tmp.name)
    else:
        workdir = args.workdir
        workdir.mkdir(parents=True, exist_ok=True)
    rows = []
    try:
        for n in sizes:
            path = write_file(workdir / f"modes_{n}.csv", n, args.seed)
            c_csv, w_csv, _ = best_of(lambda: pd.read_csv(path, comment="#"),  # noqa: B023
                                      args.repeat)
            c_read, w_read, modes = best_of(lambda: read_modes(path), args.repeat)  # noqa: B023
            c_an, w_an, res = best_of(lambda: analyze(modes, n_boot=0),  # noqa: B023
                                      args.repeat)
            ds = next(iter(res.datasets.values()))
            ud = ds.classification.code == 0
            d = circle.CircleData.from_arrays(modes.omega[ud], modes.sigma_re[ud],
                                              modes.sigma_im[ud])
            c_boot = w_boot = np.nan  # --n-boot 0: no bootstrap
            if args.n_boot > 0:
                c0, t0 = time.process_time(), time.perf_counter()
                circle.fit_xi_bootstrap(d, n_boot=args.n_boot, seed=args.seed)
                c_boot, w_boot = time.process_time() - c0, time.perf_counter() - t0
            del res, ds, d
            mem = ({"trace_mb": np.nan, "rss_mb": np.nan} if args.no_memory
                   else peak_memory(path))
            rows.append({
                "modes": n, "read_csv CPU s": c_csv, "total CPU s": c_read + c_an,
                "ratio CPU": (c_read + c_an) / c_csv, "read_csv wall s": w_csv,
                "read_modes wall s": w_read, "analyze wall s": w_an,
                "total wall s": w_read + w_an, "ratio wall": (w_read + w_an) / w_csv,
                f"bootstrap({args.n_boot}) CPU s": c_boot,
                f"bootstrap({args.n_boot}) wall s": w_boot,
                "traced peak MB": mem["trace_mb"], "traced B/mode": mem["trace_mb"] * 2**20 / n,
                "peak RSS MB": mem["rss_mb"],
            })
            print(f"done {n}", file=sys.stderr, flush=True)
        if args.breakdown:
            with pd.option_context("display.width", 200, "display.float_format",
                                   lambda v: f"{v:.3g}"):
                print(breakdown(workdir / f"modes_{sizes[-1]}.csv", args.repeat)
                      .to_string(index=False))
        if args.profile:
            path = workdir / f"modes_{sizes[-1]}.csv"
            prof = cProfile.Profile()
            prof.enable()
            analyze(read_modes(path), n_boot=0)
            prof.disable()
            buf = io.StringIO()
            pstats.Stats(prof, stream=buf).sort_stats("cumulative").print_stats(25)
            print(buf.getvalue())
    finally:
        if tmp is not None:
            tmp.cleanup()
    table = pd.DataFrame(rows)
    with pd.option_context("display.width", 200, "display.max_columns", 20,
                           "display.float_format", lambda v: f"{v:.3g}"):
        print(f"python {sys.version.split()[0]}, numpy {np.__version__}, pandas {pd.__version__}"
              f"; {machine()}")
        print(table.to_string(index=False))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
