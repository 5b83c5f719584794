"""Benchmark: the settler's force kernel and FIRE step, this tree against another, in one run
(issue 16).

For each N, one deposited bed (the geometry of ``benchmarks/bench_settle.py``:
N glass spheres of R = 1 mm, a box of sides 0.02 m (N/314)^{1/3}, seed 1;
sequential insertion and the settler's MD deposition at the softened moduli,
made once by this tree and cached as ``.npy`` in ``--states``), then, in a
fresh subprocess per version (``PYTHONPATH`` = its tree, interleaved per N so
all see the same machine load):

* CPU milliseconds per ``DynamicsKernel.forces`` call at the true moduli
  (``--calls`` calls at that state, after one warm-up call that builds the
  Verlet list and, for numba, compiles or loads the cached loops);
* CPU milliseconds per step of the settler's FIRE stage
  (``simulate.packing.settle.fire``, ``--steps`` steps from that state at the
  true moduli, tolerance 10⁻³⁰ m g so that it never stops early), including the
  residual, the neighbour-list check and FIRE's own vector work;
* a SHA-256 of the positions after those steps: equal digests mean the
  versions took the same trajectory bit for bit.

Versions: ``before`` (``--before DIR``, e.g. ``git worktree add --detach
/tmp/settle-before main``), ``after`` (this tree, numpy kernel) and, with
``--numba``, ``numba`` (this tree, ``GRANULAR_DOS_KERNEL=numba``; needs
``pip install ".[fast]"``).

Usage::

    python benchmarks/bench_kernel.py --sizes 1000 10000 30000 --before /tmp/settle-before \\
        --numba --json benchmarks/results/bench_kernel.json
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
AFTER = HERE.parent
sys.path.insert(0, str(HERE))
from bench_settle import make_params  # noqa: E402


def _bed(n: int, seed: int):
    """Parameters, radii and grains of the benchmark bed (this process's ``simulate``)."""
    from simulate.packing.placement import sphere_radii
    from simulate.packing.settle import make_grains

    p = make_params(n, seed, 1e-10)
    rng = np.random.default_rng(seed)
    r = sphere_radii(p.n_spheres, p.radius, p.polydispersity, p.size_distribution, rng)
    return p, rng, r, make_grains(p, r)


def deposited_state(n: int, seed: int, states: Path) -> Path:
    """The deposited bed's centres (m), made once and cached; the .npy file's path."""
    path = states / f"deposited_{n}_{seed}.npy"
    if path.exists():
        return path
    from simulate.packing.placement import insert_spheres
    from simulate.packing.settle import StageLog, _Monitor, auto_softening, deposit

    p, rng, r, g = _bed(n, seed)
    pos = insert_spheres(r, p.container, rng, p.insertion_fraction)
    es = auto_softening(g, float(pos[:, 2].max()))
    t0 = time.perf_counter()
    x = deposit(pos, g, p, es, _Monitor(False, None, 0.0), StageLog("deposition"))
    print(f"# N={n}: deposited in {time.perf_counter() - t0:.0f} s wall", flush=True)
    tmp = path.with_suffix(".tmp.npy")
    np.save(tmp, x)
    os.replace(tmp, path)
    return path


def _worker(n: int, seed: int, state: Path, calls: int, steps: int, out: Path) -> None:
    """Time forces() and FIRE steps in this process; write the record as JSON to ``out``."""
    import simulate.packing.forces as forces_mod
    import simulate.packing.settle as settle_mod

    _, _, r, g = _bed(n, seed)
    x = np.load(state)
    kernel = forces_mod.DynamicsKernel(g, 0.1 * float(r.min()), 1.0)
    t0 = time.perf_counter()
    kernel.forces(x)  # builds the list (and compiles or loads the numba loops)
    first = time.perf_counter() - t0
    c0 = time.process_time()
    for _ in range(calls):
        kernel.forces(x)
    per_call = (time.process_time() - c0) / calls
    log = settle_mod.StageLog("FIRE")
    c0 = time.process_time()
    xf, _ = settle_mod.fire(x, g, 1e-30, steps, 1.0, settle_mod._Monitor(False, None, 0.0), log)
    per_step = (time.process_time() - c0) / log.steps
    rec = {"n": n, "pairs": int(kernel.nl.i.size), "first_call_s": first,
           "ms_per_forces": 1e3 * per_call, "ms_per_fire_step": 1e3 * per_step,
           "fire_steps": log.steps, "backend": getattr(kernel, "backend", "numpy"),
           "positions_sha256": hashlib.sha256(np.ascontiguousarray(xf).tobytes()).hexdigest(),
           "source": forces_mod.__file__}
    out.write_text(json.dumps(rec))


def run_one(tree: Path, kernel: str, n: int, seed: int, state: Path, calls: int, steps: int,
            workdir: Path) -> dict:
    """One version's record from a fresh subprocess (``PYTHONPATH`` = ``tree``)."""
    out = workdir / f"{tree.name}_{kernel}_{n}.json"
    env = dict(os.environ, PYTHONPATH=str(tree), GRANULAR_DOS_KERNEL=kernel,
               OPENBLAS_NUM_THREADS=os.environ.get("OPENBLAS_NUM_THREADS", "1"))
    proc = subprocess.run([sys.executable, str(Path(__file__).resolve()), "--_worker", str(n),
                           str(seed), str(state), str(calls), str(steps), str(out)],
                          env=env, capture_output=True, text=True, check=False)
    if proc.returncode != 0 or not out.exists():
        return {"n": n, "error": proc.stderr[-2000:]}
    return json.loads(out.read_text())


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark; print the table (and write JSON with ``--json``)."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[1000, 10000, 30000])
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--before", type=Path, default=None,
                    help="source tree of the version to compare with (its simulate/ package)")
    ap.add_argument("--numba", action="store_true", help="also time this tree's numba kernel")
    ap.add_argument("--calls", type=int, default=300, help="forces() calls timed per version")
    ap.add_argument("--steps", type=int, default=2000, help="FIRE steps timed per version")
    ap.add_argument("--states", type=Path, default=None,
                    help="directory caching the deposited beds (default: a temporary one)")
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--_worker", nargs=6, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args._worker:
        n, seed, state, calls, steps, out = args._worker
        _worker(int(n), int(seed), Path(state), int(calls), int(steps), Path(out))
        return 0
    if args.calls < 1 or args.steps < 1:
        ap.error("--calls and --steps must be at least 1")
    versions = [("after", AFTER, "numpy")]
    if args.before is not None:
        if not (args.before / "simulate" / "packing" / "forces.py").exists():
            ap.error(f"--before {args.before}: no simulate/packing/forces.py there")
        versions.insert(0, ("before", args.before.resolve(), "numpy"))
    if args.numba:
        versions.append(("numba", AFTER, "numba"))
    load0 = os.getloadavg()
    print(f"# load average {load0[0]:.1f} on {os.cpu_count()} cores, OPENBLAS_NUM_THREADS="
          f"{os.environ.get('OPENBLAS_NUM_THREADS', 'unset')}; CPU ms", flush=True)
    print(f"{'N':>6} {'pairs':>7} {'version':<8}{'ms/forces':>10}{'ms/FIRE step':>13}"
          f"{'speed-up':>9}{'same path':>10}", flush=True)
    records = []
    with tempfile.TemporaryDirectory(prefix="bench-kernel-") as tmp:
        states = args.states or Path(tmp)
        states.mkdir(parents=True, exist_ok=True)
        for n in args.sizes:
            state = deposited_state(n, args.seed, states)
            rows = []
            for label, tree, kernel in versions:
                rec = run_one(tree, kernel, n, args.seed, state, args.calls, args.steps,
                              Path(tmp))
                rec["version"] = label
                rows.append(rec)
                records.append(rec)
                if "error" in rec:
                    print(f"{n:>6} {'':>7} {label:<8} failed: {rec['error'].splitlines()[-1]}",
                          flush=True)
                    continue
                ref = rows[0]
                speed = (ref["ms_per_fire_step"] / rec["ms_per_fire_step"]
                         if "error" not in ref else float("nan"))
                same = rec["positions_sha256"] == ref.get("positions_sha256")
                print(f"{n:>6} {rec['pairs']:>7} {label:<8}{rec['ms_per_forces']:>10.3f}"
                      f"{rec['ms_per_fire_step']:>13.3f}{speed:>8.2f}x"
                      f"{'yes' if same else 'NO':>10}", flush=True)
    load1 = os.getloadavg()
    print(f"# load average {load1[0]:.1f} at the end; speed-up = the first version's ms per"
          f" FIRE step / each one's; same path: positions after {args.steps} FIRE steps equal"
          f" bit for bit to the first version's")
    if args.json is not None:
        from invert.common.files import write_text

        write_text(args.json, json.dumps({"records": records, "loadavg_start": load0,
                                          "loadavg_end": load1, "steps": args.steps,
                                          "calls": args.calls}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
