"""Benchmark: stage times of ``simulate.packing.settle`` against a previous version, in one run
(issue 4).

Settles N equal glass spheres (R = 1 mm) in the geometry of
``benchmarks/bench_packing.py`` (a box of sides 0.02 m (N/314)^{1/3}, periodic
along y, so the bed keeps its shape as N grows) to max_i |F_net,i| ≤ tol m_i g
(default 1e-10), with the code of this work tree ("after") and, if
``--before DIR`` is given, with the ``simulate`` package of another source tree
("before", e.g. ``git worktree add /tmp/settle-before <commit>``). Each settle
runs in a fresh subprocess (``PYTHONPATH`` = the tree), the two versions
interleaved per (N, seed) so both see the same machine load.

Printed per run: wall seconds of each stage (placement, deposition, FIRE,
Newton), total wall and CPU seconds (CPU time is the steadier figure on a
shared machine), steps per stage, wall milliseconds per deposition and per
FIRE step (the step counts are chaotic: a rounding-level change of the force
sums sends the bed down another path, so the cost per step is the figure a
kernel change is judged by), the time at which the true-moduli residual
first reached 1e-6 m g, the final residual, peak resident memory; then the
ratio of the first version's time to each other's (the speed-up) per N, and the growth exponent b of
t ∝ N^b (least squares on log t against log N, over the seeds' mean times).

Usage::

    python benchmarks/bench_settle.py --sizes 314 1000 --seeds 1 2 --before /tmp/settle-before
    python benchmarks/bench_settle.py --sizes 314 1000 3000 10000 --json out.json
    python benchmarks/bench_settle.py --sizes 1000 3000 --fire-tols 1e-2 1e-4   # side by side
    python benchmarks/bench_settle.py --sizes 1000 --before /tmp/settle-before --numba
"""

from __future__ import annotations

import argparse
import json
import math
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
AFTER = HERE.parent
N_REF, WIDTH_REF = 314, 0.02
STAGES = ("placement", "deposition", "FIRE", "Newton")


def make_params(n: int, seed: int, tol: float, radius: float = 1e-3,
                fire_tol: float | None = None, placement: str | None = None):
    """PackingParams of N glass spheres in a box of sides 0.02 m (N/314)^{1/3} (bench_packing's).

    Parameters
    ----------
    n : int
        Number of spheres.
    seed : int
        Seed of radii and placement.
    tol : float
        Force tolerance in units of m g.
    radius : float, optional
        Sphere radius in m.
    fire_tol : float, optional
        Tolerance (m g) of every FIRE level (default: PackingParams' own).
    placement : str, optional
        ``PackingParams.placement`` (default: PackingParams' own).

    Returns
    -------
    simulate.packing.params.PackingParams
        The parameters.
    """
    from simulate.model.container import Container
    from simulate.model.material import get_material
    from simulate.packing.params import PackingParams

    side = WIDTH_REF * (n / N_REF) ** (1.0 / 3.0)
    extra = {} if fire_tol is None else {"fire_tol": fire_tol}
    if placement is not None:
        extra["placement"] = placement
    return PackingParams(n_spheres=n, radius=radius, container=Container(side, side),
                         material=get_material("glass"), seed=seed, tol=tol, **extra)


def time_to(history: list, seconds: list, tol: float) -> float:
    """Seconds at which the residual first fell to ``tol`` m g at the true moduli.

    Counts entries from the first Newton entry on (earlier residuals are at
    softened moduli), as ``bench_packing.time_to_residuals`` does.
    """
    start = next((k for k, h in enumerate(history) if h[0] == "Newton"), None)
    if start is None or len(seconds) != len(history):
        return math.nan
    return next((seconds[k] for k in range(start, len(history)) if history[k][2] <= tol),
                math.nan)


