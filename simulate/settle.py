"""Settling protocol: sequential insertion → damped deposition → FIRE 2.0 → Newton.

Ends in the static equilibrium the paper's Sec. III starts from: frictionless
Hertz spheres (Eq. 19) under gravity in the container, with every sphere's
net force max_i |F_net,i| ≤ tol · m_i g (default tol = 1e-10).

Stages
------
1. Placement: random sequential insertion (:mod:`simulate.placement`), or given positions.
2. Deposition: velocity-Verlet MD under gravity with a normal contact dashpot
   (restitution e) and a weak global drag. The contact moduli are softened by
   ``deposition_softening`` so the time step (set by the Hertz collision
   time at the free-fall speed) is longer; the run stops as soon as no sphere
   is falling any more (every |F_net,i| < 0.1 m_i g, conservative forces only).
3. FIRE 2.0 (Guénolé et al., Comput. Mater. Sci. 175, 109584 (2020)), with the
   parameters of their Table 1 (N_delay = 20, f_inc = 1.1, f_dec = 0.5,
   α_start = 0.25, f_α = 0.99, Δt_max = 10 Δt, Δt_min = 0.02 Δt, N_P<0,max = 2000,
   initial delay, the half-step-back correction, semi-implicit Euler), still
   with the softened moduli, down to ``fire_tol``.
4. Newton: the true moduli are restored in steps of ×10 (continuation), and at
   each level Newton steps solve (H + μ k̄ I) Δ = F with the sparse Hessian
   (contact stiffness k n̂n̂ and the pre-stress −(F/r)(I − n̂n̂), :mod:`simulate.forces`)
   and a sparse LU. Floppy directions: the Levenberg-Marquardt shift μ (adapted to
   the step's success) keeps the matrix regular for rattlers and the free slide
   along y; the mean y force is removed from the right-hand side and the mean
   y displacement from the step; a step that is not a descent direction is
   recomputed with the positive semi-definite K of Eq. 21 alone. Line search:
   Armijo on the energy while the energy change is resolvable in float64, then
   on the force norm. Positions are carried as reference + displacement with
   overlaps from error-free arithmetic (:func:`simulate.forces.precise_contacts`).

If a limit is reached first, :class:`NotConvergedError` is raised (it carries the
unconverged :class:`~simulate.packing.Packing`, marked ``converged=False``).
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

from simulate.forces import (
    ContactState,
    DynamicsKernel,
    Grains,
    NeighbourList,
    _two_sum,
    fast_contacts,
    hessian,
    precise_contacts,
)
from simulate.hertz import contact_duration
from simulate.packing_params import PackingParams
from simulate.placement import insert_spheres, sphere_radii

#: FIRE 2.0 parameters, Guénolé et al. (2020) Table 1
FIRE2 = {"n_delay": 20, "f_inc": 1.1, "f_dec": 0.5, "alpha_start": 0.25, "f_alpha": 0.99,
         "dt_max_factor": 10.0, "dt_min_factor": 0.02, "n_negative_max": 2000,
         "initial_delay": True}

#: deposition hands over to FIRE when every |F_net,i| < DEPOSITION_TOL · m_i g
DEPOSITION_TOL = 0.1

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
                                       + unit + " [{elapsed}{postfix}]", leave=True)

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
    """The :class:`~simulate.forces.Grains` of ``params`` with these radii (m)."""
    mat = params.material
    masses = mat.density * 4.0 / 3.0 * np.pi * radii ** 3
    return Grains(radii=radii, masses=masses, e_pair=mat.plane_strain_modulus / 2.0,
                  e_wall=mat.plane_strain_modulus, width=params.container.width,
                  length=params.container.length, gravity=params.gravity)


def residual(net: np.ndarray, grains: Grains) -> np.ndarray:
    """|F_net,i| / (m_i g) for every sphere (dimensionless)."""
    return np.sqrt(np.einsum("ij,ij->i", net, net)) / grains.weights


def _omega_bound(state: ContactState, grains: Grains) -> float:
    """Gershgorin bound on the largest angular frequency of M⁻¹K, in rad/s."""
    ksum = np.bincount(np.concatenate([state.pi, state.pj, state.wi]),
                       weights=np.concatenate([state.pk, state.pk, state.wk]),
                       minlength=grains.n)
    return math.sqrt(max(2.0 * float(np.max(ksum / grains.masses)), 1e-300))


# --- deposition ----------------------------------------------------------------------------

def deposit(pos: np.ndarray, grains: Grains, params: PackingParams, monitor: _Monitor,
            log: StageLog) -> np.ndarray:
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
        Restitution, softening and the time limit.
    monitor : _Monitor
        Progress and history.
    log : StageLog
        Filled in.

    Returns
    -------
    ndarray, shape (N, 3)
        Centres in m at the end of the deposition.
    """
    es = params.deposition_softening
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
    energy_unit = float(np.sum(grains.weights * grains.radii))
    f, _ = kernel.forces(x, v)
    a = f / m - drag * v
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
        v += 0.5 * dt * a
        x += dt * v
        f, rebuilt = kernel.forces(x, v)
        a = f / m - drag * v
        v += 0.5 * dt * a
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
                 "kinetic_energy_per_mgR": ke, "stopped_by": stop}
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
    p = FIRE2
    rmin = float(grains.radii.min())
    kernel = DynamicsKernel(grains, skin=0.1 * rmin, e_scale=e_scale)
    x = np.array(pos, dtype=float)
    m = grains.masses[:, None]
    wts = grains.weights
    f, _ = kernel.forces(x)
    omega = kernel.stiffness_bound(x)
    dt_md = 0.2 / omega
    dt = dt_md
    dt_max = min(p["dt_max_factor"] * dt_md, 1.9 / omega)
    dt_min = p["dt_min_factor"] * dt_md
    alpha = p["alpha_start"]
    v = np.zeros_like(x)
    n_pos = n_neg = 0
    res = float((np.sqrt(np.einsum("ij,ij->i", f, f)) / wts).max())
    log.residual_start = res
    monitor.open("FIRE", res, tol)
    monitor.record("FIRE", 0, res)
    step = 0
    stop = "tolerance"
    while res > tol:
        if step >= max_steps:
            stop = "step limit"
            break
        step += 1
        power = float(np.vdot(f, v))
        if power > 0:
            n_pos += 1
            n_neg = 0
            if n_pos > p["n_delay"]:
                dt = min(dt * p["f_inc"], dt_max)
                alpha *= p["f_alpha"]
        else:
            n_pos = 0
            n_neg += 1
            if n_neg > p["n_negative_max"]:
                stop = "no progress (P <= 0 for N_P<0,max steps)"
                break
            if not (p["initial_delay"] and step < p["n_delay"]):
                if dt * p["f_dec"] >= dt_min:
                    dt *= p["f_dec"]
                alpha = p["alpha_start"]
            x -= 0.5 * dt * v  # half step back
            v[:] = 0.0
        v += dt * f / m
        vn, fn = math.sqrt(float(np.vdot(v, v))), math.sqrt(float(np.vdot(f, f)))
        if fn > 0:
            v *= 1.0 - alpha
            v += (alpha * vn / fn) * f
        x += dt * v
        f, rebuilt = kernel.forces(x)
        if rebuilt:
            omega = kernel.stiffness_bound(x)
            dt_max = min(p["dt_max_factor"] * dt_md, 1.9 / omega)
            dt = min(dt, dt_max)
        res = float((np.sqrt(np.einsum("ij,ij->i", f, f)) / wts).max())
        if step % 50 == 0:
            monitor.record("FIRE", step, res)
    monitor.record("FIRE", step, res, force=True)
    log.steps = step
    log.residual_end = res
    log.extra = {"stopped_by": stop, "dt_md_s": dt_md, "neighbour_builds": kernel.nl.builds,
                 "e_scale": e_scale}
    return x, res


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


