"""Benchmark: settling a gravity packing, granular-dos against LAMMPS (issue 4, speed/memory).

Same system in both codes: N equal frictionless Hertz spheres (the paper's
Eq. 19, F = (4/3) E* √R* δ^{3/2}), rigid frictionless walls at x = 0 and L_x, a
rigid floor, periodic y, open top, gravity; glass beads of R = 1 mm by default,
in a box whose sides grow as N^{1/3} (0.02 m x 0.02 m at N = 314), so the bed
keeps its shape as N grows. Both start from the same placement (the random
sequential insertion of ``simulate.packing.placement`` with the seed) and run the same
kind of protocol, read from granular-dos's own stage log: damped MD
deposition with moduli softened by the same factor, the same restitution,
drag, time step and landing criterion; FIRE 2.0 at the same modulus levels to
the same loose tolerance; then granular-dos polishes with Newton while LAMMPS
carries on with its FIRE (``min_style fire``, also FIRE 2.0) at the true moduli.

Measured, per N, in one run:

* ``t(1e-6)`` — wall time for each code to reach max_i |F_net,i| ≤ 1e-6 m g
  (deposition + minimisation; the placement is shared and not timed). For
  LAMMPS the sum of its "Loop time" over the stages (start-up, set-up and I/O
  excluded: the figure most favourable to LAMMPS; its process wall time is
  in the JSON). ``ratio`` = t_ours / t_lammps (target ≤ 1).
* ``t(1e-10)`` — granular-dos's full settle to 1e-10 m g; that time is the
  budget LAMMPS gets (``timer timeout``) with no tolerance, and ``LAMMPS res.
  @budget`` is the residual it reaches.
* every residual is judged by the same independent force loop
  (``benchmarks/lammps/hertz_forces.py``) on float64 positions; granular-dos's
  1e-10 packing is also given with its own double-double residual (float64
  positions alone resolve forces only to ~1e-8 m g: one ulp of a coordinate
  times a contact stiffness).
* ``peak MB`` — peak resident memory (``ru_maxrss``) of the granular-dos
  settle in a fresh subprocess (interpreter and imports included), target
  < 2 GB at N = 10 000; LAMMPS's own per-rank allocation is in the JSON.
* the growth exponent b of t ∝ N^b (least squares on log t vs log N).

Before timing, a force-law check puts a few overlapping spheres (a pair across
the periodic boundary, the floor, both side walls) into LAMMPS and into both
Python force loops and requires agreement to 1e-9 of the largest force.

Usage::

    python benchmarks/bench_packing.py                       # N = 314, 1000, 10000
    python benchmarks/bench_packing.py --sizes 314 1000 --seed 1 --json out.json
    python benchmarks/bench_packing.py --sizes 10000 --concurrent --lammps-cap 3600 --json big.json
    python benchmarks/bench_packing.py --report small.json big.json   # one table from both

``--concurrent`` runs the two codes side by side, one run each (granular-dos to
1e-10, its time to 1e-6 read from its residual history; LAMMPS to 1e-6 with a
cap, its residual at granular-dos's full time read from its thermo trace):
for large N on a time limit; the CPU seconds are then the fairer comparison.
LAMMPS runs on 1 MPI rank by default (``--nprocs``): on the 2 shared cores two
ranks were ~8x slower per step (ranks descheduled and waiting on each other).

Needs the benchmark extra: ``pip install -r benchmarks/requirements-lammps.txt``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE / "lammps"))

import hertz_forces  # noqa: E402
import lammps_run  # noqa: E402

N_REF, WIDTH_REF = 314, 0.02


# ----------------------------------------------------------------------------------------------
# the problem
# ----------------------------------------------------------------------------------------------

def make_params(n: int, *, seed: int, radius: float, material: str, tol: float,
                width_ref: float = WIDTH_REF):
    """PackingParams for N spheres in a box of sides width_ref (N/314)^{1/3} (m).

    Parameters
    ----------
    n : int
        Number of spheres.
    seed : int
        Seed of the placement.
    radius : float
        Sphere radius in m.
    material : str
        Preset name (``glass``, ``steel``).
    tol : float
        Force tolerance in units of m g.
    width_ref : float
        Box side in m at N = 314.

    Returns
    -------
    simulate.packing.params.PackingParams
        The parameters (monodisperse).
    """
    from simulate.model.container import Container
    from simulate.model.material import get_material
    from simulate.packing.params import PackingParams

    side = width_ref * (n / N_REF) ** (1.0 / 3.0)
    return PackingParams(n_spheres=n, radius=radius, container=Container(side, side),
                         material=get_material(material), seed=seed, tol=tol)


def placement(params) -> tuple[np.ndarray, np.ndarray]:
    """Radii (m) and the initial placement (m) ``simulate.packing.settle`` would draw from the
    seed."""
    from simulate.packing.placement import insert_spheres, sphere_radii

    rng = np.random.default_rng(params.seed)
    radii = sphere_radii(params.n_spheres, params.radius, params.polydispersity,
                         params.size_distribution, rng)
    pos = insert_spheres(radii, params.container, rng, params.insertion_fraction)
    return radii, pos


def lammps_system(params, positions: np.ndarray) -> lammps_run.System:
    """The same problem as a :class:`lammps_run.System` (SI)."""
    m = params.material
    return lammps_run.System(positions=positions, radius=params.radius, density=m.density,
                             young=m.youngs_modulus, poisson=m.poisson,
                             lx=params.container.width, ly=params.container.length,
                             gravity=params.gravity)


def lammps_protocol(params, ours: dict, tol: float, walls: str) -> lammps_run.Protocol:
    """LAMMPS's protocol, stage for stage the one granular-dos just ran (from its stage log).

    Deposition: the same softened moduli, restitution, drag rate, time step
    (the one granular-dos ended its deposition with), free-fall time, landing
    criterion (t > free-fall time and KE < 0.05 Σ m g R) and time limit. Then
    FIRE at each modulus level granular-dos's FIRE stage visited, to
    ``params.fire_tol``, except that at the true moduli LAMMPS's FIRE carries on
    to ``tol`` (LAMMPS has no Newton stage).

    Parameters
    ----------
    params : PackingParams
        The problem.
    ours : dict
        The record of :func:`run_ours` (``deposition`` and ``fire_levels``).
    tol : float
        Final tolerance in m g (0: until the time budget ends).
    walls : {"lepton", "variable"}
        LAMMPS wall implementation for ``minimize``.

    Returns
    -------
    lammps_run.Protocol
        The protocol.
    """
    dep = ours["deposition"]
    e_levels = [lv["e_scale"] for lv in ours["fire_levels"] if not lv.get("after_newton")]
    if not e_levels or e_levels[-1] != 1.0:
        e_levels.append(1.0)
    levels = tuple((e, params.fire_tol) for e in e_levels[:-1]) + ((1.0, tol),)
    t_fall = dep["free_fall_time_s"]
    return lammps_run.Protocol(
        softening=dep["softening"], restitution=params.restitution,
        drag_rate=dep["drag_per_s"], dt_deposition=dep["dt_s"], free_fall_time=t_fall,
        ke_stop=0.05,
        max_deposition_time=params.max_deposition_time or (10.0 * t_fall + 0.05),
        levels=levels, fire_walls=walls)


def predicted_ours_record(params, radii: np.ndarray, positions: np.ndarray) -> dict:
    """The deposition and FIRE-level entries granular-dos's stage log will hold, in advance.

    Mirrors ``simulate.packing.settle``: softening from ``auto_softening`` (or the
    parameter), time step 1/20 of the Hertz collision time at the free-fall
    speed, drag 0.1 √(g/R), moduli levels s^{1−k/n} up to 1. Used when both
    codes run at the same time (``--concurrent``); checked against the log after.
    """
    from simulate.model.hertz import contact_duration
    from simulate.packing.settle import auto_softening, make_grains

    grains = make_grains(params, radii)
    height = float(positions[:, 2].max())
    es = params.deposition_softening or auto_softening(grains, height)
    rmin, mmin, g = float(radii.min()), float(grains.masses.min()), params.gravity
    v_fall = math.sqrt(2.0 * g * max(height, rmin))
    tc = min(contact_duration(mmin / 2, es * grains.e_pair, rmin / 2, v_fall),
             contact_duration(mmin, es * grains.e_wall, rmin, v_fall))
    n_up = max(math.ceil(math.log10(1.0 / es) - 1e-9), 0)
    levels = [es ** (1.0 - k / n_up) if n_up else 1.0 for k in range(n_up + 1)]
    levels[-1] = 1.0
    return {"deposition": {"softening": es, "dt_s": tc / 20.0,
                           "drag_per_s": 0.1 * math.sqrt(g / float(radii.mean())),
                           "free_fall_time_s": math.sqrt(2.0 * height / g)},
            "fire_levels": [{"e_scale": e} for e in levels]}


def judge(params, positions: np.ndarray) -> float:
    """Independent residual max_i |F_net,i| / (m g) of float64 ``positions`` (m)."""
    mat = params.material
    n = positions.shape[0]
    r = np.full(n, params.radius)
    m = mat.density * 4.0 / 3.0 * np.pi * r**3
    return hertz_forces.residual(positions, r, m, young=mat.youngs_modulus,
                                 poisson=mat.poisson, lx=params.container.width,
                                 ly=params.container.length, gravity=params.gravity)


# ----------------------------------------------------------------------------------------------
# granular-dos in a fresh subprocess (clean peak memory, no state shared between runs)
# ----------------------------------------------------------------------------------------------

def _worker(inp: Path, out: Path) -> None:
    from simulate.packing.params import PackingParams
    from simulate.packing.settle import NotConvergedError, settle

    data = np.load(inp)
    params = PackingParams.from_dict(json.loads(str(data["params"])))
    t0 = time.perf_counter()
    ru0 = resource.getrusage(resource.RUSAGE_SELF)
    try:
        pk = settle(params, initial_positions=data["positions"], radii=data["radii"],
                    progress=False)
        error = ""
    except NotConvergedError as exc:
        pk, error = exc.packing, str(exc)
    seconds = time.perf_counter() - t0
    ru1 = resource.getrusage(resource.RUSAGE_SELF)
    cpu = (ru1.ru_utime - ru0.ru_utime) + (ru1.ru_stime - ru0.ru_stime)
    rss_kb = ru1.ru_maxrss
    dep = next((s for s in pk.stages if s["name"] == "deposition"), {})
    fire = next((s for s in pk.stages if s["name"] == "FIRE"), {})
    info = {"seconds": seconds, "cpu_seconds": cpu, "stage_seconds": pk.timing["stages_seconds"],
            "stage_steps": {s["name"]: s["steps"] for s in pk.stages},
            "residual": pk.residual, "residual_float64": pk.residual_float64,
            "converged": pk.converged, "message": pk.message, "error": error,
            "peak_mb": rss_kb / 1024.0,
            "deposition": {k: v for k, v in dep.items() if isinstance(v, (int, float, str))},
            "fire_levels": fire.get("levels", []),
            "newton_factorisations": next((s.get("factorisations") for s in pk.stages
                                           if s["name"] == "Newton"), None)}
    info["time_to"] = time_to_residuals(pk.history, pk.timing.get("history_seconds", []))
    np.savez(out.with_suffix(".npz"), positions=pk.positions)
    tmp = out.with_suffix(".tmp")
    tmp.write_text(json.dumps(info))
    os.replace(tmp, out)


def time_to_residuals(history: list, seconds: list,
                      tols: tuple[float, ...] = (1e-4, 1e-6, 1e-8, 1e-10)) -> dict:
    """Seconds into the settle at which the true-moduli residual first fell to each tol.

    From the residual history of ``simulate.packing.settle`` (entries (stage, step,
    residual) with their times): only entries from the first Newton entry on
    count, since earlier residuals are at softened moduli.

    Parameters
    ----------
    history : list of [stage, step, residual]
        Residual history (residual in m g).
    seconds : list of float
        Time of each entry in s since the start of the settle.
    tols : tuple of float
        Tolerances in m g.

    Returns
    -------
    dict
        ``{"1e-06": seconds or None, ...}``.
    """
    start = next((k for k, h in enumerate(history) if h[0] == "Newton"), None)
    out: dict = {}
    for tol in tols:
        hit = None
        if start is not None and len(seconds) == len(history):
            hit = next((seconds[k] for k in range(start, len(history))
                        if history[k][2] <= tol), None)
        out[f"{tol:g}"] = hit
    return out


def run_ours(params, radii: np.ndarray, positions: np.ndarray, tol: float,
             workdir: Path) -> tuple[dict, np.ndarray]:
    """Time ``simulate.packing.settle`` to ``tol`` in a subprocess; its record and final
    positions."""
    p = replace(params, tol=tol)
    tag = f"ours_{params.n_spheres}_{tol:g}"
    inp, out = workdir / f"{tag}_in.npz", workdir / f"{tag}.json"
    np.savez(inp, positions=positions, radii=radii, params=json.dumps(p.to_dict()))
    proc = subprocess.run([sys.executable, str(Path(__file__).resolve()), "--_worker",
                           str(inp), str(out)], capture_output=True, text=True, check=False)
    if proc.returncode != 0 or not out.exists():
        raise RuntimeError(f"granular-dos settle failed at N={params.n_spheres}:\n"
                           f"{proc.stderr[-3000:]}")
    return json.loads(out.read_text()), np.load(out.with_suffix(".npz"))["positions"]


# ----------------------------------------------------------------------------------------------
# checks and the run
# ----------------------------------------------------------------------------------------------

def force_law_check(material: str = "glass", radius: float = 1e-3) -> dict:
    """LAMMPS vs the independent loop vs ``simulate.packing.forces`` on a few overlapping spheres.

    Returns
    -------
    dict
        Largest force difference between each pair of codes relative to the
        largest force (dimensionless), and that force in N.
    """
    from simulate.model.material import get_material
    from simulate.packing.forces import Grains, NeighbourList, fast_contacts

    mat = get_material(material)
    r, lx, ly, g = radius, 10 * radius, 10 * radius, 9.80665
    pos = np.array([
        [3 * r, 5 * r, r - 1e-3 * r],                       # on the floor
        [5 * r - 2e-3 * r, 5 * r, r - 5e-4 * r],            # floor + pair with sphere 0
        [lx - r + 1e-3 * r, 0.2 * r, 4 * r],                # wall x = L_x
        [lx - r + 5e-4 * r, 0.2 * r - 2 * r + 3e-3 * r + ly, 4 * r],  # pair across y = 0
        [r - 2e-3 * r, 7 * r, 6 * r],                       # wall x = 0
    ])
    system = lammps_run.System(pos, r, mat.density, mat.youngs_modulus, mat.poisson, lx, ly, g)
    n = pos.shape[0]
    radii, masses = np.full(n, r), np.full(n, system.mass)
    ours = hertz_forces.net_forces(pos, radii, masses, young=mat.youngs_modulus,
                                   poisson=mat.poisson, lx=lx, ly=ly, gravity=g)
    grains = Grains(radii=radii, masses=masses, e_pair=mat.plane_strain_modulus / 2,
                    e_wall=mat.plane_strain_modulus, width=lx, length=ly, gravity=g)
    nl = NeighbourList(grains, 0.1 * r)
    nl.build(pos)
    sim = fast_contacts(pos, grains, nl).net
    scale = float(np.abs(ours).max())
    out = {"max_force_N": scale,
           "simulate_vs_independent": float(np.abs(sim - ours).max()) / scale}
    for walls in ("lepton", "variable"):
        lmp = lammps_run.lammps_forces(system, walls=walls)
        out[f"lammps_{walls}_vs_independent"] = float(np.abs(lmp - ours).max()) / scale
    return out


def machine_info() -> dict:
    """CPU model, core count, load average, library versions."""
    model = platform.processor()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    import scipy

    try:
        from threadpoolctl import threadpool_info
        blas = [{k: d.get(k) for k in ("internal_api", "num_threads", "architecture")}
                for d in threadpool_info()]
    except ImportError:
        blas = []
    return {"cpu": model, "cores": os.cpu_count(), "python": platform.python_version(),
            "numpy": np.__version__, "scipy": scipy.__version__, "blas": blas,
            "lammps": lammps_run.lammps_version(), "loadavg_start": os.getloadavg()}


def bench_one(n: int, args: argparse.Namespace, workdir: Path, log) -> dict:
    """All measurements at one N."""
    params = make_params(n, seed=args.seed, radius=args.radius, material=args.material,
                         tol=args.tol)
    radii, pos0 = placement(params)
    rec: dict = {"n": n, "box_m": [params.container.width, params.container.length],
                 "loadavg": [os.getloadavg()[0]]}

    if args.concurrent:
        return _bench_concurrent(n, params, radii, pos0, rec, args, workdir, log)
    if not args.single_ours_run:
        log(f"N={n}: granular-dos to {args.tol:g} m g ...")
        ours, ours_pos = run_ours(params, radii, pos0, args.tol, workdir)
        ours["judged_residual"] = judge(params, ours_pos)
        log(f"  {ours['seconds']:.1f} s, residual {ours['judged_residual']:.2e} "
            f"(stages {_fmt_stages(ours['stage_seconds'])})")

    log(f"N={n}: granular-dos to {args.full_tol:g} m g ...")
    full, full_pos = run_ours(params, radii, pos0, args.full_tol, workdir)
    full["judged_residual"] = judge(params, full_pos)
    rec["ours_full"] = full
    if args.single_ours_run:  # the time to --tol from the full run's residual history
        t_hit = full["time_to"].get(f"{args.tol:g}")
        ours = dict(full, seconds=t_hit if t_hit is not None else math.nan,
                    cpu_seconds=math.nan, from_history=True)
    rec["ours_tol"] = ours
    log(f"  {full['seconds']:.1f} s, residual {full['residual']:.2e} (double-double), "
        f"{full['judged_residual']:.2e} (float64 positions), peak {full['peak_mb']:.0f} MB")
    rec["loadavg"].append(os.getloadavg()[0])

    system = lammps_system(params, pos0)
    proto = lammps_protocol(params, ours, args.tol, args.lammps_walls)
    rec["lammps_protocol"] = asdict(proto)
    cap = args.lammps_cap
    log(f"N={n}: LAMMPS to {args.tol:g} m g ({args.nprocs} ranks, cap {cap:g} s) ...")
    res = lammps_run.run_settle(system, proto, nprocs=args.nprocs, timeout=cap)
    lt = {"seconds": res.compute_time, "wall_seconds": res.wall_time,
          "cpu_seconds": res.cpu_time,
          "reached": not res.timed_out and res.stages[-1].stop_reason != "time budget",
          "stages": [asdict(s) for s in res.stages],
          "judged_residual": judge(params, res.positions)}
    lt["reached"] = lt["reached"] and lt["judged_residual"] <= 1.5 * args.tol
    rec["lammps_tol"] = lt
    log(f"  {lt['seconds']:.1f} s loop ({lt['wall_seconds']:.1f} s wall), residual "
        f"{lt['judged_residual']:.2e}{'' if lt['reached'] else ' (NOT reached)'} "
        f"(stages {_fmt_stages({s.name: s.loop_time for s in res.stages})})")
    rec["loadavg"].append(os.getloadavg()[0])

    if not args.no_budget:
        budget = full["seconds"]
        log(f"N={n}: LAMMPS for a budget of {budget:.1f} s, no tolerance ...")
        levels = tuple(proto.levels[:-1]) + ((1.0, 0.0),)
        res_b = lammps_run.run_settle(system, replace(proto, levels=levels),
                                      nprocs=args.nprocs, timeout=budget)
        rec["lammps_budget"] = {
            "budget_seconds": budget, "wall_seconds": res_b.wall_time,
            "seconds": res_b.compute_time, "stages": [asdict(s) for s in res_b.stages],
            "last_stage": res_b.stages[-1].name,
            "judged_residual": judge(params, res_b.positions)}
        log(f"  residual {rec['lammps_budget']['judged_residual']:.2e} at the end of "
            f"{res_b.stages[-1].name}")
        rec["loadavg"].append(os.getloadavg()[0])
    return rec


def _bench_concurrent(n: int, params, radii: np.ndarray, pos0: np.ndarray, rec: dict,
                      args: argparse.Namespace, workdir: Path, log) -> dict:
    """Both codes at once (for large N on a time limit): one granular-dos settle to
    --full-tol (its time to --tol from its residual history) and one LAMMPS run to
    --tol capped at --lammps-cap (its residual at granular-dos's full time read
    from its FIRE thermo trace, LAMMPS's own max force). CPU seconds are the
    fairer figure here: the two share the cores."""
    pred = predicted_ours_record(params, radii, pos0)
    proto = lammps_protocol(params, pred, args.tol, args.lammps_walls)
    rec["lammps_protocol"] = asdict(proto)
    p = replace(params, tol=args.full_tol)
    tag = f"ours_{n}_{args.full_tol:g}"
    inp, out = workdir / f"{tag}_in.npz", workdir / f"{tag}.json"
    np.savez(inp, positions=pos0, radii=radii, params=json.dumps(p.to_dict()))
    log(f"N={n}: granular-dos to {args.full_tol:g} m g and LAMMPS to {args.tol:g} m g "
        f"(cap {args.lammps_cap:g} s) at the same time ...")
    worker = subprocess.Popen([sys.executable, str(Path(__file__).resolve()), "--_worker",
                               str(inp), str(out)], stdout=subprocess.DEVNULL,
                              stderr=subprocess.PIPE, text=True)
    try:
        system = lammps_system(params, pos0)
        res = lammps_run.run_settle(system, proto, nprocs=args.nprocs, timeout=args.lammps_cap)
        early = {"n": n, "lammps_tol_partial": {
            "seconds": res.compute_time, "cpu_seconds": res.cpu_time, "timed_out": res.timed_out,
            "stages": [asdict(s) for s in res.stages],
            "judged_residual": judge(params, res.positions)}}
        log(f"  LAMMPS done first: {json.dumps(early['lammps_tol_partial'], default=float)[:2000]}")
        if args.json:  # kept even if the granular-dos run is cut off
            Path(args.json).with_suffix(".lammps.json").write_text(json.dumps(early, default=float))
    finally:
        _, err = worker.communicate()
    if worker.returncode != 0 or not out.exists():
        raise RuntimeError(f"granular-dos settle failed at N={n}:\n{err[-3000:]}")
    full = json.loads(out.read_text())
    full["judged_residual"] = judge(params, np.load(out.with_suffix(".npz"))["positions"])
    rec["ours_full"] = full
    t_hit = full["time_to"].get(f"{args.tol:g}")
    t_hit = math.nan if t_hit is None else t_hit
    rec["ours_tol"] = dict(full, seconds=t_hit, from_history=True,
                           cpu_seconds=full["cpu_seconds"] * t_hit / full["seconds"])  # prorated
    logged = lammps_protocol(params, full, args.tol, args.lammps_walls)
    rec["protocol_prediction_ok"] = bool(
        np.allclose([logged.softening, logged.dt_deposition, logged.drag_rate],
                    [proto.softening, proto.dt_deposition, proto.drag_rate], rtol=1e-9)
        and len(logged.levels) == len(proto.levels))
    lt = {"seconds": res.compute_time, "wall_seconds": res.wall_time,
          "cpu_seconds": res.cpu_time, "stages": [asdict(s) for s in res.stages],
          "judged_residual": judge(params, res.positions)}
    lt["reached"] = not res.timed_out and lt["judged_residual"] <= 1.5 * args.tol
    rec["lammps_tol"] = lt
    budget = full["seconds"]
    at = res.fmax_at(budget) / system.weight
    source = "LAMMPS thermo fmax at the budget (concurrent run)"
    if lt["seconds"] <= budget:  # LAMMPS ended first: converged, or capped below the budget
        at = lt["judged_residual"]
        source = ("end of the LAMMPS run (" + ("reached --tol" if lt["reached"] else
                                                "capped before the budget") + ")")
    rec["lammps_budget"] = {"budget_seconds": budget, "judged_residual": at, "source": source}
    rec["loadavg"].append(os.getloadavg()[0])
    log(f"  granular-dos {full['seconds']:.1f} s to {args.full_tol:g} (to {args.tol:g}: "
        f"{rec['ours_tol']['seconds']:.1f} s), peak {full['peak_mb']:.0f} MB; LAMMPS "
        f"{lt['seconds']:.1f} s, residual {lt['judged_residual']:.2e}"
        f"{'' if lt['reached'] else ' (NOT reached)'}, at {budget:.0f} s: {at:.2e}; "
        f"protocol prediction ok: {rec['protocol_prediction_ok']}")
    return rec


def _fmt_stages(d: dict) -> str:
    return ", ".join(f"{k} {v:.1f}" for k, v in d.items())


def growth_exponent(ns: list[int], ts: list[float]) -> float:
    """Least-squares slope b of log t = a + b log N (NaN with fewer than two sizes)."""
    ok = [(n, t) for n, t in zip(ns, ts, strict=True) if t > 0 and math.isfinite(t)]
    if len(ok) < 2:
        return math.nan
    x, y = np.log([n for n, _ in ok]), np.log([t for _, t in ok])
    return float(np.polyfit(x, y, 1)[0])


def table(records: list[dict], args: argparse.Namespace) -> str:
    """The summary table (plain text)."""
    head = (f"{'N':>6} | {'ours t(' + format(args.tol, 'g') + ')':>14} | "
            f"{'LAMMPS t(' + format(args.tol, 'g') + ')':>16} | {'ratio':>6} | "
            f"{'ours t(' + format(args.full_tol, 'g') + ')':>15} | {'ours res.':>9} | "
            f"{'LAMMPS res. @budget':>19} | {'peak MB':>7}")
    rows = [head, "-" * len(head)]
    for r in records:
        o, f, lt = r["ours_tol"], r["ours_full"], r["lammps_tol"]
        lt_s = f"{lt['seconds']:.1f}" + ("" if lt["reached"] else "*")
        ratio = o["seconds"] / lt["seconds"] if lt["reached"] else float("nan")
        bud = r.get("lammps_budget", {}).get("judged_residual", float("nan"))
        rows.append(f"{r['n']:>6} | {o['seconds']:>13.1f}s | {lt_s:>15}s | {ratio:>6.2f} | "
                    f"{f['seconds']:>14.1f}s | {f['residual']:>9.1e} | {bud:>19.1e} | "
                    f"{f['peak_mb']:>7.0f}")
    rows.append("")
    rows.append("Where the time goes (s, wall; runs to the common tolerance) and CPU seconds"
                " summed over cores:")
    for r in records:
        o, lt = r["ours_tol"], r["lammps_tol"]
        cpu_ratio = o["cpu_seconds"] / lt["cpu_seconds"] if lt.get("cpu_seconds") else math.nan
        rows.append(f"  N={r['n']}: granular-dos {_fmt_stages(o['stage_seconds'])}; "
                    f"CPU {o['cpu_seconds']:.1f} | LAMMPS "
                    + ", ".join(f"{s['name']} {s['loop_time']:.1f} ({s['steps']} steps)"
                                for s in lt["stages"])
                    + f"; CPU {lt.get('cpu_seconds', math.nan):.1f} | CPU ratio {cpu_ratio:.2f}")
    ns = [r["n"] for r in records]
    b_ours = growth_exponent(ns, [r["ours_tol"]["seconds"] for r in records])
    reached = [r for r in records if r["lammps_tol"]["reached"]]
    b_lmp = growth_exponent([r["n"] for r in reached],
                            [r["lammps_tol"]["seconds"] for r in reached])
    b_full = growth_exponent(ns, [r["ours_full"]["seconds"] for r in records])
    rows.append("")

    def b_text(b: float) -> str:
        return f"{b:.2f}" if math.isfinite(b) else "n/a (needs two sizes)"

    if len(set(ns)) < 2:
        rows.append("growth exponent t ~ N^b: needs at least two sizes")
    else:
        rows.append(f"growth exponent t ~ N^b: ours to {args.tol:g}: b = {b_text(b_ours)}; "
                    f"ours to {args.full_tol:g}: b = {b_text(b_full)}; LAMMPS to "
                    f"{args.tol:g}: b = {b_text(b_lmp)}")
    rows.append("* = LAMMPS did not reach the tolerance within the cap (time shown is the cap"
                " used); ratio then undefined.")
    rows.append("Residuals: max_i |F_net,i| / (m g) by the independent force loop; 'ours res.'"
                " is granular-dos's double-double residual of its 1e-10 packing.")
    return "\n".join(rows)


def get_parser() -> argparse.ArgumentParser:
    """Command-line options."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--sizes", type=int, nargs="+", default=[314, 1000, 10000],
                   help="numbers of spheres (default: 314 1000 10000)")
    p.add_argument("--seed", type=int, default=1, help="placement seed (default 1)")
    p.add_argument("--radius", type=float, default=1e-3, help="sphere radius in m (1e-3)")
    p.add_argument("--material", default="glass", help="material preset (glass)")
    p.add_argument("--tol", type=float, default=1e-6,
                   help="common residual both codes must reach, in m g (1e-6)")
    p.add_argument("--full-tol", type=float, default=1e-10,
                   help="granular-dos's full tolerance; its time is LAMMPS's budget (1e-10)")
    p.add_argument("--nprocs", type=int, default=1,
                   help="LAMMPS MPI ranks (1: on the 2 shared cores two ranks were 8x slower"
                        " per step, measured; granular-dos is mostly single-threaded too)")
    p.add_argument("--lammps-walls", choices=("lepton", "variable"), default="lepton",
                   help="conservative walls for LAMMPS's minimize (lepton)")
    p.add_argument("--lammps-cap", type=float, default=1800.0,
                   help="wall-clock cap in s on LAMMPS's run to --tol (1800)")
    p.add_argument("--single-ours-run", action="store_true",
                   help="one granular-dos settle per N (to --full-tol); its time to --tol is"
                        " read from its residual history (saves a run at large N)")
    p.add_argument("--concurrent", action="store_true",
                   help="run the two codes at the same time, one run each (large N on a time"
                        " limit; compare CPU seconds)")
    p.add_argument("--no-budget", action="store_true",
                   help="skip LAMMPS's fixed-budget run")
    p.add_argument("--json", type=Path, help="also write all measurements to this JSON file")
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    p.add_argument("--report", type=Path, nargs="+", metavar="JSON",
                   help="run nothing: print one table (and growth exponents) from the --json"
                        " files of earlier runs, e.g. small N in one run and N = 10000 in"
                        " another")
    p.add_argument("--_worker", nargs=2, type=Path, help=argparse.SUPPRESS)
    return p


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark and print the table; 0 on success."""
    args = get_parser().parse_args(argv)
    if args._worker:
        _worker(*args._worker)
        return 0
    if args.report:
        return report(args.report)
    if any(n <= 0 for n in args.sizes) or args.tol <= 0 or args.full_tol <= 0:
        raise SystemExit("bench_packing: --sizes, --tol and --full-tol must be > 0")
    if args.nprocs < 1 or args.lammps_cap <= 0:
        raise SystemExit("bench_packing: --nprocs and --lammps-cap must be > 0")

    def log(msg: str) -> None:
        if not args.quiet:
            print(msg, file=sys.stderr, flush=True)

    info = machine_info()
    log(f"machine: {info['cpu']}, {info['cores']} cores, load {info['loadavg_start']}; "
        f"LAMMPS {info['lammps']}")
    check = force_law_check(args.material, args.radius)
    log("force law check (max |ΔF| / max |F|): "
        + ", ".join(f"{k} {v:.1e}" for k, v in check.items() if k != "max_force_N"))
    if max(v for k, v in check.items() if k != "max_force_N") > 1e-9:
        raise SystemExit(f"bench_packing: the codes disagree on the force law: {check}")
    records = []
    with tempfile.TemporaryDirectory(prefix="bench-packing-") as tmp:
        for n in args.sizes:
            records.append(bench_one(n, args, Path(tmp), log))
            if args.json:
                _write_json(args.json, info, check, records, args)
    print(f"Machine: {info['cpu']}, {info['cores']} cores; numpy {info['numpy']}, scipy "
          f"{info['scipy']}; LAMMPS {info['lammps']} ({args.nprocs} MPI ranks, walls "
          f"{args.lammps_walls}); load average {info['loadavg_start'][0]:.1f} at start")
    print(f"Glass spheres R = {args.radius:g} m, box side 0.02 m x (N/314)^(1/3), seed "
          f"{args.seed}; force-law check max rel. difference "
          f"{max(v for k, v in check.items() if k != 'max_force_N'):.1e}")
    print(table(records, args))
    if args.json:
        _write_json(args.json, info, check, records, args)
    return 0


def report(paths: list[Path]) -> int:
    """Print one table from the ``--json`` files of earlier runs; 0 on success.

    The runs must share ``--tol`` and ``--full-tol`` (the table's columns); each
    run's machine, load and options are printed with its sizes.
    """
    docs = []
    for path in paths:
        try:
            doc = json.loads(Path(path).read_text())
        except (OSError, ValueError) as exc:
            raise SystemExit(f"bench_packing: cannot read {path}: {exc}") from None
        if doc.get("schema") != "granular-dos/bench-packing/1" or not doc.get("records"):
            raise SystemExit(f"bench_packing: {path} is not a bench_packing --json file"
                             " with records")
        docs.append((path, doc))
    tols = {(d["options"]["tol"], d["options"]["full_tol"]) for _, d in docs}
    if len(tols) != 1:
        raise SystemExit(f"bench_packing: the files use different --tol/--full-tol: {tols}")
    tol, full_tol = tols.pop()
    records = sorted((r for _, d in docs for r in d["records"]), key=lambda r: r["n"])
    for path, d in docs:
        m, o = d["machine"], d["options"]
        print(f"{path}: N = {', '.join(str(r['n']) for r in d['records'])}; {m['cpu']}, "
              f"{m['cores']} cores, load {m['loadavg_start'][0]:.1f} at start; numpy "
              f"{m['numpy']}, scipy {m['scipy']}; LAMMPS {m['lammps']} ({o['nprocs']} MPI "
              f"ranks){'; concurrent' if o.get('concurrent') else ''}")
    print(table(records, argparse.Namespace(tol=tol, full_tol=full_tol)))
    return 0


def _write_json(path: Path, info: dict, check: dict, records: list, args) -> None:
    doc = {"schema": "granular-dos/bench-packing/1", "machine": info, "force_law_check": check,
           "options": {k: (str(v) if isinstance(v, Path) else v) for k, v in vars(args).items()
                       if k != "_worker"},
           "records": records}
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent if str(path.parent) else ".", suffix=".tmp")
    with os.fdopen(fd, "w") as fh:
        json.dump(doc, fh, indent=1, default=float)
    os.replace(tmp, path)


if __name__ == "__main__":
    sys.exit(main())