def _worker(n: int, seed: int, tol: float, out: Path, fire_tol: float | None = None) -> None:
    """One settle in this process; writes its record as JSON to ``out``."""
    import simulate.packing.settle as settle_mod

    params = make_params(n, seed, tol, fire_tol=fire_tol)
    t0, c0 = time.perf_counter(), time.process_time()
    try:
        pk = settle_mod.settle(params, progress=False)
        error = ""
    except settle_mod.NotConvergedError as exc:
        pk, error = exc.packing, str(exc)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    rec = {"n": n, "seed": seed, "wall": wall, "cpu": cpu, "stage_seconds": pk.timing["seconds"],
           "steps": {s["name"]: s["steps"] for s in pk.stages},
           "fire_levels": next((s.get("levels", []) for s in pk.stages if s["name"] == "FIRE"),
                               []),
           "residual": pk.residual, "converged": pk.converged, "error": error,
           "t_1e-6": time_to(pk.history, pk.timing.get("history_seconds", []), 1e-6),
           "peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
           "source": settle_mod.__file__}
    tmp = out.with_suffix(".tmp")
    tmp.write_text(json.dumps(rec))
    os.replace(tmp, out)


def run_one(tree: Path, n: int, seed: int, tol: float, timeout: float, workdir: Path,
            fire_tol: float | None = None, kernel: str = "numpy") -> dict:
    """Settle in a fresh subprocess importing ``simulate`` from ``tree``; its record.

    ``kernel`` is passed as $GRANULAR_DOS_KERNEL (the force kernel of trees that have a
    choice; older trees ignore it).
    """
    out = workdir / f"{tree.name}_{n}_{seed}_{fire_tol}_{kernel}.json"
    env = dict(os.environ, PYTHONPATH=str(tree), GRANULAR_DOS_KERNEL=kernel)
    try:
        proc = subprocess.run([sys.executable, str(Path(__file__).resolve()), "--_worker",
                               str(n), str(seed), repr(tol), str(out), repr(fire_tol)],
                              env=env,
                              capture_output=True, text=True, timeout=timeout, check=False)
    except subprocess.TimeoutExpired:
        return {"n": n, "seed": seed, "error": f"timeout after {timeout:g} s", "wall": math.nan,
                "cpu": math.nan}
    if proc.returncode != 0 or not out.exists():
        return {"n": n, "seed": seed, "error": proc.stderr[-2000:], "wall": math.nan,
                "cpu": math.nan}
    return json.loads(out.read_text())


def exponent(ns: list[int], ts: list[float]) -> float:
    """Least-squares b of t ∝ N^b (NaN with fewer than two finite points)."""
    pts = [(math.log(n), math.log(t)) for n, t in zip(ns, ts, strict=True)
           if t > 0 and math.isfinite(t)]
    if len(pts) < 2:
        return math.nan
    x, y = np.array(pts).T
    return float(np.polyfit(x, y, 1)[0])


def _row(label: str, r: dict) -> str:
    if r.get("error") and not r.get("stage_seconds"):
        return f"{r['n']:>6} {r['seed']:>4} {label:<12} failed: {r['error'].splitlines()[-1]}"
    s = r["stage_seconds"]
    steps = r["steps"]
    return (f"{r['n']:>6} {r['seed']:>4} {label:<12}"
            + "".join(f"{s.get(k, math.nan):>11.1f}" for k in STAGES)
            + f"{r['wall']:>8.1f}{r['cpu']:>8.1f}{r['t_1e-6']:>8.1f}"
            + f"{steps.get('deposition', 0):>8}{steps.get('FIRE', 0):>8}"
            + f"{steps.get('Newton', 0):>5}"
            + f"{_per_step(s, steps, 'deposition'):>7.2f}{_per_step(s, steps, 'FIRE'):>7.2f}"
            + f"{r['residual']:>9.1e}{r['peak_mb']:>8.0f}"
            + ("" if r["converged"] else "  NOT CONVERGED"))


def _mean(values: list[float]) -> float:
    """Mean of the finite values (NaN if none: every run failed or timed out)."""
    ok = [v for v in values if math.isfinite(v)]
    return sum(ok) / len(ok) if ok else math.nan