def newton(pos: np.ndarray, grains: Grains, tol: float, max_steps: int, e_start: float,
           monitor: _Monitor, log: StageLog, ramp: float = 10.0) -> NewtonResult:
    """Newton polishing to max_i |F_net,i| ≤ tol m_i g, raising the moduli from e_start to 1.

    Parameters
    ----------
    pos : ndarray, shape (N, 3)
        Start centres in m.
    grains : Grains
        The spheres.
    tol : float
        Force tolerance in units of m_i g.
    max_steps : int
        Limit on Newton iterations (all levels together).
    e_start : float
        Modulus factor of the start configuration (the FIRE stage's).
    monitor, log
        Progress and record.
    ramp : float, optional
        Ratio between successive modulus levels.

    Returns
    -------
    NewtonResult
        Positions as ``ref + disp``, final contacts, residual and status.
    """
    n = grains.n
    levels = []
    e = e_start
    while e < 1.0:
        e = min(e * ramp, 1.0)
        levels.append(e)
    if not levels:
        levels = [1.0]
    ref = np.array(pos, dtype=float)
    disp = np.zeros_like(ref)
    nl = NeighbourList(grains, skin=0.1 * float(grains.radii.min()))
    nl.build(ref)
    wts = grains.weights
    lam = 1e-6
    step = 0
    factorisations = 0
    state = precise_contacts(ref, disp, grains, nl, levels[0])
    res = float(residual(state.net, grains).max())
    log.residual_start = res
    monitor.open("Newton", res, tol)
    monitor.record("Newton", 0, res)
    message = "converged"
    converged = False
    for level, es in enumerate(levels):
        final = level == len(levels) - 1
        level_tol = tol if final else max(tol, 1e-4)
        state = precise_contacts(ref, disp, grains, nl, es)
        res = float(residual(state.net, grains).max())
        while res > level_tol:
            if step >= max_steps:
                message = f"Newton step limit ({max_steps}) reached"
                break
            step += 1
            rhs = state.net.copy()
            rhs[:, 1] -= rhs[:, 1].mean()
            rhs = rhs.ravel()
            f_norm = float(np.linalg.norm(state.net / wts[:, None]))
            e_el = state.elastic_energy(grains, es)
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
                    slope = float(np.vdot(rhs, delta.ravel()))  # = −∇E·Δ
                    if slope <= 0:
                        if prestress:
                            break  # not a descent direction: fall back to K of Eq. 21
                        lam *= 100.0
                        continue
                    big = float(np.sqrt(np.einsum("ij,ij->i", delta, delta)).max())
                    alpha = min(1.0, 0.05 * float(grains.radii.min()) / max(big, 1e-300))
                    for _ in range(40):
                        trial = disp + alpha * delta
                        nl.update(ref + trial)
                        st_t = precise_contacts(ref, trial, grains, nl, es)
                        d_grav = grains.gravity * float(np.dot(grains.masses, alpha * delta[:, 2]))
                        d_e = st_t.elastic_energy(grains, es) - e_el + d_grav
                        if alpha * slope > 1e-11 * max(e_el, 1e-300):
                            ok = d_e <= -1e-4 * alpha * slope
                        else:
                            ok = float(np.linalg.norm(st_t.net / wts[:, None])) < f_norm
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
        else:
            continue
        break
    else:
        converged = res <= tol
        if not converged:
            message = f"residual {res:.3g} above tol {tol:.3g}"
    if disp.size and np.abs(disp).max() > 0.5 * nl.skin:
        nl.build(ref + disp)
        state = precise_contacts(ref, disp, grains, nl, 1.0)
    log.steps = step
    log.residual_end = res
    log.extra = {"levels": levels, "factorisations": factorisations,
                 "neighbour_builds": nl.builds, "message": message}
    return NewtonResult(ref, disp, state, res, converged, message)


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
           callback: Callback | None = None, raise_on_failure: bool = True):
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
    from simulate.packing import Packing, software_versions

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
        if positions is None:
            positions = insert_spheres(radii, params.container, rng, params.insertion_fraction)
            initial = (f"random sequential insertion, seed {params.seed}, packing fraction"
                       f" {params.insertion_fraction}")
        else:
            initial = "given positions"
        timing["placement"] = time.perf_counter() - t0

        log = StageLog("deposition")
        t0 = time.perf_counter()
        x = deposit(positions, grains, params, monitor, log)
        timing["deposition"] = log.seconds = time.perf_counter() - t0
        logs.append(log)

        log = StageLog("FIRE")
        t0 = time.perf_counter()
        x[:, 1] = np.mod(x[:, 1], params.container.length)
        x, _ = fire(x, grains, params.fire_tol, params.max_fire_steps,
                    params.deposition_softening, monitor, log)
        x[:, 1] = np.mod(x[:, 1], params.container.length)
        timing["FIRE"] = log.seconds = time.perf_counter() - t0
        logs.append(log)

        log = StageLog("Newton")
        t0 = time.perf_counter()
        nr = newton(x, grains, params.tol, params.max_newton_steps,
                    params.deposition_softening, monitor, log)
        timing["Newton"] = log.seconds = time.perf_counter() - t0
        logs.append(log)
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
        stages=[{"name": s.name, "steps": s.steps, "residual_start": s.residual_start,
                 "residual_end": s.residual_end, **s.extra} for s in logs],
        history=[list(h) for h in monitor.history],
        timing={"seconds": timing, "history_seconds": monitor.seconds,
                "stages_seconds": {s.name: s.seconds for s in logs}},
        initial=initial, software=software_versions(), message=nr.message)
    if not converged and raise_on_failure:
        raise NotConvergedError(
            f"packing did not converge: residual {res_all:.3g} m g > tol {params.tol:.3g}"
            f" ({nr.message})", packing)
    return packing
