"""Benchmark: a validation ensemble serially, in local processes and on a dask LocalCluster.

The same ensemble (``granular-dos validate --packings K``: K independent
packings × the ξ list, figures off) is run three ways in one session through the
one executor interface of :mod:`simulate.validation.executor`:

* ``serial``: ``--workers 1`` (every member in this process) — the baseline;
* ``processes``: ``--workers W`` (a ``ProcessPoolExecutor``);
* ``dask``: ``--scheduler ADDRESS`` of a ``distributed.LocalCluster`` with W
  single-threaded worker processes started here (needs the ``dist`` extra).

It prints wall and CPU seconds of each run, the speed-up against the serial run,
and whether the ensemble statistics of the runs agree (largest relative
difference over every number of ``ensemble.json`` but the timings, numbers
below 1e-12 in magnitude left out). Every process, this one included, uses one
BLAS thread.

Usage::

    python benchmarks/bench_ensemble.py [--packings 4] [--spheres 60] [--workers 2]
"""

from __future__ import annotations

import os

# one BLAS thread here too, as in the workers: the serial baseline must not thrash 2 cores
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402


def _numbers(obj, path: str = "") -> dict:
    skip = {"timing_s", "executor", "seconds", "sha256"}
    out: dict = {}
    if isinstance(obj, dict):
        for k, v in obj.items():
            if k not in skip:
                out.update(_numbers(v, f"{path}/{k}"))
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            out.update(_numbers(v, f"{path}/{i}"))
    elif isinstance(obj, (int, float)) and not isinstance(obj, bool):
        out[path] = float(obj)
    return out


def max_rel_diff(a: dict, b: dict, floor: float = 1e-12) -> float:
    """Largest relative difference between the numbers of two ensemble.json documents.

    Pairs where both values are below ``floor`` in magnitude (rounding-level
    errors such as a median |Δω0|/ω0 of 1e-15 under B = K) are not compared.
    """
    na, nb = _numbers(a), _numbers(b)
    if na.keys() != nb.keys():
        return float("inf")
    worst = 0.0
    for k, x in na.items():
        y = nb[k]
        if np.isfinite(x) and np.isfinite(y) and max(abs(x), abs(y)) >= floor:
            worst = max(worst, abs(x - y) / max(abs(x), abs(y)))
    return worst


def run(argv: list[str]) -> tuple[float, float, dict]:
    """Wall s, CPU s of this process and its children, and ensemble.json of one run."""
    from simulate.cli import validate

    c0 = os.times()
    t0 = time.perf_counter()
    rc = validate.main(argv)
    wall = time.perf_counter() - t0
    c1 = os.times()
    if rc != 0:
        raise SystemExit(f"validate exited {rc}: {' '.join(argv)}")
    cpu = (c1.user - c0.user) + (c1.system - c0.system) + (c1.children_user - c0.children_user)
    out = Path(argv[argv.index("--out") + 1])
    return wall, cpu, json.loads((out / "ensemble.json").read_text())


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--packings", type=int, default=4)
    p.add_argument("--spheres", type=int, default=60)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--xi", nargs="+", default=["0.0008", "0.08"])
    args = p.parse_args()

    base = ["--packings", str(args.packings), "--seed", "1", "--spheres", str(args.spheres),
            "--radius", "4e-3", "--width", "0.032", "--length", "0.032",
            "--xi", *args.xi, "--n-boot", "0", "--no-figures", "--quiet"]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        serial = run([*base, "--workers", "1", "--out", f"{tmp}/serial"])
        rows.append(("serial (1 process)", *serial))
        procs = run([*base, "--workers", str(args.workers), "--out", f"{tmp}/procs"])
        rows.append((f"{args.workers} local processes", *procs))
        try:
            from distributed import LocalCluster
        except ImportError:
            print("dask: skipped (pip install 'granular-dos[dist]')")
        else:
            with LocalCluster(n_workers=args.workers, threads_per_worker=1, processes=True,
                              dashboard_address=None) as cluster:
                dask = run([*base, "--scheduler", cluster.scheduler_address,
                            "--out", f"{tmp}/dask"])
            rows.append((f"dask LocalCluster, {args.workers} workers", *dask))

    print(f"# ensemble: {args.packings} packings of {args.spheres} spheres x 2pi xi = "
          f"{' '.join(args.xi)} ms; {platform.processor() or platform.machine()}, "
          f"{os.cpu_count()} cores, load {os.getloadavg()[0]:.1f}")
    print("| run | wall s | CPU s (incl. local children) | speed-up vs serial (wall) "
          "| max rel. diff. of ensemble.json vs serial |")
    print("|---|---|---|---|---|")
    w0, doc0 = rows[0][1], rows[0][3]
    for name, wall, cpu, doc in rows:
        print(f"| {name} | {wall:.1f} | {cpu:.1f} | {w0 / wall:.2f} | "
              f"{max_rel_diff(doc0, doc):.1e} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
