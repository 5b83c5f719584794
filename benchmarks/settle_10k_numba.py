"""One settle in bench_settle's geometry, timed: wall and CPU s, stages, peak memory (issue 16).

Settles N glass spheres (R = 1 mm, box of sides 0.02 m (N/314)^{1/3}, periodic
along y; ``bench_settle.make_params``) to 10⁻¹⁰ m g with the force kernel chosen
by ``GRANULAR_DOS_KERNEL`` (default ``auto``: numba from 200 spheres on when the ``fast``
extra is installed; ``numpy`` or ``numba`` force one) and
prints one JSON line: wall and CPU seconds, convergence, peak resident memory,
each stage's steps and residuals and the stage seconds.

Usage::

    GRANULAR_DOS_KERNEL=numba OPENBLAS_NUM_THREADS=1 python benchmarks/settle_10k_numba.py 10000
"""

from __future__ import annotations

import argparse
import json
import resource
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_settle import make_params  # noqa: E402

from simulate.packing.settle import settle  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    """Run one settle and print its JSON summary."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("n", type=int, nargs="?", default=10_000, help="spheres (10000)")
    parser.add_argument("--seed", type=int, default=1, help="seed (1)")
    args = parser.parse_args(argv)
    params = make_params(args.n, args.seed, 1e-10)
    t0, c0 = time.perf_counter(), time.process_time()
    packing = settle(params, progress=False)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    timing = {k: v for k, v in packing.timing.items() if k != "history_seconds"}
    kernel = next((s["force_kernel"] for s in packing.stages if "force_kernel" in s), None)
    print(json.dumps({"n": args.n, "seed": args.seed, "kernel": kernel,
                      "wall_s": wall, "cpu_s": cpu, "converged": packing.converged,
                      "maxrss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
                      "stages": packing.stages, "timing": timing}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
