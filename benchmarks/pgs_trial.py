"""Trial (issue 16): hard-sphere contact dynamics (projected Gauss–Seidel) as the settler's creep.

A scratch experiment, not wired into :func:`simulate.packing.settle.settle`. The
rearrangement of the bed is done on *hard*, frictionless spheres by Moreau–Jean
time stepping (velocity-level, perfectly inelastic contacts), so no contact
stiffness limits the time step; the hard-sphere contact forces then give the Hertz
overlaps of the paper's Eq. 19 (:func:`simulate.packing.slp.hertz_start`), the
Hertz Hessian (Eq. 21) is tested for unstable modes
(:func:`simulate.packing.slp.unstable_modes`, kick and resume as ``slp_stage``
does) and the settler's Newton finishes at the true moduli to 10⁻¹⁰ m g (its FIRE
between Newton attempts only, as in ``settle``).

One time step h (s), velocities v (m/s), positions x (m):

    v* = v + h g                                     (gravity, then the damping below)
    for every candidate contact c (pairs in a Verlet list, floor, both walls):
        u_c = g_c / h + n̂_c · (v_j − v_i)  ≥ 0   ⊥   λ_c ≥ 0      (λ_c: impulse, N s)
    solved by projected Gauss–Seidel sweeps λ_c ← max(0, λ_c − u_c / w_c),
    w_c = 1/m_i + 1/m_j, warm-started from the last step's impulses,
    x += h v.

The linearised gap g_c + h n̂·Δv is a lower bound of the true gap after the step
(|r + h Δv| ≥ n̂·(r + h Δv)), so the spheres never overlap beyond what unconverged
sweeps leave (an overlap is corrected at ``beta``/h, default 0.1/h, so that it does not
kick the spheres apart). The sweeps are over-relaxed (SOR ω = 1.5), the pairs taken
top-down (the weights pass down the force chains within one sweep), at most 20 per
step. The contacts dissipate (perfectly inelastic); the free motions (spheres rolling
round each other) are damped by a global drag v ← v e^{−γh} (γ = 30/s) and/or a
FIRE-like quench (v = 0 when the power Σ F·v turns negative; off by default).

20 sweeps a step never balance the impulses to 10⁻⁶ m g (they stay at ~0.05–0.2 m g,
the bed jitters by ~10⁻³ R per 1000 steps), so the dynamics stops once the bed is
"quiet" (no sphere moved ``quiet`` = 0.02 R in the last 1000 steps) and the forces are
polished by the hard-sphere SLP from there
(:func:`simulate.packing.slp.relax_hard_spheres`: its LP duals balance every weight to
10⁻⁶ m g, a few LPs from a bed at rest). Then the Hertz start, the stability test, and
(unstable) a kick of 10⁻² R along the negative modes and the dynamics again, up to
``--cycles`` (3) cycles; Newton then in any case.

Timing: CPU seconds (``time.process_time()``) of the whole pipeline, placement
included; the numba kernel is loaded (or compiled) before the first timing.

Usage (CPU seconds, one run at a time, OPENBLAS_NUM_THREADS=1)::

    python benchmarks/pgs_trial.py --sizes 314 1000 --seeds 1 2 3 --default \
        --json benchmarks/results/pgs_trial.json
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numba
import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from bench_settle import make_params  # noqa: E402

from invert.common.files import write_text  # noqa: E402
from simulate.packing import settle as st  # noqa: E402
from simulate.packing.forces import NeighbourList, fast_contacts  # noqa: E402
from simulate.packing.placement import insert_spheres, sphere_radii  # noqa: E402
from simulate.packing.slp import (  # noqa: E402
    HardSphereResult,
    hertz_start,
    max_overlap,
    near_pairs,
    relax_hard_spheres,
    saddle_kick,
    unstable_modes,
)

# --- the numba kernel ----------------------------------------------------------------------

@numba.njit(cache=True)
def _geometry(x, pi, pj, ps, radii, width, nrm, gap, wgap, beta):
    """Pair normals n̂ (i → j's image) and gaps (m); wall gaps floor, x = 0, x = width.

    An overlap (gap < 0, left by unconverged sweeps) counts ``beta`` × (corrected over
    1/beta steps instead of one, so that it does not kick the spheres apart)."""
    for c in range(pi.size):
        a = pi[c]
        b = pj[c]
        d0 = x[b, 0] - x[a, 0]
        d1 = x[b, 1] - x[a, 1] + ps[c]
        d2 = x[b, 2] - x[a, 2]
        r = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        nrm[c, 0] = d0 / r
        nrm[c, 1] = d1 / r
        nrm[c, 2] = d2 / r
        gap[c] = r - radii[a] - radii[b]
        if gap[c] < 0.0:
            gap[c] *= beta
    for i in range(x.shape[0]):
        for k in range(3):
            gw = (x[i, 2] - radii[i] if k == 0 else x[i, 0] - radii[i] if k == 1
                  else width - radii[i] - x[i, 0])
            wgap[i, k] = gw * beta if gw < 0.0 else gw


@numba.njit(cache=True)
def _apply_walls(v, inv_m, lw):
    for i in range(v.shape[0]):
        v[i, 2] += lw[i, 0] * inv_m[i]
        v[i, 0] += (lw[i, 1] - lw[i, 2]) * inv_m[i]


@numba.njit(cache=True)
def _apply_pairs(v, inv_m, pi, pj, nrm, lp):
    for c in range(pi.size):
        a = pi[c]
        b = pj[c]
        lam = lp[c]
        for k in range(3):
            v[a, k] -= lam * nrm[c, k] * inv_m[a]
            v[b, k] += lam * nrm[c, k] * inv_m[b]


#: the three walls of a sphere's columns k = 0, 1, 2 of ``wgap``/``lw``: the axis of their
#: normal and its sign on the sphere (floor +z, x = 0 +x, x = width −x)
_WALL_AXIS = np.array([2, 0, 0])
_WALL_SIGN = np.array([1.0, 1.0, -1.0])


@numba.njit(cache=True)
def _sweep(v, inv_m, pi, pj, nrm, gap, wgap, lp, lw, inv_h, order, omega):
    """One projected Gauss–Seidel sweep (pairs in ``order``, then the walls); largest |Δλ|."""
    big = 0.0
    for q in range(order.size):
        c = order[q]
        a = pi[c]
        b = pj[c]
        u = gap[c] * inv_h + (nrm[c, 0] * (v[b, 0] - v[a, 0]) + nrm[c, 1] * (v[b, 1] - v[a, 1])
                              + nrm[c, 2] * (v[b, 2] - v[a, 2]))
        new = lp[c] - omega * u / (inv_m[a] + inv_m[b])
        if new < 0.0:
            new = 0.0
        dl = new - lp[c]
        if dl != 0.0:
            lp[c] = new
            for k in range(3):
                v[a, k] -= dl * nrm[c, k] * inv_m[a]
                v[b, k] += dl * nrm[c, k] * inv_m[b]
            if abs(dl) * inv_m[a] > big:
                big = abs(dl) * inv_m[a]
    for i in range(v.shape[0]):
        for k in range(3):  # floor (+z on the sphere), x = 0 (+x), x = width (−x)
            ax = _WALL_AXIS[k]
            sg = _WALL_SIGN[k]
            u = wgap[i, k] * inv_h + sg * v[i, ax]
            new = lw[i, k] - omega * u / inv_m[i]
            new = new if new > 0.0 else 0.0
            dl = new - lw[i, k]
            if dl != 0.0:
                lw[i, k] = new
                v[i, ax] += sg * dl * inv_m[i]
                big = max(big, abs(dl) * inv_m[i])
    return big


@numba.njit(cache=True)
def _net(inv_h, weights, pi, pj, nrm, lp, lw, net):
    """Net force (N) of the impulses / h and the weights on every sphere."""
    for i in range(net.shape[0]):
        net[i, 0] = (lw[i, 1] - lw[i, 2]) * inv_h
        net[i, 1] = 0.0
        net[i, 2] = lw[i, 0] * inv_h - weights[i]
    for c in range(pi.size):
        f = lp[c] * inv_h
        for k in range(3):
            net[pi[c], k] -= f * nrm[c, k]
            net[pj[c], k] += f * nrm[c, k]


@numba.njit(cache=True)
def _steps(x, v, inv_m, weights, radii, width, g, h, pi, pj, ps, order, lp, lw, nrm, gap, wgap,
           net, n_steps, max_sweeps, sweep_tol, drag, quench, disp, skin, omega, beta):
    """Up to ``n_steps`` time steps; stops early when a sphere has moved skin/2 since the list
    was built. Returns (steps done, sweeps done, kinetic energy J, max residual in m_i g)."""
    n = x.shape[0]
    inv_h = 1.0 / h
    sweeps = 0
    damp = math.exp(-drag * h)
    ke = 0.0
    res = 0.0
    done = 0
    half = 0.5 * skin
    for _ in range(n_steps):
        _geometry(x, pi, pj, ps, radii, width, nrm, gap, wgap, beta)
        for i in range(n):
            v[i, 2] -= g * h
            for k in range(3):
                v[i, k] *= damp
        _apply_pairs(v, inv_m, pi, pj, nrm, lp)
        _apply_walls(v, inv_m, lw)
        for _s in range(max_sweeps):
            big = _sweep(v, inv_m, pi, pj, nrm, gap, wgap, lp, lw, inv_h, order, omega)
            sweeps += 1
            if big <= sweep_tol * g * h:
                break
        # power of the net force: quench (FIRE-like) when it turns negative
        _net(inv_h, weights, pi, pj, nrm, lp, lw, net)
        p = 0.0
        ke = 0.0
        res = 0.0
        for i in range(n):
            p += net[i, 0] * v[i, 0] + net[i, 1] * v[i, 1] + net[i, 2] * v[i, 2]
            ke += 0.5 * (v[i, 0] ** 2 + v[i, 1] ** 2 + v[i, 2] ** 2) / inv_m[i]
            r2 = (net[i, 0] ** 2 + net[i, 1] ** 2 + net[i, 2] ** 2) / weights[i] ** 2
            if r2 > res:
                res = r2
        if quench and p < 0.0:
            v[:] = 0.0
            ke = 0.0
        moved = 0.0
        vmax = 0.0
        for i in range(n):
            for k in range(3):
                x[i, k] += h * v[i, k]
                disp[i, k] += h * v[i, k]
            d2 = disp[i, 0] ** 2 + disp[i, 1] ** 2 + disp[i, 2] ** 2
            if d2 > moved:
                moved = d2
            v2 = v[i, 0] ** 2 + v[i, 1] ** 2 + v[i, 2] ** 2
            if v2 > vmax:
                vmax = v2
        done += 1
        # rebuild before the next step could carry a sphere beyond skin/2 (collisions can
        # double a speed within a step: margin 2 h v_max)
        if math.sqrt(moved) + 2.0 * h * math.sqrt(vmax) > half:
            break
    return done, sweeps, ke, math.sqrt(res)


# --- the driver ----------------------------------------------------------------------------

LOG_EVERY = 1000

def _keys(i, j, shift, n, ly):
    return (i.astype(np.int64) * n + j) * 5 + np.rint(shift / ly).astype(np.int64) + 2


def contact_dynamics(pos, grains, *, h=5e-4, skin=0.3, max_steps=200_000, max_sweeps=50,
                     sweep_tol=1e-9, drag=0.0, quench=True, balance=1e-6, ke_tol=1e-16,
                     chunk=200, omega=1.0, beta=1.0, quiet=0.0, quiet_window=1000,
                     log=print):
    """Moreau–Jean / PGS relaxation of the hard-sphere bed under gravity (module docstring).

    Parameters
    ----------
    pos : ndarray, shape (N, 3)
        Start centres in m, without overlap.
    grains : simulate.packing.forces.Grains
        The spheres.
    h : float
        Time step in s.
    skin : float
        Verlet skin in mean radii.
    max_steps : int
        Step limit.
    max_sweeps : int
        PGS sweeps per step at most.
    sweep_tol : float
        A step's sweeps stop once no |Δλ|/m exceeds this × g h (m/s).
    drag : float
        Global velocity damping γ in 1/s.
    quench : bool
        v = 0 whenever the power Σ F·v < 0.
    balance : float
        Rest when max_i |F_net,i| ≤ balance m_i g and the kinetic energy ≤ ``ke_tol`` Σ m g R.
    chunk : int
        Steps between checks.

    Returns
    -------
    HardSphereResult, dict
        The bed and its contact forces λ/h (N); statistics (steps, sweeps, rebuilds).
    """
    n = grains.n
    ly = grains.length
    r = grains.radii
    unit = float(r.mean())
    x = np.array(pos, dtype=float)
    v = np.zeros_like(x)
    inv_m = 1.0 / grains.masses
    w = grains.weights
    e_unit = float(np.sum(w * r))
    lw = np.zeros((n, 3))
    wgap = np.zeros((n, 3))
    net = np.zeros((n, 3))
    lp = np.zeros(0)
    keys_old = np.zeros(0, dtype=np.int64)
    steps = sweeps = rebuilds = 0
    res = ke = math.inf
    e0 = float(np.sum(w * x[:, 2]))
    t0 = time.process_time()
    next_log = 0
    snap, snap_step = x.copy(), 0
    quiet_stop = False
    window = []
    while steps < max_steps and not quiet_stop:
        x[:, 1] = np.mod(x[:, 1], ly)
        vmax = float(np.sqrt(np.einsum("ij,ij->i", v, v)).max())
        skin_m = max(skin * unit, 8.0 * h * vmax)
        pi, pj, ps, _, _ = near_pairs(x, grains, skin_m)
        rebuilds += 1
        keys = _keys(pi, pj, ps, n, ly)
        # warm start: impulses of the pairs that stay in the list
        new_lp = np.zeros(pi.size)
        if keys_old.size and pi.size:
            srt = np.argsort(keys_old)
            loc = np.searchsorted(keys_old[srt], keys)
            loc = np.minimum(loc, keys_old.size - 1)
            hit = keys_old[srt][loc] == keys
            new_lp[hit] = lp[srt][loc[hit]]
        lp, keys_old = new_lp, keys
        # top-down order: the weights pass down the force chains within one sweep
        order = np.argsort(-(x[pi, 2] + x[pj, 2])).astype(np.intp)
        nrm = np.zeros((pi.size, 3))
        gap = np.zeros(pi.size)
        disp = np.zeros_like(x)
        while steps < max_steps:
            done, sw, ke, res = _steps(x, v, inv_m, w, r, grains.width, grains.gravity, h, pi,
                                       pj, ps.astype(float), order, lp, lw, nrm, gap, wgap,
                                       net, min(chunk, max_steps - steps), max_sweeps,
                                       sweep_tol, drag, quench, disp, skin_m, omega, beta)
            steps += done
            sweeps += sw
            if steps >= next_log:
                log(f"  step {steps}, sweeps {sweeps}, residual {res:.2e} m g,"
                    f" KE {ke / e_unit:.1e} mgR, lists {rebuilds},"
                    f" {time.process_time() - t0:.1f} s")
                next_log = steps + LOG_EVERY
            if res <= balance and ke <= ke_tol * e_unit:
                break
            if quiet > 0 and steps - snap_step >= quiet_window:
                dd = x - snap
                dd[:, 1] -= ly * np.rint(dd[:, 1] / ly)  # y is wrapped at every list build
                moved = float(np.sqrt(np.einsum("ij,ij->i", dd, dd)).max())
                window.append(moved / unit)
                if moved < quiet * unit:
                    quiet_stop = True
                    break
                snap, snap_step = x.copy(), steps
            if done < min(chunk, max_steps - steps + done):  # near skin/2: rebuild
                break
        if res <= balance and ke <= ke_tol * e_unit:
            break
    _geometry(x, pi, pj, ps.astype(float), r, grains.width, nrm, gap, wgap, 1.0)
    _net(1.0 / h, w, pi, pj, nrm, lp, lw, net)
    imb = float((np.sqrt(np.einsum("ij,ij->i", net, net)) / w).max())
    on = lp > 0
    parts = []
    for col, normal in ((0, (0.0, 0.0, -1.0)), (1, (-1.0, 0.0, 0.0)), (2, (1.0, 0.0, 0.0))):
        idx = np.flatnonzero(lw[:, col] > 0)
        parts.append((idx, lw[idx, col] / h, np.tile(normal, (idx.size, 1))))
    hs = HardSphereResult(
        positions=x.copy(), pair_i=pi[on], pair_j=pj[on], pair_shift=ps[on],
        pair_force=lp[on] / h, wall_sphere=np.concatenate([p[0] for p in parts]),
        wall_normal=np.concatenate([p[2] for p in parts]),
        wall_force=np.concatenate([p[1] for p in parts]), iterations=steps,
        energy_drop=e0 - float(np.sum(w * x[:, 2])), imbalance=imb,
        max_overlap=max_overlap(x, grains),
        message="at rest" if res <= balance else "quiet" if quiet_stop else "step limit")
    stats = {"steps": steps, "sweeps": sweeps, "rebuilds": rebuilds, "imbalance": imb,
             "list_pairs": int(pi.size), "contacts_pairs": int(on.sum()),
             "contacts_walls": int(sum(p[0].size for p in parts)),
             "kinetic_energy_per_mgR": ke / e_unit, "max_overlap_m": hs.max_overlap,
             "message": hs.message, "moved_per_window_R": window}
    return hs, stats


def newton_finish(x, grains, params, monitor):
    """The settler's Newton attempts (FIRE to a 10× tighter tolerance between), as in settle."""
    nlog = st.StageLog("Newton")
    fire_tol = params.fire_tol
    fire_steps = newton_steps = 0
    for attempt in range(st.NEWTON_ATTEMPTS):
        budget = min(st.NEWTON_CHUNK, params.max_newton_steps - newton_steps)
        nr = st.newton(x, grains, params.tol, budget, monitor, nlog, step0=newton_steps)
        newton_steps = nlog.steps
        if nr.converged or newton_steps >= params.max_newton_steps \
                or attempt == st.NEWTON_ATTEMPTS - 1:
            break
        fire_tol /= 10.0
        sub = st.StageLog("FIRE")
        x, _ = st.fire(st._two_sum(nr.ref, nr.disp)[0], grains, fire_tol,
                       params.fire_step_limit - fire_steps, 1.0, monitor, sub)
        fire_steps += sub.steps
    return nr, {"newton_its": newton_steps, "attempts": attempt + 1, "fire_steps": fire_steps,
                "message": nr.message}


def start_positions(params):
    """The settler's radii and insertion placement from the seed (as ``settle`` draws them)."""
    rng = np.random.default_rng(params.seed)
    radii = sphere_radii(params.n_spheres, params.radius, params.polydispersity,
                         params.size_distribution, rng)
    pos = insert_spheres(radii, params.container, rng, params.insertion_fraction)
    return radii, pos


def run_pgs(n, seed, *, h, max_cycles=3, kick=1e-2, polish=True, slp_step=0.25, log=print,
            **kw):
    """The whole PGS pipeline for one (N, seed); CPU seconds and statistics.

    ``polish``: the PGS bed (impulses balanced only to ~0.1 m g by the few sweeps per
    step) is finished by the hard-sphere SLP (:func:`simulate.packing.slp.relax_hard_spheres`,
    exact LP duals balanced to 10⁻⁶ m g) before its Hertz start; after a kick along
    unstable modes the PGS dynamics resumes.
    """
    params = make_params(n, seed, 1e-10)
    t0 = time.process_time()
    radii, pos = start_positions(params)
    grains = st.make_grains(params, radii)
    x = pos
    cycles = []
    unit = float(radii.mean())
    t_pgs = t_modes = t_slp = 0.0
    for _ in range(max_cycles):
        ta = time.process_time()
        hs, stats = contact_dynamics(x, grains, h=h, log=log, **kw)
        t_pgs += time.process_time() - ta
        if polish:
            ta = time.process_time()
            try:
                hs = relax_hard_spheres(hs.positions, grains, step=slp_step)
                stats["slp_lps"] = hs.iterations
                stats["slp_imbalance"] = hs.imbalance
                stats["slp_message"] = hs.message
                stats["slp_max_overlap_m"] = hs.max_overlap
            except RuntimeError as exc:  # HiGHS failed: keep the PGS forces
                stats["slp_message"] = str(exc)
            t_slp += time.process_time() - ta
        ta = time.process_time()
        xh, info = hertz_start(hs, grains)
        vals, vecs = unstable_modes(xh, grains, k=8 + grains.n // 100)
        t_modes += time.process_time() - ta
        stats["unstable_modes"] = int(vals.size)
        stats["hertz_misfit_m"] = info["misfit_m"]
        cycles.append(stats)
        log(f" cycle {len(cycles)}: {stats}")
        if vals.size == 0:
            break
        x = hs.positions + saddle_kick(vecs, grains, kick * unit)
    ta = time.process_time()
    monitor = st._Monitor(False, None, time.perf_counter())
    nr, fin = newton_finish(xh, grains, params, monitor)
    t_newton = time.process_time() - ta
    cpu = time.process_time() - t0
    # independent check: float64 contacts of the final centres
    hi = st._two_sum(nr.ref, nr.disp)[0]
    nl = NeighbourList(grains, skin=0.1 * float(radii.min()))
    nl.build(hi)
    state = fast_contacts(hi, grains, nl)
    res64 = float(st.residual(state.net, grains).max())
    ov = -max_overlap(hi, grains)  # the largest Hertz overlap (m), as a positive number
    dd = hs.positions - hi
    dd[:, 1] -= grains.length * np.rint(dd[:, 1] / grains.length)
    moved = np.sqrt(np.einsum("ij,ij->i", dd, dd))
    return {"n": n, "seed": seed, "h_s": h, "cpu_s": cpu, "cpu_pgs_s": t_pgs,
            "cpu_hertz_modes_s": t_modes, "cpu_slp_s": t_slp,
            "slp_lps": sum(c.get("slp_lps", 0) for c in cycles), "cpu_newton_s": t_newton,
            "steps": sum(c["steps"] for c in cycles),
            "sweeps": sum(c["sweeps"] for c in cycles), "cycles": len(cycles),
            "unstable_modes_found": sum(c["unstable_modes"] for c in cycles),
            "imbalance_pgs": cycles[-1]["imbalance"],
            "imbalance_hard_spheres": hs.imbalance, "converged": bool(nr.converged),
            "residual": nr.residual, "residual_float64": res64,
            "max_hertz_overlap_m": -ov, "hertz_to_final_move_max_m": float(moved.max()),
            **{f"finish_{k}": v for k, v in fin.items()}, "cycle_stats": cycles}


def run_default(n, seed):
    """The default settle of the same params; CPU seconds."""
    t0 = time.process_time()
    p = st.settle(make_params(n, seed, 1e-10), progress=False, raise_on_failure=False)
    cpu = time.process_time() - t0
    stages = {s["name"]: s for s in p.stages}
    return {"n": n, "seed": seed, "cpu_s": cpu, "converged": bool(p.converged),
            "residual": p.residual, "residual_float64": p.residual_float64,
            "max_hertz_overlap_m": max_overlap(p.positions, st.make_grains(p.params, p.radii)),
            "fire_steps": stages["FIRE"]["steps"],
            "newton_its": stages["Newton"]["steps"]}


def warm_up() -> float:
    """Load (or compile) the numba kernel on 30 spheres, outside the timings; CPU seconds."""
    t0 = time.process_time()
    params = make_params(30, 1, 1e-10)
    radii, pos = start_positions(params)
    contact_dynamics(pos, st.make_grains(params, radii), max_steps=5, log=lambda s: None)
    return time.process_time() - t0


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[314])
    ap.add_argument("--seeds", type=int, nargs="+", default=[1])
    ap.add_argument("--h", type=float, default=5e-4, help="time step (s)")
    ap.add_argument("--drag", type=float, default=30.0, help="global damping γ (1/s)")
    ap.add_argument("--max-sweeps", type=int, default=20)
    ap.add_argument("--omega", type=float, default=1.5, help="SOR factor of the sweeps")
    ap.add_argument("--balance", type=float, default=1e-6,
                    help="rest: impulses balance every weight to this (m g)")
    ap.add_argument("--max-steps", type=int, default=20_000, help="per cycle")
    ap.add_argument("--quench", action="store_true", help="FIRE-like v = 0 when P < 0")
    ap.add_argument("--beta", type=float, default=0.1,
                    help="share of an overlap corrected per step")
    ap.add_argument("--cycles", type=int, default=3, help="PGS/SLP/stability cycles at most")
    ap.add_argument("--quiet", type=float, default=2e-2,
                    help="PGS stops when no sphere moved this (mean radii) in 1000 steps")
    ap.add_argument("--slp-step", type=float, default=0.25,
                    help="the SLP polish's first box half-width (mean radii)")
    ap.add_argument("--no-polish", action="store_true", help="no SLP polish of the PGS bed")
    ap.add_argument("--default", action="store_true", help="also the default settle")
    ap.add_argument("--json", type=Path)
    a = ap.parse_args(argv)
    print(f"numba kernel loaded/compiled in {warm_up():.2f} s CPU (not in the timings)")
    rows = []
    for n in a.sizes:
        for seed in a.seeds:
            row = run_pgs(n, seed, h=a.h, drag=a.drag, quench=a.quench,
                          max_sweeps=a.max_sweeps, max_steps=a.max_steps, omega=a.omega,
                          balance=a.balance, beta=a.beta, quiet=a.quiet,
                          polish=not a.no_polish, max_cycles=a.cycles,
                          slp_step=a.slp_step)
            print({k: v for k, v in row.items() if k != "cycle_stats"}, flush=True)
            rows.append({"method": "pgs", **row})
            if a.default:
                row = run_default(n, seed)
                print(row, flush=True)
                rows.append({"method": "default", **row})
            if a.json:
                write_text(a.json, json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
