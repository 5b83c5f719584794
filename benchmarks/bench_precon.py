"""Preconditioned relaxation against the settler's FIRE, from the state Newton starts from.

Issue 16 (settling that scales). The cost of ``simulate.packing.settle`` at large N
is FIRE's creep at the true moduli from 10⁻² to 10⁻³ m g (benchmarks/README.md).
This script builds, per (N, seed), the state the settler's Newton stage starts
from — the ``bench_settle.py`` geometry, MD deposition and the FIRE stiffening
ladder to 10⁻² m g at the true moduli, as ``relax_trials.py`` does — and runs
from that one state, one method after the other in this process (CPU seconds by
``time.process_time``):

* ``fire``: the settler's FIRE 2.0 (:func:`simulate.packing.settle.fire`) to 10⁻³ m g,
  then on to 10⁻⁶ m g;
* ``lbfgs-exp``: L-BFGS with the Exp connectivity preconditioner of Packwood et al.,
  J. Chem. Phys. 144, 164109 (2016) (:mod:`simulate.packing.precon`, A = 3,
  r_cut = 2 r_nn, c_stab = 0.1, μ per component fitted to the stiffness K);
* ``lbfgs-contact``: the same with the scalar Laplacian weighted by the contact
  stiffnesses (plus 10⁻² k̄ × Exp on near, non-touching pairs);
* ``lbfgs-stiffness``: L-BFGS preconditioned by K + 0.1 k̄ I (K the stiffness matrix
  of Eq. 21, 3N × 3N, k̄ its mean diagonal), factorised once per rebuild;
* ``fire-stiffness``: FIRE 2.0 with the mass matrix replaced by K + 0.1 k̄ I;

each to 10⁻⁶ m g or its CPU budget; then the settler's Newton
(:func:`simulate.packing.settle.newton`) from every method's 10⁻⁶ m g state to 10⁻¹⁰ m g.
Printed: iterations (FIRE steps) and CPU seconds to 10⁻³ and 10⁻⁶ m g, the energy gained
(in Σ m g R / N, from the start state), Newton's iterations and seconds, and the ratio of
FIRE's CPU seconds to each method's (> 1: the method is faster).

Usage::

    python benchmarks/bench_precon.py --sizes 314 1000 2000 --json out.json --cache /tmp/states
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent))

from bench_settle import make_params  # noqa: E402
from precon_relax import Preconditioner, precon_fire, precon_lbfgs  # noqa: E402
from relax_trials import _ladder_state  # noqa: E402

import simulate.packing.settle as settle_mod  # noqa: E402
from invert.common.files import write_text  # noqa: E402
from simulate.packing.forces import NeighbourList, fast_contacts  # noqa: E402

METHODS = ("fire", "lbfgs-exp", "lbfgs-contact", "lbfgs-stiffness", "fire-stiffness")
MARKS = (1e-3, 1e-6)


class _OutOfBudget(Exception):
    pass


def energy(x: np.ndarray, grains) -> float:
    """U = Σ_c (8/15) E* √R* δ^{5/2} + Σ m g z in J at centres x (m)."""
    nl = NeighbourList(grains, 0.1 * float(grains.radii.min()))
    nl.build(x)
    st = fast_contacts(x, grains, nl)
    return st.elastic_energy(grains) + float(np.sum(grains.weights * x[:, 2]))


def state(n: int, seed: int, cache: Path | None):
    """The 10⁻² m g state at the true moduli (from ``cache`` if there) and its grains."""
    path = None if cache is None else cache / f"precon_state_{n}_{seed}.npz"
    if path is not None and path.exists():
        d = np.load(path)
        grains = settle_mod.make_grains(make_params(n, seed, 1e-10), d["radii"])
        return d["x"], grains, {"ladder_fire_steps": d["steps"].tolist(), "cached": str(path)}
    x, grains, rec = _ladder_state(n, seed)
    if path is not None:
        cache.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".tmp.npz")
        np.savez(tmp, x=x, radii=grains.radii, steps=np.array(rec["ladder_fire_steps"]))
        os.replace(tmp, path)
    return x, grains, rec


def run_method(method: str, x0: np.ndarray, grains, budget: float) -> dict:
    """One method from x0 to 10⁻⁶ m g (or the CPU budget in s); its record."""
    marks: dict = {}
    last = {"it": 0, "res": math.nan, "best": math.inf}
    t0 = time.process_time()

    def record(it: int, res: float) -> None:
        now = time.process_time() - t0
        last.update(it=it, res=res, best=min(last["best"], res))
        for m in MARKS:
            if res <= m and str(m) not in marks:
                marks[str(m)] = {"iterations": it, "cpu": now}
        if now > budget:
            raise _OutOfBudget

    rec: dict = {"method": method}
    xf = None
    try:
        if method == "fire":
            mon = settle_mod._Monitor(False, None, time.perf_counter())
            steps = 0
            x = x0
            for m in MARKS:
                log = settle_mod.StageLog("FIRE")
                x, res = settle_mod.fire(x, grains, m, 10 ** 8, 1.0, mon, log)
                steps += log.steps
                record(steps, res)
            xf = x
        elif method.startswith("lbfgs"):
            kind = method.split("-", 1)[1]
            pc = Preconditioner(grains, kind=kind,
                                   c_stab=0.1 if kind != "contact" else 1e-4)
            run = precon_lbfgs(x0, grains, MARKS[-1], 10 ** 8, precon=pc, record=record)
            xf = run.positions
            rec["precon_builds"] = run.precon_builds
            rec["evaluations"] = run.evaluations
            rec["stopped_by"] = run.stopped_by
        elif method == "fire-stiffness":
            pc = Preconditioner(grains, kind="stiffness", c_stab=0.1)
            run = precon_fire(x0, grains, MARKS[-1], 10 ** 8, precon=pc, record=record)
            xf = run.positions
            rec["stopped_by"] = run.stopped_by
        else:
            raise ValueError(method)
    except _OutOfBudget:
        rec["stopped_by"] = f"CPU budget {budget:g} s"
    rec.update({"cpu": time.process_time() - t0, "iterations": last["it"],
                "residual": last["res"], "best_residual": last["best"], "marks": marks})
    mgr = float(np.mean(grains.weights * grains.radii))
    if xf is not None:
        rec["energy_gain_per_mgR"] = (energy(x0, grains) - energy(xf, grains)) / mgr / grains.n
        mon = settle_mod._Monitor(False, None, time.perf_counter())
        log = settle_mod.StageLog("Newton")
        t1 = time.process_time()
        nr = settle_mod.newton(xf, grains, 1e-10, 200, mon, log)
        rec["newton"] = {"iterations": log.steps, "cpu": time.process_time() - t1,
                         "residual": nr.residual, "converged": nr.converged,
                         "message": nr.message}
    return rec


def _fmt(m: dict | None, key: str, f: str) -> str:
    return format(m[key], f) if m else "—"


def main(argv: list[str] | None = None) -> int:
    """Run the comparison; print the table (and write JSON with ``--json``)."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[314, 1000])
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--methods", nargs="+", default=["fire", "lbfgs-exp", "lbfgs-stiffness"],
                    choices=METHODS)
    ap.add_argument("--budget", type=float, default=None,
                    help="CPU seconds per method (default: 3 x FIRE's to 1e-6 m g)")
    ap.add_argument("--cache", type=Path, default=None,
                    help="directory for the 1e-2 m g states (reused when present)")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    print(f"# from the FIRE ladder's 1e-2 m g state at the true moduli, seed {args.seed};"
          f" load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores,"
          f" OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS', 'unset')};"
          " CPU seconds", flush=True)
    print(f"{'N':>6} {'method':<16}{'it 1e-3':>9}{'cpu 1e-3':>9}{'it 1e-6':>9}{'cpu 1e-6':>9}"
          f"{'ratio3':>8}{'ratio6':>8}{'dU/NmgR':>10}{'Newton it/cpu':>15}  stop", flush=True)
    records = []
    for n in args.sizes:
        x0, grains, srec = state(n, args.seed, args.cache)
        fire_cpu: dict = {}
        methods = ["fire"] + [m for m in args.methods if m != "fire"]
        for method in methods:
            budget = args.budget or (3.0 * fire_cpu.get("1e-06", math.inf)
                                     if method != "fire" else math.inf)
            r = run_method(method, x0, grains, budget)
            r.update({"n": n, "seed": args.seed, "state": srec,
                      "loadavg": os.getloadavg()[0]})
            records.append(r)
            mk = r["marks"]
            if method == "fire":
                fire_cpu = {k: v["cpu"] for k, v in mk.items()}
            ratios = [fire_cpu.get(k, math.nan) / mk[k]["cpu"] if k in mk else math.nan
                      for k in ("0.001", "1e-06")]
            nw = r.get("newton")
            print(f"{n:>6} {method:<16}{_fmt(mk.get('0.001'), 'iterations', 'd'):>9}"
                  f"{_fmt(mk.get('0.001'), 'cpu', '.1f'):>9}"
                  f"{_fmt(mk.get('1e-06'), 'iterations', 'd'):>9}"
                  f"{_fmt(mk.get('1e-06'), 'cpu', '.1f'):>9}"
                  f"{ratios[0]:>8.2f}{ratios[1]:>8.2f}"
                  f"{r.get('energy_gain_per_mgR', math.nan):>10.2e}"
                  + (f"{nw['iterations']:>8d}/{nw['cpu']:<6.1f}" if nw else f"{'—':>15}")
                  + f"  {r.get('stopped_by', 'tolerance')}"
                  + (f" (best {r['best_residual']:.1e} m g)" if '1e-06' not in mk else ""),
                  flush=True)
    if args.json is not None:
        write_text(args.json, json.dumps({"records": records, "loadavg": os.getloadavg()},
                                         indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
