"""Diagnostic (issue 16): the settle's FIRE work against re-relaxing its own perturbed equilibrium.

Settles N glass spheres (R = 1 mm) in ``bench_settle.py``'s geometry (a box of sides
0.02 m (N/314)^{1/3}, periodic along y) with today's settler to 1e-10 m g, then
perturbs that exact equilibrium and brings it back with the settler's FIRE 2.0
(``simulate.packing.settle.fire``, the same loop and kernel the settle runs):

* ``moduli xq``: every contact modulus times q at the same weights (q > 1 is one
  step of the settle's stiffening ladder when q = 10; the overlaps must shrink
  by q^{-2/3});
* ``jitter a``: every centre moved by a Gaussian of a R per component.

For each it records the FIRE steps (and CPU seconds) to 1e-2, 1e-3, 1e-4 and
1e-6 m g, how far the spheres moved from the equilibrium (median and largest
|Δx|/R) and how many contacts opened and formed. Printed: one row per
perturbation and the ratio of the settle's own FIRE steps to the perturbation's
steps to 1e-6 m g — how many times the settle's FIRE work exceeds an elastic
re-relaxation of the bed it ends in. No timed assertion; FIRE step counts do not
depend on the machine's load.

Usage::

    python benchmarks/settle_perturb.py --sizes 1000 --seeds 1
    python benchmarks/settle_perturb.py --sizes 1000 3000 10000 --seeds 1 \
        --json benchmarks/results/settle_perturb.json
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent))

TOLS = (1e-2, 1e-3, 1e-4, 1e-6)
PERTURBATIONS = (("moduli", 1.1), ("moduli", 2.0), ("moduli", 10.0), ("moduli", 0.1),
                 ("jitter", 1e-5), ("jitter", 1e-4), ("jitter", 1e-3))


def contact_set(x: np.ndarray, grains, e_scale: float) -> set[tuple[int, int]]:
    """Sphere pairs (i < j) that overlap at centres ``x`` (m) and moduli × ``e_scale``."""
    from simulate.packing.forces import NeighbourList, precise_contacts
    nl = NeighbourList(grains, skin=0.1 * float(grains.radii.min()))
    nl.build(x)
    st = precise_contacts(x, np.zeros_like(x), grains, nl, e_scale)
    return {(int(min(i, j)), int(max(i, j))) for i, j in zip(st.pi, st.pj, strict=True)}


def perturb(x0: np.ndarray, grains, kind: str, amount: float, length: float,
            seed: int) -> dict:
    """Perturb the equilibrium ``x0`` (m) and re-relax it with the settler's FIRE.

    Parameters
    ----------
    x0 : ndarray, shape (N, 3)
        The settled centres in m.
    grains : simulate.packing.forces.Grains
        The spheres (true moduli).
    kind : {"moduli", "jitter"}
        Moduli × ``amount``, or every centre moved by N(0, (amount R̄)²) per component.
    amount : float
        The factor q, or the jitter a in mean radii.
    length : float
        The container's periodic length along y in m (for the displacements).
    seed : int
        Seed of the jitter.

    Returns
    -------
    dict
        Steps, CPU s, residual per tolerance; displacement (median, max, in R̄) and
        contacts opened and formed at 1e-6 m g.
    """
    import simulate.packing.settle as S
    rbar = float(grains.radii.mean())
    x = x0.copy()
    e = 1.0
    if kind == "moduli":
        e = amount
    else:
        x += amount * rbar * np.random.default_rng(seed).standard_normal(x.shape)
        x[:, 2] = np.maximum(x[:, 2], grains.radii)
    monitor = S._Monitor(False, None, time.perf_counter())
    stages = []
    for tol in TOLS:
        log = S.StageLog("FIRE")
        c = time.process_time()
        x, res = S.fire(x, grains, tol, 4_000_000, e, monitor, log)
        stages.append({"tol": tol, "steps": log.steps, "cpu_s": time.process_time() - c,
                       "residual": res})
    d = x - x0
    d[:, 1] -= length * np.rint(d[:, 1] / length)
    dist = np.linalg.norm(d, axis=1) / rbar
    before, after = contact_set(x0, grains, 1.0), contact_set(x, grains, e)
    return {"kind": kind, "amount": amount, "stages": stages,
            "steps_to_1e-6": sum(s["steps"] for s in stages),
            "cpu_to_1e-6": sum(s["cpu_s"] for s in stages),
            "disp_median_R": float(np.median(dist)), "disp_max_R": float(dist.max()),
            "contacts": len(before), "opened": len(before - after), "formed": len(after - before)}


def run(n: int, seed: int) -> dict:
    """Settle (n, seed) with today's settler, then every perturbation of :data:`PERTURBATIONS`."""
    from bench_settle import make_params

    import simulate.packing.settle as S
    params = make_params(n, seed, 1e-10)
    c = time.process_time()
    pk = S.settle(params, progress=False)
    settle_cpu = time.process_time() - c
    fire_steps = next(s for s in pk.stages if s["name"] == "FIRE")["steps"]
    grains = S.make_grains(params, np.asarray(pk.radii, dtype=float))
    x0 = np.array(pk.positions, dtype=float)
    rows = []
    for kind, amount in PERTURBATIONS:
        rows.append(perturb(x0, grains, kind, amount, params.container.length, seed))
        r = rows[-1]
        print(f"  N = {n}, seed {seed}, {kind} {amount:g}: {r['steps_to_1e-6']} steps to 1e-6 m g, "
              f"median |dx| {r['disp_median_R']:.1e} R, opened/formed {r['opened']}/{r['formed']}",
              file=sys.stderr, flush=True)
    return {"n": n, "seed": seed, "settle_cpu_s": settle_cpu, "settle_fire_steps": fire_steps,
            "settle_residual": pk.residual,
            "perturbations": rows}


def table(records: list[dict]) -> str:
    """The printed table: one row per (N, seed, perturbation)."""
    head = ("| N | seed | settle FIRE steps (CPU s) | perturbation | FIRE steps to 1e-2 / 1e-3 / "
            "1e-4 / 1e-6 m g | CPU s | median / max |Δx| (R) | contacts opened / formed (of) "
            "| settle steps / these |")
    lines = [head, "|" + "---|" * 10]
    for rec in records:
        settle = f"{rec['settle_fire_steps']} ({rec['settle_cpu_s']:.1f})"
        for r in rec["perturbations"]:
            steps = " / ".join(str(s["steps"]) for s in r["stages"])
            ratio = rec["settle_fire_steps"] / max(r["steps_to_1e-6"], 1)
            label = f"moduli × {r['amount']:g}" if r["kind"] == "moduli" \
                else f"jitter {r['amount']:g} R"
            lines.append(f"| {rec['n']} | {rec['seed']} | {settle} | {label} | {steps} | "
                         f"{r['cpu_to_1e-6']:.1f} | {r['disp_median_R']:.1e} / "
                         f"{r['disp_max_R']:.1e} | {r['opened']} / {r['formed']} "
                         f"({r['contacts']}) | {ratio:.0f} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Run the diagnostic; print the table; write ``--json`` atomically."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[1000])
    ap.add_argument("--seeds", type=int, nargs="+", default=[1])
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    records = [run(n, s) for n in args.sizes for s in args.seeds]
    print(table(records))
    if args.json is not None:
        from invert.common.files import write_text
        write_text(args.json, json.dumps({"records": records}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
