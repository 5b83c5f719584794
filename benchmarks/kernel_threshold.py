"""Benchmark: from how many spheres the numba force kernel pays in a whole settle (issue 16).

``GRANULAR_DOS_KERNEL=auto`` (the default) runs the numba kernel from
``simulate.packing.forces.NUMBA_MIN_SPHERES`` spheres on. What it costs: importing
numba and loading the compiled loops from numba's on-disk cache (every process),
compiling them (once per install, or every process where no cache can be written),
and the bitwise probe against the numpy kernel. What it gains: CPU per MD and FIRE
step. This script measures both, each run in a fresh process:

* ``cold``: the probe (``numba_probe``: import, compile, probe) with an empty
  ``NUMBA_CACHE_DIR``, i.e. a first run after installing;
* ``warm``: the same with that cache filled (every later run);
* per N (``--sizes``) and kernel (numpy, numba; forced by ``GRANULAR_DOS_KERNEL``):
  one whole settle in ``bench_settle``'s geometry (glass, R = 1 mm, box of sides
  0.02 m (N/314)^{1/3}, seed 1, 10⁻¹⁰ m g), its CPU seconds, the MD and FIRE steps,
  and the CPU of the whole process (imports, numba's cache and the probe included);
  numba's runs use the warm cache.

Usage::

    OPENBLAS_NUM_THREADS=1 python benchmarks/kernel_threshold.py --sizes 200 500 1000 \\
        --json benchmarks/results/kernel_threshold.json
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
TREE = HERE.parent


def _cpu() -> float:
    """CPU seconds (user + system) of this process so far."""
    ru = resource.getrusage(resource.RUSAGE_SELF)
    return ru.ru_utime + ru.ru_stime


def _probe_worker() -> dict:
    """Time numba_probe() in this process (numba import, compile or cache load, probe)."""
    from simulate.packing import forces

    t0, c0 = time.perf_counter(), _cpu()
    outcome = forces.numba_probe()
    return {"probe_wall_s": time.perf_counter() - t0, "probe_cpu_s": _cpu() - c0,
            "outcome": outcome, "process_cpu_s": _cpu()}


def _settle_worker(n: int, seed: int) -> dict:
    """One settle in this process; its CPU, steps and the kernel that ran."""
    sys.path.insert(0, str(HERE))
    from bench_settle import make_params

    from simulate.packing.settle import settle

    params = make_params(n, seed, 1e-10)
    t0, c0 = time.perf_counter(), _cpu()
    pk = settle(params, progress=False)
    steps = {s["name"]: s["steps"] for s in pk.stages}
    kernels = {s["name"]: s.get("force_kernel") for s in pk.stages if "force_kernel" in s}
    return {"n": n, "seed": seed, "converged": pk.converged, "settle_wall_s":
            time.perf_counter() - t0, "settle_cpu_s": _cpu() - c0, "steps": steps,
            "kernels": kernels, "process_cpu_s": _cpu()}


def run(args: list[str], env: dict) -> dict:
    """A worker in a fresh process (``PYTHONPATH`` = this tree); its JSON record."""
    proc = subprocess.run([sys.executable, str(Path(__file__).resolve()), "--_worker", *args],
                          env={**os.environ, "PYTHONPATH": str(TREE), **env},
                          capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        return {"error": proc.stderr[-2000:]}
    return json.loads(proc.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark; print the table (and write JSON with ``--json``)."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[200, 500, 1000])
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--_worker", nargs="+", help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a._worker:
        rec = _probe_worker() if a._worker[0] == "probe" else _settle_worker(
            int(a._worker[1]), int(a._worker[2]))
        print(json.dumps(rec))
        return 0
    load0 = os.getloadavg()
    print(f"# load average {load0[0]:.1f} on {os.cpu_count()} cores, OPENBLAS_NUM_THREADS="
          f"{os.environ.get('OPENBLAS_NUM_THREADS', 'unset')}", flush=True)
    out: dict = {"loadavg_start": load0, "settles": []}
    with tempfile.TemporaryDirectory(prefix="numba-cache-") as cache:
        env = {"NUMBA_CACHE_DIR": cache}
        out["cold"] = run(["probe"], env)
        out["warm"] = run(["probe"], env)
        for k in ("cold", "warm"):
            r = out[k]
            print(f"# numba {k} cache: probe {r.get('probe_cpu_s', float('nan')):.2f} s CPU "
                  f"({r.get('probe_wall_s', float('nan')):.2f} s wall), outcome "
                  f"{r.get('outcome')!r}, process {r.get('process_cpu_s', float('nan')):.2f} "
                  "s CPU", flush=True)
        print(f"{'N':>6} {'kernel':<7}{'MD steps':>9}{'FIRE steps':>11}{'settle CPU s':>13}"
              f"{'process CPU s':>14}{'ms/step':>8}", flush=True)
        for n in a.sizes:
            for kernel in ("numpy", "numba"):
                r = run(["settle", str(n), str(a.seed)], {**env, "GRANULAR_DOS_KERNEL": kernel})
                r["kernel"] = kernel
                out["settles"].append(r)
                if "error" in r:
                    print(f"{n:>6} {kernel:<7} failed: {r['error'].splitlines()[-1]}")
                    continue
                md, fire = r["steps"].get("deposition", 0), r["steps"].get("FIRE", 0)
                ms = 1e3 * r["settle_cpu_s"] / max(md + fire, 1)
                print(f"{n:>6} {kernel:<7}{md:>9}{fire:>11}{r['settle_cpu_s']:>13.2f}"
                      f"{r['process_cpu_s']:>14.2f}{ms:>8.3f}", flush=True)
    out["loadavg_end"] = os.getloadavg()
    print(f"# load average {out['loadavg_end'][0]:.1f} at the end; ms/step = settle CPU / "
          "(MD + FIRE steps), Newton included")
    if a.json is not None:
        from invert.common.files import write_text

        write_text(a.json, json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