def _per_step(seconds: dict, steps: dict, stage: str) -> float:
    """Wall milliseconds per step of a stage (NaN without steps)."""
    k = steps.get(stage, 0)
    return 1e3 * seconds.get(stage, math.nan) / k if k else math.nan


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark; print the table (and write JSON with ``--json``)."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[314, 1000, 3000])
    ap.add_argument("--seeds", type=int, nargs="+", default=[1])
    ap.add_argument("--tol", type=float, default=1e-10, help="force tolerance in m g")
    ap.add_argument("--before", type=Path, default=None,
                    help="source tree of the version to compare with (its simulate/ package)")
    ap.add_argument("--timeout", type=float, default=1800.0, help="seconds per settle")
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--fire-tols", type=float, nargs="+", default=None,
                    help="FIRE level tolerances (m g) to compare side by side, each a version"
                         " (default: PackingParams' fire_tol only)")
    ap.add_argument("--numba", action="store_true",
                    help="also settle with this tree's numba force kernel (pip install"
                         " '.[fast]'), as the version 'numba'")
    ap.add_argument("--_worker", nargs=5, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args._worker:
        n, seed, tol, out, ftol = args._worker
        _worker(int(n), int(seed), float(tol), Path(out),
                None if ftol == "None" else float(ftol))
        return 0
    if args.fire_tols is not None and not all(0 < t < math.inf for t in args.fire_tols):
        ap.error("--fire-tols: every tolerance must be a finite number > 0")
    base = [("after", AFTER)]
    if args.before is not None:
        if not (args.before / "simulate" / "packing" / "settle.py").exists():
            ap.error(f"--before {args.before}: no simulate/packing/settle.py there")
        base.insert(0, ("before", args.before.resolve()))
    # a version is a (tree, FIRE tolerance) pair; without --fire-tols the trees' defaults
    if args.numba:
        base.append(("numba", AFTER))
    trees = [(label if args.fire_tols is None else f"{label}@{ft:g}", tree, ft)
             for label, tree in base for ft in (args.fire_tols or [None])]
    print(f"# settle to {args.tol:g} m g; load average {os.getloadavg()[0]:.1f} on"
          f" {os.cpu_count()} cores; times in s")
    print(f"{'N':>6} {'seed':>4} {'version':<12}" + "".join(f"{k:>11}" for k in STAGES)
          + f"{'wall':>8}{'cpu':>8}{'t(1e-6)':>8}{'dep st':>8}{'FIRE st':>8}{'Nwt':>5}"
          + f"{'ms/dep':>7}{'ms/FIRE':>7}{'residual':>9}{'peak MB':>8}", flush=True)
    records: list[dict] = []
    with tempfile.TemporaryDirectory(prefix="bench-settle-") as tmp:
        for n in args.sizes:
            for seed in args.seeds:
                for label, tree, ftol in trees:
                    kernel = "numba" if label.startswith("numba") else "numpy"
                    r = run_one(tree, n, seed, args.tol, args.timeout, Path(tmp), ftol, kernel)
                    r["version"] = label
                    records.append(r)
                    print(_row(label, r), flush=True)
    print("\n# mean over seeds; speed-up = the first version's time / each other's")
    summary: dict = {}
    for label, _, _ in trees:
        rows = [r for r in records if r["version"] == label]
        summary[label] = {n: {k: _mean([r[k] for r in rows if r["n"] == n])
                              for k in ("wall", "cpu")} for n in args.sizes}
    for n in args.sizes:
        line = f"N={n:>6}: " + ", ".join(
            f"{lab} wall {summary[lab][n]['wall']:.1f} s cpu {summary[lab][n]['cpu']:.1f} s"
            for lab, _, _ in trees)
        if len(trees) > 1:
            b = summary[trees[0][0]][n]
            for lab, _, _ in trees[1:]:
                a = summary[lab][n]
                line += (f"; speed-up {trees[0][0]}/{lab} wall {b['wall'] / a['wall']:.2f}x"
                         f" cpu {b['cpu'] / a['cpu']:.2f}x")
        print(line)
    for lab, _, _ in trees:
        if len(set(args.sizes)) < 2:
            print(f"growth exponent ({lab}): needs at least two sizes (--sizes N1 N2 ...)")
            continue
        print(f"growth exponent ({lab}): wall t ∝ N^"
              f"{exponent(args.sizes, [summary[lab][n]['wall'] for n in args.sizes]):.2f},"
              f" cpu t ∝ N^"
              f"{exponent(args.sizes, [summary[lab][n]['cpu'] for n in args.sizes]):.2f}")
    if args.json is not None:
        from invert.common.files import write_text  # the parent's tree only (workers: --before)

        write_text(args.json, json.dumps({"records": records, "summary": summary,
                                          "loadavg": os.getloadavg()}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
