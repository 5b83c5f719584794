"""Benchmark (issue 16): settling from a ballistic-deposition bed against today's insertion gas.

Settles N equal glass spheres (R = 1 mm) in ``bench_settle.py``'s geometry (box
sides 0.02 m (N/314)^{1/3}, periodic y) to max_i |F_net,i| ≤ tol m_i g with
``PackingParams(placement="insertion")`` (random sequential insertion → damped MD
deposition → FIRE ladder → Newton) and ``placement="deposition"`` (sequential
ballistic deposition with rolling → FIRE at the true moduli → Newton), same N,
seed and container. Each settle runs in a fresh subprocess; with ``--concurrent``
the two placements of one (N, seed) run at the same time, one core each, so both
see the same machine load.

Printed per run: stage wall seconds, wall and CPU seconds, FIRE steps, Newton
iterations, final residual; for the deposition runs also how far the bed moved
from the deposited hard-sphere state to the settled one (max and median centre
displacement in units of R, mostly the Hertz overlaps plus any rearrangement)
and how many contacts changed (deposited contacts, gap < 1e-9 R, that are open
in the settled bed, and settled contacts that were not deposited contacts).
Then per placement the mean over seeds and the growth exponent of CPU time
with N.

Usage::

    python benchmarks/bench_deposition.py --sizes 314 1000 --seeds 1 2 --concurrent \
        --json benchmarks/results/bench_deposition.json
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
sys.path.insert(0, str(HERE))
from bench_settle import exponent, make_params, time_to  # noqa: E402

PLACEMENTS = ("insertion", "deposition")


def rearrangement(params, packing) -> dict:
    """Displacement and contact changes from the deposited hard-sphere bed to ``packing``.

    The deposited bed is rebuilt from the same seed (radii, then the drop points,
    as :func:`simulate.packing.settle.settle` draws them).
    """
    from scipy.spatial import cKDTree

    from simulate.packing.deposition import deposit_spheres
    from simulate.packing.placement import sphere_radii

    rng = np.random.default_rng(params.seed)
    radii = sphere_radii(params.n_spheres, params.radius, params.polydispersity,
                         params.size_distribution, rng)
    dep, _ = deposit_spheres(radii, params.container, rng)
    ly = params.container.length
    fin = packing.positions
    d = fin - dep
    d[:, 1] -= ly * np.round(d[:, 1] / ly)
    disp = np.linalg.norm(d, axis=1) / radii

    def pairs(pos: np.ndarray, tol: float) -> set[tuple[int, int]]:
        n = pos.shape[0]
        p = pos.copy()
        p[:, 1] %= ly
        img = np.vstack([p, p + [0, ly, 0], p - [0, ly, 0]])
        cand = cKDTree(img).query_pairs(2.0 * float(radii.max()) * (1 + 10 * tol),
                                        output_type="ndarray")
        i, j = cand[:, 0], cand[:, 1]
        keep = i < n
        i, j = i[keep], j[keep]
        gap = np.linalg.norm(img[i] - img[j], axis=1) - radii[i] - radii[j % n]
        ok = gap < tol * radii[i]
        return {(min(a, b), max(a, b)) for a, b in zip(i[ok], j[ok] % n, strict=True)}

    before = pairs(dep, 1e-9)
    after = pairs(fin, 0.0)
    median_overlap = float(np.median(packing.contacts.overlap / radii[packing.contacts.i]))
    return {"disp_max_R": float(disp.max()), "disp_median_R": float(np.median(disp)),
            "contacts_deposited": len(before), "contacts_settled": len(after),
            "contacts_opened": len(before - after), "contacts_formed": len(after - before),
            "median_overlap_R": median_overlap}


def _params(n: int, seed: int, tol: float, spec: str):
    """PackingParams of a variant: ``insertion``, ``deposition`` (FIRE at the true moduli),
    ``deposition@S`` (FIRE ladder from the moduli × S), ``deposition+md`` (the deposited bed
    as given positions: damped MD deposition at the automatic softening, then the ladder),
    ``slp`` (the deposited bed relaxed by the hard-sphere SLP, ``relaxation="slp"``),
    ``slp+insertion`` (the SLP from the insertion gas)."""
    import dataclasses

    if spec in ("slp", "slp+insertion"):
        place = "insertion" if spec == "slp+insertion" else "deposition"
        return dataclasses.replace(make_params(n, seed, tol, placement=place),
                                   relaxation="slp")
    if spec == "insertion":
        return make_params(n, seed, tol, placement="insertion")
    if spec == "deposition+md":
        return make_params(n, seed, tol, placement="insertion")
    base = make_params(n, seed, tol, placement="deposition")
    if spec.startswith("deposition@"):
        return dataclasses.replace(base, deposition_softening=float(spec.split("@", 1)[1]))
    return base


def _worker(n: int, seed: int, tol: float, placement: str, out: Path) -> None:
    """One settle in this process; writes its record as JSON to ``out``."""
    import simulate.packing.settle as settle_mod

    params = _params(n, seed, tol, placement)
    given = None
    if placement == "deposition+md":
        from simulate.packing.deposition import deposit_spheres

        rng = np.random.default_rng(seed)
        given, _ = deposit_spheres(np.full(n, params.radius), params.container, rng)
    t0, c0 = time.perf_counter(), time.process_time()
    try:
        pk = settle_mod.settle(params, progress=False, initial_positions=given)
        error = ""
    except settle_mod.NotConvergedError as exc:
        pk, error = exc.packing, str(exc)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    rec = {"n": n, "seed": seed, "placement": placement, "wall": wall, "cpu": cpu,
           "stage_seconds": pk.timing["seconds"],
           "steps": {s["name"]: s["steps"] for s in pk.stages},
           "fire_levels": next((s.get("levels", []) for s in pk.stages if s["name"] == "FIRE"),
                               []),
           "residual": pk.residual, "converged": pk.converged, "error": error,
           "t_1e-6": time_to(pk.history, pk.timing.get("history_seconds", []), 1e-6),
           "peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
           "load_start": os.getloadavg()[0]}
    slp = next((s for s in pk.stages if s["name"] == "SLP"), None)
    if slp is not None:
        rec["slp"] = {"lps": slp["steps"], "cycles": len(slp["cycles"]),
                      "stable": slp["stable"],
                      "unstable_modes": sum(len(c["unstable_eigenvalues_N_per_m"])
                                            for c in slp["cycles"])}
    if placement.startswith("deposition") or placement == "slp":
        import dataclasses

        rec["rearrangement"] = rearrangement(dataclasses.replace(params, placement="deposition"),
                                             pk)
    tmp = out.with_suffix(".tmp")
    tmp.write_text(json.dumps(rec))
    os.replace(tmp, out)


def _launch(n: int, seed: int, tol: float, placement: str, workdir: Path):
    out = workdir / f"{placement}_{n}_{seed}.json"
    env = dict(os.environ, PYTHONPATH=str(HERE.parent), OPENBLAS_NUM_THREADS="1")
    proc = subprocess.Popen([sys.executable, str(Path(__file__).resolve()), "--_worker",
                             str(n), str(seed), repr(tol), placement, str(out)], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    return proc, out


def _collect(proc, out: Path, n: int, seed: int, placement: str, timeout: float) -> dict:
    try:
        _, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.communicate()
        return {"n": n, "seed": seed, "placement": placement, "wall": math.nan,
                "cpu": math.nan, "error": f"timeout after {timeout:g} s"}
    if proc.returncode != 0 or not out.exists():
        return {"n": n, "seed": seed, "placement": placement, "wall": math.nan,
                "cpu": math.nan, "error": (err or "")[-2000:]}
    return json.loads(out.read_text())


def _row(r: dict) -> str:
    head = f"{r['n']:>6} {r['seed']:>4} {r['placement']:<11}"
    if "stage_seconds" not in r:
        return head + f" failed: {r['error'].strip().splitlines()[-1] if r['error'] else '?'}"
    s, st = r["stage_seconds"], r["steps"]
    second = "SLP" if "SLP" in s else "deposition"  # the MD deposition column holds the SLP
    line = (head + "".join(f"{s.get(k, math.nan):>8.1f}"
                           for k in ("placement", second, "FIRE", "Newton"))
            + f"{r['wall']:>8.1f}{r['cpu']:>8.1f}{st.get('FIRE', 0):>9}{st.get('Newton', 0):>5}"
            + f"{r['residual']:>9.1e}" + ("" if r["converged"] else "  NOT CONVERGED"))
    if r.get("slp"):
        q = r["slp"]
        line += (f"  SLP: {q['lps']} LPs in {q['cycles']} cycles, {q['unstable_modes']}"
                 f" unstable modes kicked, stable {q['stable']}")
    g = r.get("rearrangement")
    if g:
        line += (f"  moved max {g['disp_max_R']:.2e} R median {g['disp_median_R']:.2e} R;"
                 f" contacts {g['contacts_deposited']} deposited, {g['contacts_opened']} opened,"
                 f" {g['contacts_formed']} formed ({g['contacts_settled']} settled);"
                 f" median overlap {g['median_overlap_R']:.1e} R")
    return line


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark; print the table (and write JSON with ``--json``)."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[314, 1000])
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--tol", type=float, default=1e-10, help="force tolerance in m g")
    ap.add_argument("--placements", nargs="+", default=list(PLACEMENTS),
                    help="variants: insertion, deposition, deposition@S (FIRE ladder from the"
                         " moduli x S), deposition+md (the bed through the MD deposition),"
                         " slp (the bed relaxed by the hard-sphere SLP), slp+insertion")
    ap.add_argument("--concurrent", action="store_true",
                    help="run the placements of one (N, seed) at the same time")
    ap.add_argument("--timeout", type=float, default=3600.0, help="seconds per settle")
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--_worker", nargs=5, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args._worker:
        n, seed, tol, placement, out = args._worker
        _worker(int(n), int(seed), float(tol), placement, Path(out))
        return 0
    print(f"# settle to {args.tol:g} m g; load average {os.getloadavg()[0]:.1f} on"
          f" {os.cpu_count()} cores; OPENBLAS_NUM_THREADS=1; times in s"
          + ("; placements run concurrently" if args.concurrent else ""))
    print(f"{'N':>6} {'seed':>4} {'placement':<11}{'place':>8}{'dep/SLP':>8}{'FIRE':>8}"
          f"{'Newton':>8}{'wall':>8}{'cpu':>8}{'FIRE st':>9}{'Nwt':>5}{'residual':>9}",
          flush=True)
    records: list[dict] = []
    with tempfile.TemporaryDirectory(prefix="bench-deposition-") as tmp:
        for n in args.sizes:
            for seed in args.seeds:
                jobs = []
                for placement in args.placements:
                    jobs.append((placement, *_launch(n, seed, args.tol, placement, Path(tmp))))
                    if not args.concurrent:
                        r = _collect(jobs[-1][1], jobs[-1][2], n, seed, placement,
                                     args.timeout)
                        records.append(r)
                        print(_row(r), flush=True)
                if args.concurrent:
                    for placement, proc, out in jobs:
                        r = _collect(proc, out, n, seed, placement, args.timeout)
                        records.append(r)
                        print(_row(r), flush=True)
    print("\n# mean over seeds")
    summary: dict = {}
    for placement in args.placements:
        summary[placement] = {}
        for n in args.sizes:
            rows = [r for r in records if r["placement"] == placement and r["n"] == n
                    and math.isfinite(r["cpu"])]
            summary[placement][n] = {
                k: float(np.mean([r[k] for r in rows])) if rows else math.nan
                for k in ("wall", "cpu")}
            summary[placement][n]["fire_steps"] = float(
                np.mean([r["steps"].get("FIRE", 0) for r in rows])) if rows else math.nan
            print(f"N={n:>6} {placement:<11} wall {summary[placement][n]['wall']:.1f} s"
                  f" cpu {summary[placement][n]['cpu']:.1f} s"
                  f" FIRE steps {summary[placement][n]['fire_steps']:.0f}")
        if len(set(args.sizes)) > 1:
            b = exponent(args.sizes, [summary[placement][n]["cpu"] for n in args.sizes])
            bs = exponent(args.sizes, [summary[placement][n]["fire_steps"] for n in args.sizes])
            print(f"growth ({placement}): cpu t ∝ N^{b:.2f}, FIRE steps ∝ N^{bs:.2f}")
    if args.json is not None:
        from invert.common.files import write_text  # the parent's tree only (workers: --before)

        write_text(args.json, json.dumps({"records": records, "summary": summary,
                                          "loadavg": os.getloadavg()}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
