"""Settling protocol: sequential insertion → damped deposition → FIRE 2.0 → Newton.

Ends in the static equilibrium the paper's Sec. III starts from: frictionless
Hertz spheres (Eq. 19) under gravity in the container, with every sphere's
net force max_i |F_net,i| ≤ tol · m_i g (default tol = 1e-10).

Stages
------
1. Placement: random sequential insertion (:mod:`simulate.packing.placement`), or given
   positions, or (``placement="deposition"``) a hard-sphere bed from ballistic deposition
   with rolling (:mod:`simulate.packing.deposition`), which skips stage 2 and starts
   the FIRE ladder at the moduli × ``deposition_softening`` (automatic: 1e-4).
2. Deposition: velocity-Verlet MD under gravity with a normal contact dashpot
   (restitution e) and a weak global drag. The contact moduli are softened by a
   factor s (``deposition_softening``; automatic: impacts at the free-fall speed
   overlap by ≤ 5 % of a radius) so the time step, 1/20 of the Hertz collision
   time, is longer. Stops once the bed has landed (free-fall time passed, kinetic
   energy < 5 % of Σ m g R).
3. FIRE 2.0 (Guénolé et al., Comput. Mater. Sci. 175, 109584 (2020)), with the
   parameters of their Table 1 (N_delay = 20, f_inc = 1.1, f_dec = 0.5,
   α_start = 0.25, f_α = 0.99, Δt_max = 10 Δt, Δt_min = 0.02 Δt, N_P<0,max = 2000,
   initial delay, the half-step-back correction, semi-implicit Euler; the loop of
   :mod:`simulate.packing.fire`, shared with the periodic compression), first at
   the softened moduli and then with the moduli raised geometrically (≤ ×10 a
   level) to the true ones, each level down to ``fire_tol``. Frictionless spheres
   rearrange (roll off saddles) as contacts stiffen; FIRE does that robustly.
4. Newton with the true moduli: (H + μ k̄ I) Δ = F with the sparse Hessian
   (contact stiffness k n̂n̂ and the pre-stress −(F/r)(I − n̂n̂), :mod:`simulate.packing.forces`)
   and a sparse LU. Floppy directions: the Levenberg-Marquardt shift μ (adapted to
   the step's success) keeps the matrix regular for rattlers and the free slide
   along y; the mean y force is removed from the right-hand side and the mean
   y displacement from the step; a step that is not a descent direction is
   recomputed with the positive semi-definite K of Eq. 21 alone. Line search:
   Armijo on the energy while the energy change is resolvable in float64, then
   on the force norm. Positions are carried as reference + displacement with
   overlaps from error-free arithmetic (:func:`simulate.packing.forces.precise_contacts`).
   If Newton stalls (a sphere at a saddle, a flickering contact) or diverges (the
   residual rises ``NEWTON_DIVERGENCE`` × above its start: from a loose FIRE state
   the bed still creeps by ~1e-3 R and forms new contacts, outside the quadratic
   model), FIRE runs from Newton's best configuration to a 10× tighter tolerance and
   Newton starts again (up to ``NEWTON_ATTEMPTS``).

Experimental (``relaxation="slp"``): stages 2 and 3 are replaced by the hard-sphere
relaxation of :mod:`simulate.packing.slp` (sequential linear programming, then the
Hertz overlaps of its contact forces); Newton starts from there, FIRE only after a
failed Newton attempt.

If a limit is reached first, :class:`NotConvergedError` is raised (it carries the
unconverged :class:`~simulate.packing.result.Packing`, marked ``converged=False``).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from tqdm.auto import tqdm

from simulate.model.hertz import contact_duration
from simulate.packing.deposition import deposit_spheres
from simulate.packing.fire import fire2, flat_dot
from simulate.packing.forces import (
    ContactState,
    DynamicsKernel,
    Grains,
    NeighbourList,
    _two_sum,
    fast_contacts,
    hessian,
    precise_contacts,
    row_sq_norms,
)
from simulate.packing.params import DEPOSITION_BED_SOFTENING, PackingParams
from simulate.packing.placement import insert_spheres, sphere_radii
from simulate.packing.result import Packing, software_versions
from simulate.packing.slp import slp_stage

#: Newton iterations per attempt, and attempts (FIRE to a 10x tighter tolerance between)
NEWTON_CHUNK = 40
NEWTON_ATTEMPTS = 5
#: an attempt stops as diverging once the residual exceeds this factor times its start:
#: the start is then outside Newton's basin (the bed still has to creep and form contacts)
NEWTON_DIVERGENCE = 100.0

Callback = Callable[[str, int, float], None]


class NotConvergedError(RuntimeError):
    """The packing did not reach its force tolerance within the limits.

    Attributes
    ----------
    packing : Packing
        The unconverged result (``packing.converged`` is False).
    """

    def __init__(self, message: str, packing=None) -> None:
        super().__init__(message)
        self.packing = packing


@dataclass
class StageLog:
    """What one stage did: steps, wall-clock seconds, residual at start and end."""

    name: str
    steps: int = 0
    seconds: float = 0.0
    residual_start: float = math.nan
    residual_end: float = math.nan
    extra: dict = field(default_factory=dict)


class _Monitor:
    """Residual history, callback and one tqdm bar per stage (throttled)."""

    def __init__(self, progress: bool, callback: Callback | None, t0: float) -> None:
        self.progress = progress
        self.callback = callback
        self.t0 = t0
        self.history: list[tuple[str, int, float]] = []
        self.seconds: list[float] = []
        self.bar = None
        self._last = 0.0

    def open(self, stage: str, start: float, target: float, unit: str = "dec") -> None:
        """New bar: ``unit="dec"`` counts decades of residual from start to target;
        ``unit="ms"`` counts simulated time up to ``target`` seconds (deposition)."""
        self.close()
        self._unit, self._start, self._target = unit, start, target
        if self.progress:
            if unit == "dec":
                total = max(math.log10(max(start, target) / target), 1e-2)
            else:
                total = target * 1e3
            self.bar = tqdm(total=round(total, 2), desc=f"{stage:<10}", unit=unit,
                            bar_format="{desc}{percentage:3.0f}%|{bar}| {n:.1f}/{total:.1f} "
                                       + unit + " [{elapsed}{postfix}]", leave=False)

    def record(self, stage: str, step: int, residual: float, sim_time: float | None = None,
               force: bool = False) -> None:
        """Log the residual (max_i |F_net,i|/(m_i g)); update callback and bar."""
        self.history.append((stage, int(step), float(residual)))
        now = time.perf_counter()
        self.seconds.append(now - self.t0)
        if self.callback is not None:
            self.callback(stage, int(step), float(residual))
        if self.bar is not None and (force or now - self._last > 0.2):
            self._last = now
            if self._unit == "dec":
                done = math.log10(self._start / residual) if residual > 0 else self.bar.total
            else:
                done = 1e3 * (sim_time or 0.0)
            self.bar.n = round(min(max(done, 0.0), self.bar.total), 2)
            self.bar.set_postfix_str(f"step {step}, residual {residual:.2e} m g", refresh=False)
            self.bar.refresh()

    def close(self) -> None:
        if self.bar is not None:
            self.bar.refresh()
            self.bar.close()
            self.bar = None


def make_grains(params: PackingParams, radii: np.ndarray) -> Grains:
    """The static sphere data of a run.

    Parameters
    ----------
    params : PackingParams
        Material (density in kg/m³, moduli in Pa), container (m) and gravity (m/s²).
    radii : ndarray, shape (N,)
        Radii in m.

    Returns
    -------
    Grains
        Masses ρ (4/3)πR³ in kg, E*_pair = E/(2(1 − ν²)) and E*_wall = E/(1 − ν²) in Pa.
    """
    mat = params.material
    masses = mat.density * 4.0 / 3.0 * np.pi * radii ** 3
    return Grains(radii=radii, masses=masses, e_pair=mat.plane_strain_modulus / 2.0,
                  e_wall=mat.plane_strain_modulus, width=params.container.width,
                  length=params.container.length, gravity=params.gravity)


def residual(net: np.ndarray, grains: Grains) -> np.ndarray:
    """Force residual of every sphere in units of its weight.

    Parameters
    ----------
    net : ndarray, shape (N, 3)
        Net forces in N.
    grains : Grains
        The spheres (weights m_i g in N).

    Returns
    -------
    ndarray, shape (N,)
        |F_net,i| / (m_i g), dimensionless.
    """
    return np.sqrt(np.einsum("ij,ij->i", net, net)) / grains.weights


def _per_sphere(values: np.ndarray) -> np.ndarray | float:
    """A per-sphere factor as a broadcastable (N, 1) column, or one float if all are equal."""
    return float(values[0]) if np.all(values == values[0]) else values[:, None]


def _max_residual(net: np.ndarray, inv_w2: np.ndarray | float) -> float:
    """max_i |F_net,i| / (m_i g) from the net forces (N) and 1/(m_i g)² (per sphere or one)."""
    sq = row_sq_norms(net)  # einsum("ij,ij->i")'s bits, faster
    if isinstance(inv_w2, float):
        return math.sqrt(float(sq.max()) * inv_w2)
    return math.sqrt(float((sq * inv_w2[:, 0]).max()))


# --- deposition ----------------------------------------------------------------------------

def deposit(pos: np.ndarray, grains: Grains, params: PackingParams, es: float,
            monitor: _Monitor, log: StageLog) -> np.ndarray:
    """Damped MD under gravity with softened contacts until the bed has landed.

    Velocity Verlet; forces: softened Hertz contacts with a normal dashpot
    2ζ√(m* k) (ζ from the restitution e: ζ = −ln e / √(π² + ln² e)), a global
    drag −γ m v with γ = 0.1 √(g/⟨R⟩), and the weight. The time step is 1/20 of
    the Hertz collision time at the free-fall speed from the top of the column,
    and never above 0.3/ω_max (Gershgorin bound of the static contacts). Stops
    once the top sphere's free-fall time has passed and the kinetic energy is
    below 5 % of Σ m_i g R_i (the bed has landed; FIRE does the rest).

    Parameters
    ----------
    pos : ndarray, shape (N, 3)
        Initial centres in m (non-overlapping).
    grains : Grains
        The spheres.
    params : PackingParams
        Restitution and the time limit.
    es : float
        Factor on the contact moduli.
    monitor : _Monitor
        Progress and history.
    log : StageLog
        Filled in.

    Returns
    -------
    ndarray, shape (N, 3)
        Centres in m at the end of the deposition.
    """
    g = grains.gravity
    rmin, mmin = float(grains.radii.min()), float(grains.masses.min())
    height = float(pos[:, 2].max())
    v_fall = math.sqrt(2.0 * g * max(height, rmin))
    tc = min(contact_duration(mmin / 2, es * grains.e_pair, rmin / 2, v_fall),
             contact_duration(mmin, es * grains.e_wall, rmin, v_fall))
    dt_collision = tc / 20.0
    ln_e = math.log(params.restitution)
    zeta = -ln_e / math.sqrt(math.pi ** 2 + ln_e ** 2)
    drag = 0.1 * math.sqrt(g / float(grains.radii.mean()))
    t_fall = math.sqrt(2.0 * height / g)
    t_max = params.max_deposition_time or (10.0 * t_fall + 0.05)
    kernel = DynamicsKernel(grains, skin=0.2 * rmin, e_scale=es, zeta=zeta)
    x = np.array(pos, dtype=float)
    v = np.zeros_like(x)
    m = grains.masses[:, None]
    inv_m = _per_sphere(1.0 / grains.masses)
    energy_unit = float(np.sum(grains.weights * grains.radii))
    f, _ = kernel.forces(x, v)
    a = f * inv_m - drag * v
    tmp = np.empty_like(x)
    dt = min(dt_collision, 0.3 / kernel.stiffness_bound(x))
    t = 0.0
    step = 0
    ke = 0.0
    log.residual_start = float(residual(f, grains).max())
    monitor.open("deposition", 1.0, t_fall, unit="ms")
    monitor.record("deposition", 0, log.residual_start, 0.0)
    check = 25
    stop = "time limit"
    while t < t_max:
        a *= 0.5 * dt
        v += a
        np.multiply(v, dt, out=tmp)
        x += tmp
        f, rebuilt = kernel.forces(x, v)
        np.multiply(f, inv_m, out=a)
        np.multiply(v, drag, out=tmp)
        a -= tmp
        np.multiply(a, 0.5 * dt, out=tmp)
        v += tmp
        t += dt
        step += 1
        if rebuilt:
            dt = min(dt_collision, 0.3 / kernel.stiffness_bound(x))
        if step % check == 0:
            if not np.all(np.isfinite(x)):
                raise FloatingPointError("deposition became unstable (non-finite positions)")
            ke = 0.5 * float(np.sum(m * v * v)) / energy_unit
            monitor.record("deposition", step, float(residual(f, grains).max()), t)
            if t > t_fall and ke < 0.05:
                stop = "landed"
                break
    f, _ = kernel.forces(x)
    res = float(residual(f, grains).max())
    monitor.record("deposition", step, res, t, force=True)
    log.steps = step
    log.residual_end = res
    log.extra = {"simulated_time_s": t, "dt_s": dt, "dt_collision_s": dt_collision,
                 "free_fall_time_s": t_fall, "contact_damping_ratio": zeta,
                 "drag_per_s": drag, "softening": es, "neighbour_builds": kernel.nl.builds,
                 "kinetic_energy_per_mgR": ke, "stopped_by": stop,
                 "force_kernel": kernel.backend, "force_kernel_rule": kernel.backend_rule}
    return x


# --- FIRE 2.0 ------------------------------------------------------------------------------

def fire(pos: np.ndarray, grains: Grains, tol: float, max_steps: int, e_scale: float,
         monitor: _Monitor, log: StageLog) -> tuple[np.ndarray, float]:
    """FIRE 2.0 minimisation of the energy (Guénolé et al. 2020, Algorithm 2, Table 1).

    Δt_MD = 0.2/ω_max (Gershgorin bound of M⁻¹K, recomputed at every neighbour
    rebuild); Δt_max = min(10 Δt_MD, 1.9/ω_max), Δt_min = 0.02 Δt_MD.

    Parameters
    ----------
    pos : ndarray, shape (N, 3)
        Start positions in m.
    grains : Grains
        The spheres.
    tol : float
        Stop when max_i |F_net,i| / (m_i g) ≤ tol.
    max_steps : int
        Step limit.
    e_scale : float
        Factor on the contact moduli.
    monitor, log
        Progress and record.

    Returns
    -------
    positions : ndarray, shape (N, 3)
        Final centres in m.
    residual : float
        Final max_i |F_net,i| / (m_i g).
    """
    rmin = float(grains.radii.min())
    kernel = DynamicsKernel(grains, skin=0.1 * rmin, e_scale=e_scale)
    inv_w2 = _per_sphere(1.0 / grains.weights ** 2)

    def forces(x: np.ndarray) -> tuple[np.ndarray, float, bool]:
        f, rebuilt = kernel.forces(x)
        return f, _max_residual(f, inv_w2), rebuilt

    def record(step: int, res: float) -> None:
        if step == 0:
            log.residual_start = res
            monitor.open("FIRE", res, tol)
        monitor.record("FIRE", step, res)

    run = fire2(pos, forces, kernel.stiffness_bound, _per_sphere(1.0 / grains.masses), tol,
                max_steps, record=record)
    monitor.record("FIRE", run.steps, run.residual, force=True)
    log.steps = run.steps
    log.residual_end = run.residual
    stop = ("no progress (P <= 0 for N_P<0,max steps)" if run.stopped_by == "no progress"
            else run.stopped_by)
    log.extra = {"stopped_by": stop, "dt_md_s": run.dt_md, "neighbour_builds": kernel.nl.builds,
                 "e_scale": e_scale, "force_kernel": kernel.backend,
                 "force_kernel_rule": kernel.backend_rule}
    return run.positions, run.residual


# --- Newton --------------------------------------------------------------------------------

@dataclass
class NewtonResult:
    """Final state of the Newton stage."""

    ref: np.ndarray
    disp: np.ndarray
    state: ContactState
    residual: float
    converged: bool
    message: str


def _solve(mat: sp.csr_matrix, rhs: np.ndarray) -> np.ndarray:
    lu = spla.splu(mat.tocsc(), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                   options={"SymmetricMode": True})
    out = lu.solve(rhs)
    if not np.all(np.isfinite(out)):
        raise np.linalg.LinAlgError("singular Newton matrix")
    return out


def newton(pos: np.ndarray, grains: Grains, tol: float, max_steps: int, monitor: _Monitor,
           log: StageLog, step0: int = 0,
           divergence: float = NEWTON_DIVERGENCE) -> NewtonResult:
    """Newton polishing to max_i |F_net,i| ≤ tol m_i g with the true moduli.

    Each iteration solves (H + μ k̄ I) Δ = F (H the sparse Hessian with the pre-stress
    term, k̄ its mean diagonal, F the net forces with their mean y part removed),
    removes the mean y displacement and searches along Δ: Armijo on the energy
    while its change is resolvable, else a decrease of the force norm. A step that
    is not a descent direction is recomputed with K of Eq. 21 (positive
    semi-definite); a failed search raises μ ×100, a full step lowers it ×1000.
    Every accepted step is folded exactly into the reference positions.

    The energy descent may raise the force residual far above its start (the
    quadratic model only holds within ~ an overlap of the minimum, while from a
    loose FIRE state the bed still creeps by ~1e-3 R and forms new contacts): the
    attempt then stops as diverging once the residual exceeds ``divergence`` times
    its start, and an unconverged attempt returns its best configuration (lowest
    max residual), so that FIRE resumes from there rather than from a disturbed bed.

    Parameters
    ----------
    pos : ndarray, shape (N, 3)
        Start centres in m.
    grains : Grains
        The spheres.
    tol : float
        Force tolerance in units of m_i g.
    max_steps : int
        Limit on Newton iterations in this call.
    monitor, log
        Progress and record (``log`` accumulates over calls).
    step0 : int, optional
        Iterations already done (numbering of the history).
    divergence : float, optional
        Stop once max_i |F_net,i|/(m_i g) exceeds this factor times its start
        (dimensionless, > 1; ``inf`` never stops).

    Returns
    -------
    NewtonResult
        Positions as ``ref + disp``, contacts, residual and status: the final
        configuration if converged, else the one with the lowest residual.
    """
    if not divergence > 1.0:
        raise ValueError(f"divergence must be > 1, got {divergence!r}")
    n = grains.n
    ref = np.array(pos, dtype=float)
    disp = np.zeros_like(ref)
    nl = NeighbourList(grains, skin=0.1 * float(grains.radii.min()))
    nl.build(ref)
    wts = grains.weights
    lam = 1e-6
    step = step0
    factorisations = 0
    state = precise_contacts(ref, disp, grains, nl)
    res = float(residual(state.net, grains).max())
    if math.isnan(log.residual_start):
        log.residual_start = res
    monitor.open("Newton", res, tol)
    monitor.record("Newton", step, res, force=True)
    message = "converged"
    res_start = res
    best = (res, ref, disp, state)
    while res > tol:
        if step - step0 >= max_steps:
            message = f"Newton step limit ({max_steps}) reached"
            break
        if res > divergence * res_start:
            message = (f"Newton diverging (residual {res:.3g} m g > {divergence:g} x its start"
                       f" {res_start:.3g} m g)")
            break
        step += 1
        rhs = state.net.copy()
        rhs[:, 1] -= rhs[:, 1].mean()
        rhs = rhs.ravel()
        scaled = state.net / wts[:, None]
        f_norm = math.sqrt(flat_dot(scaled, scaled))
        e_el = state.elastic_energy(grains)
        accepted = False
        for prestress in (True, False):
            h = hessian(state, n, prestress=prestress)
            diag = h.diagonal()
            kbar = float(diag[diag > 0].mean()) if np.any(diag > 0) else 1.0
            tries = 0
            while not accepted and tries < 12:
                tries += 1
                shift = sp.identity(3 * n, format="csr") * (lam * kbar)
                try:
                    delta = _solve(h + shift, rhs)
                    factorisations += 1
                except (RuntimeError, np.linalg.LinAlgError):
                    lam *= 100.0
                    continue
                delta = delta.reshape(n, 3)
                delta[:, 1] -= delta[:, 1].mean()
                slope = flat_dot(rhs, delta)  # = −∇E·Δ
                if slope <= 0:
                    if prestress:
                        break  # not a descent direction: fall back to K of Eq. 21
                    lam *= 100.0
                    continue
                big = float(np.sqrt(np.einsum("ij,ij->i", delta, delta)).max())
                alpha = min(1.0, 0.05 * float(grains.radii.min()) / max(big, 1e-300))
                ok = False
                for _ in range(40):
                    trial = disp + alpha * delta
                    nl.update(ref + trial)
                    st_t = precise_contacts(ref, trial, grains, nl)
                    d_grav = grains.gravity * flat_dot(grains.masses, alpha * delta[:, 2])
                    d_e = st_t.elastic_energy(grains) - e_el + d_grav
                    if alpha * slope > 1e-11 * max(e_el, 1e-300):
                        ok = d_e <= -1e-4 * alpha * slope
                    else:
                        scaled = st_t.net / wts[:, None]
                        ok = math.sqrt(flat_dot(scaled, scaled)) < f_norm
                    if ok:
                        break
                    alpha *= 0.5
                if ok:
                    accepted = True
                    # fold the step into the reference (exactly): keeps disp tiny, so
                    # disp_j − disp_i is computed without rounding error
                    ref, disp = _two_sum(ref, trial)
                    state = st_t
                    lam = max(lam * 1e-3, 1e-14) if alpha == 1.0 else lam * 10.0
                else:
                    lam *= 100.0
            if accepted:
                break
        if not accepted:
            message = "Newton line search failed (no descent step found)"
            break
        res = float(residual(state.net, grains).max())
        monitor.record("Newton", step, res, force=True)
        if res < best[0]:
            best = (res, ref, disp, state)
    converged = res <= tol
    if not converged and best[0] < res:
        res, ref, disp, state = best
        message += f"; best configuration kept (residual {res:.3g} m g)"
        monitor.record("Newton", step, res, force=True)
    log.steps = step
    log.residual_end = res
    log.extra["factorisations"] = log.extra.get("factorisations", 0) + factorisations
    log.extra["neighbour_builds"] = log.extra.get("neighbour_builds", 0) + nl.builds
    log.extra["message"] = message
    return NewtonResult(ref, disp, state, res, converged, message)


def auto_softening(grains: Grains, height: float) -> float:
    """Modulus factor for deposition: impacts at the free-fall speed overlap by ≤ 5 % of R.

    A Hertz impact at speed v overlaps by δ = (15 m* v² / (16 E* √R*))^{2/5}, so
    δ ∝ E*^{-2/5}; the factor s makes δ(s E*) = 0.05 R_min, within [1e-6, 1e-2].

    Parameters
    ----------
    grains : Grains
        The spheres.
    height : float
        Height of the fall in m.

    Returns
    -------
    float
        The factor s.
    """
    rmin, mmin = float(grains.radii.min()), float(grains.masses.min())
    v = math.sqrt(2.0 * grains.gravity * max(height, rmin))
    ms, rs = mmin / 2.0, rmin / 2.0
    delta = (15.0 * ms * v * v / (16.0 * grains.e_pair * math.sqrt(rs))) ** 0.4
    return float(min(max((delta / (0.05 * rmin)) ** 2.5, 1e-6), 1e-2))


# --- the whole protocol --------------------------------------------------------------------

def _check_initial(params: PackingParams, positions: np.ndarray | None,
                   radii: np.ndarray | None) -> tuple[np.ndarray | None, np.ndarray | None]:
    n = params.n_spheres
    if radii is not None:
        radii = np.array(radii, dtype=float)
        if radii.shape != (n,) or not np.all(np.isfinite(radii)) or np.any(radii <= 0):
            raise ValueError(f"radii must be {n} finite numbers > 0 (m)")
    if positions is not None:
        positions = np.array(positions, dtype=float)
        if positions.shape != (n, 3) or not np.all(np.isfinite(positions)):
            raise ValueError(f"initial positions must be a finite ({n}, 3) array (m)")
        c = params.container
        if np.any(positions[:, 0] < 0) or np.any(positions[:, 0] > c.width) \
                or np.any(positions[:, 2] < 0):
            raise ValueError("initial positions must lie inside the container"
                             f" (0 <= x <= {c.width:g} m, z >= 0)")
    return positions, radii


def settle(params: PackingParams, *, initial_positions: np.ndarray | None = None,
           radii: np.ndarray | None = None, progress: bool = True,
           callback: Callback | None = None, raise_on_failure: bool = True) -> Packing:
    """Run the whole protocol (placement, deposition, FIRE 2.0, Newton) and return the packing.

    Parameters
    ----------
    params : PackingParams
        The system and the tolerances (checked on construction).
    initial_positions : ndarray, shape (N, 3), optional
        Start centres in m instead of the sequential insertion (e.g. to start
        another code from the same placement).
    radii : ndarray, shape (N,), optional
        Radii in m instead of drawing them from the seed.
    progress : bool, optional
        Show tqdm bars (residual decades gained per stage, residual as postfix).
    callback : callable, optional
        ``callback(stage, step, residual)`` called as the residual is recorded
        (residual = max_i |F_net,i|/(m_i g), conservative forces only).
    raise_on_failure : bool, optional
        Raise :class:`NotConvergedError` if the tolerance is not reached (default);
        otherwise return the packing with ``converged=False``.

    Returns
    -------
    Packing
        The settled packing with stage log, residual history and timings.

    Raises
    ------
    ValueError
        On bad inputs, before any work.
    NotConvergedError
        If a limit is reached before max_i |F_net,i| ≤ tol m_i g.
    """
    positions, radii = _check_initial(params, initial_positions, radii)
    t_start = time.perf_counter()
    rng = np.random.default_rng(params.seed)
    if radii is None:
        radii = sphere_radii(params.n_spheres, params.radius, params.polydispersity,
                             params.size_distribution, rng)
    vol = float(np.sum(4.0 / 3.0 * np.pi * radii ** 3))
    params.container.check_spheres(float(radii.max()), vol,
                                   monodisperse=bool(np.all(radii == radii[0])))
    grains = make_grains(params, radii)
    monitor = _Monitor(progress, callback, t_start)
    logs: list[StageLog] = []
    timing: dict[str, float] = {}
    try:
        t0 = time.perf_counter()
        ballistic = None
        if positions is None and params.placement == "deposition":
            positions, ballistic = deposit_spheres(radii, params.container, rng, progress)
            initial = (f"sequential ballistic deposition with rolling, seed {params.seed}")
        elif positions is None:
            positions = insert_spheres(radii, params.container, rng, params.insertion_fraction)
            initial = (f"random sequential insertion, seed {params.seed}, packing fraction"
                       f" {params.insertion_fraction}")
        else:
            initial = "given positions"
        timing["placement"] = time.perf_counter() - t0

        log = StageLog("deposition")
        t0 = time.perf_counter()
        if params.relaxation == "slp":  # hard-sphere SLP, then Hertz overlaps (experimental)
            log.name, es = "SLP", 1.0
            x = slp_stage(positions, grains, monitor, log)
        elif ballistic is not None:
            # a hard-sphere bed at rest already: no MD; FIRE builds the Hertz overlaps
            es = params.deposition_softening or DEPOSITION_BED_SOFTENING
            x = np.array(positions, dtype=float)
            log.residual_start = log.residual_end = math.nan
            log.extra = {"ballistic": ballistic.to_dict(), "softening": es,
                         "stopped_by": "skipped (ballistic deposition)"}
        else:
            es = params.deposition_softening or auto_softening(grains,
                                                               float(positions[:, 2].max()))
            x = deposit(positions, grains, params, es, monitor, log)
        timing[log.name] = log.seconds = time.perf_counter() - t0
        logs.append(log)

        # FIRE at the softened moduli, then ×10 at a time up to the true ones
        log = StageLog("FIRE")
        t0 = time.perf_counter()
        n_up = max(math.ceil(math.log10(1.0 / es) - 1e-9), 0)
        levels = [es ** (1.0 - k / n_up) if n_up else 1.0 for k in range(n_up + 1)]
        levels[-1] = 1.0
        fire_steps = 0
        per_level = []
        for e in levels:
            x[:, 1] = np.mod(x[:, 1], params.container.length)
            sub = StageLog("FIRE")
            # from the SLP's Hertz start Newton goes first (FIRE only after a failed attempt)
            level_tol = math.inf if params.relaxation == "slp" else params.fire_tol
            x, res = fire(x, grains, level_tol, params.fire_step_limit - fire_steps, e,
                          monitor, sub)
            fire_steps += sub.steps
            per_level.append({"e_scale": e, "steps": sub.steps, "residual": res,
                              "stopped_by": sub.extra["stopped_by"]})
            if res > level_tol:
                break
            if math.isnan(log.residual_start):
                log.residual_start = sub.residual_start
        x[:, 1] = np.mod(x[:, 1], params.container.length)
        log.steps, log.residual_end = fire_steps, res
        log.extra = {"levels": per_level, "softening": es,
                     **{k: sub.extra[k] for k in ("force_kernel", "force_kernel_rule")}}
        timing["FIRE"] = log.seconds = time.perf_counter() - t0
        logs.append(log)

        # Newton; if it stalls (a sphere rolling off a saddle, contacts flickering),
        # FIRE tightens the start and Newton tries again
        nlog = StageLog("Newton")
        t_newton = 0.0
        fire_tol = params.fire_tol
        newton_steps = 0
        for attempt in range(NEWTON_ATTEMPTS):
            t0 = time.perf_counter()
            budget = min(NEWTON_CHUNK, params.max_newton_steps - newton_steps)
            nr = newton(x, grains, params.tol, budget, monitor, nlog, step0=newton_steps)
            newton_steps = nlog.steps
            t_newton += time.perf_counter() - t0
            if nr.converged or newton_steps >= params.max_newton_steps:
                break
            if attempt == NEWTON_ATTEMPTS - 1:
                break
            fire_tol /= 10.0
            t0 = time.perf_counter()
            sub = StageLog("FIRE")
            x, res = fire(_two_sum(nr.ref, nr.disp)[0], grains, fire_tol,
                          params.fire_step_limit - fire_steps, 1.0, monitor, sub)
            fire_steps += sub.steps
            log.steps = fire_steps
            per_level.append({"e_scale": 1.0, "steps": sub.steps, "residual": res,
                              "stopped_by": sub.extra["stopped_by"], "after_newton": True})
            timing["FIRE"] += time.perf_counter() - t0
        nlog.extra["attempts"] = attempt + 1
        log.seconds = timing["FIRE"]  # with the FIRE runs between Newton attempts
        timing["Newton"] = nlog.seconds = t_newton
        logs.append(nlog)
    finally:
        monitor.close()
    hi, lo = _two_sum(nr.ref, nr.disp)
    contacts = nr.state.to_contacts(grains)
    res_all = float(residual(nr.state.net, grains).max())
    nl64 = NeighbourList(grains, skin=0.1 * float(radii.min()))
    nl64.build(hi)
    res64 = float(residual(fast_contacts(hi, grains, nl64).net, grains).max())
    timing["total"] = time.perf_counter() - t_start
    converged = bool(nr.converged and res_all <= params.tol)
    packing = Packing(
        params=params, positions=hi, positions_lo=lo, radii=radii, masses=grains.masses,
        contacts=contacts, converged=converged, residual=res_all, residual_float64=res64,
        stages=[{"name": s.name, "steps": s.steps,
                 # a skipped stage (the ballistic bed's deposition) has no residuals: null
                 "residual_start": None if math.isnan(s.residual_start) else s.residual_start,
                 "residual_end": None if math.isnan(s.residual_end) else s.residual_end,
                 **s.extra} for s in logs],
        history=[list(h) for h in monitor.history],
        timing={"seconds": timing, "history_seconds": monitor.seconds,
                "stages_seconds": {s.name: s.seconds for s in logs}},
        initial=initial, software=software_versions(), message=nr.message)
    if not converged and raise_on_failure:
        raise NotConvergedError(
            f"packing did not converge: residual {res_all:.3g} m g > tol {params.tol:.3g}"
            f" ({nr.message})", packing)
    return packing
