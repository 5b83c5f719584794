"""Isotropic compression of frictionless Hertz spheres in a periodic cell to a target pressure.

The jamming protocol of docs/jamming.md (after O'Hern, Silbert, Liu & Nagel,
PRE 68, 011306 (2003)): random positions at a packing fraction above jamming,
quenched to the nearest energy minimum of the Hertz energy
U = Σ_c (8/15) E* √R* δ_c^{5/2} (the paper's Eq. 19 integrated), then the
cell is rescaled (affinely, every centre with it) and re-minimised until the
virial pressure p = (1/(3V)) Σ_c F_c r_c is the target one.

Stages of every rescaling
-------------------------
1. FIRE 2.0 (Guénolé et al., Comput. Mater. Sci. 175, 109584 (2020); the
   settler's loop :func:`simulate.packing.fire.fire2`) at fixed cell, down to
   ``fire_tol`` (max_i |F_net,i| in units of the mean contact force F̄).
2. Newton on the full Hessian (K of Eq. 21 plus the pre-stress −(F/r)(I − n̂n̂)),
   with a small Levenberg-Marquardt shift for the three translations and the
   rattlers, to ``tol`` · F̄ (only once the pressure is within 10 ×
   ``pressure_rtol`` of the target).
3. The next packing fraction from the secant of p^{2/3} against φ
   (p ∝ (φ − φ_J)^{3/2} for Hertz contacts, so p^{2/3} is nearly linear in φ).

Done when |p − P| ≤ ``pressure_rtol`` · P and max_i |F_net,i| ≤ ``tol`` · F̄;
otherwise :class:`~simulate.packing.settle.NotConvergedError` (carrying the
unconverged packing). Rattlers — spheres with fewer than d + 1 = 4 contacts
with non-rattlers, iteratively — are identified in the result
(:func:`simulate.packing.result.find_rattlers`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from tqdm.auto import tqdm

from simulate.model.periodic import (
    PeriodicCell,
    contact_net_forces,
    normalised_aspect,
    pair_candidates,
    pair_contacts,
    virial_pressure,
)
from simulate.packing.compress_params import CompressionParams
from simulate.packing.fire import fire2
from simulate.packing.result import Packing, software_versions
from simulate.packing.settle import NotConvergedError
from simulate.spectrum.matrices import stiffness_matrix

Callback = Callable[[str, int, float], None]

def packing_fraction(radii: np.ndarray, side: float) -> float:
    """φ = Σ (4/3)πR_i³ / V, V = side³.

    Parameters
    ----------
    radii : ndarray
        Radii in m.
    side : float
        Cube root of the cell's volume in m (the side of a cubic cell).

    Returns
    -------
    float
        The packing fraction.
    """
    return float(np.sum(4.0 / 3.0 * np.pi * radii ** 3) / side ** 3)


def side_for_fraction(radii: np.ndarray, phi: float) -> float:
    """V^{1/3} (m) of the cell in which the spheres fill the fraction ``phi``."""
    return float((np.sum(4.0 / 3.0 * np.pi * radii ** 3) / phi) ** (1.0 / 3.0))


class _Kernel:
    """Net Hertz forces in the periodic cell through a Verlet list (plain float64).

    Parameters
    ----------
    radii : ndarray, shape (N,)
        Radii in m.
    e_star : float
        Contact modulus E* in Pa.
    cell : PeriodicCell
        The cell (fixed during the kernel's life).
    """

    def __init__(self, radii: np.ndarray, e_star: float, cell: PeriodicCell) -> None:
        self.radii = radii
        self.e_star = float(e_star)
        self.cell = cell
        self.lengths = cell.lengths
        self.skin = 0.2 * float(radii.min())
        self.builds = 0
        self._anchor: np.ndarray | None = None

    def _build(self, x: np.ndarray) -> None:
        r = self.radii
        i, j = pair_candidates(x, self.cell, 2.0 * float(r.max()) + self.skin)
        s = r[i] + r[j]
        d = self.cell.minimum_image(x[j] - x[i])
        keep = np.einsum("ij,ij->i", d, d) < (s + self.skin) ** 2
        self.i, self.j, self.s = i[keep], j[keep], s[keep]
        p, n = self.i.size, r.size
        self.a = sp.csr_matrix((np.concatenate([-np.ones(p), np.ones(p)]),
                                (np.concatenate([self.i, self.j]),
                                 np.concatenate([np.arange(p), np.arange(p)]))), shape=(n, p))
        rs = r[self.i] * r[self.j] / self.s
        self.c = (4.0 / 3.0) * self.e_star * np.sqrt(rs)
        self.k2 = 2.0 * self.e_star * np.sqrt(rs)
        self._anchor = x.copy()
        self.builds += 1

    def forces(self, x: np.ndarray) -> tuple[np.ndarray, float, bool]:
        """Net force (N, 3) in N at x (m), the mean contact force F̄ (N), whether rebuilt."""
        rebuilt = False
        if self._anchor is None:
            self._build(x)
            rebuilt = True
        else:
            moved = x - self._anchor
            if np.einsum("ij,ij->i", moved, moved).max() > (0.5 * self.skin) ** 2:
                self._build(x)
                rebuilt = True
        d = x[self.j] - x[self.i]
        d -= self.lengths * np.rint(d / self.lengths)
        r = np.sqrt(np.einsum("ij,ij->i", d, d))
        dl = np.maximum(self.s - r, 0.0)
        f = self.c * dl * np.sqrt(dl)
        touching = int(np.count_nonzero(dl))
        fbar = float(f.sum()) / touching if touching else 0.0
        d *= (f / r)[:, None]
        return self.a @ d, fbar, rebuilt

    def omega_max(self, x: np.ndarray, masses: np.ndarray) -> float:
        """Gershgorin bound (rad/s) on the largest frequency of M⁻¹K at x (m)."""
        d = self.cell.minimum_image(x[self.j] - x[self.i])
        dl = np.maximum(self.s - np.sqrt(np.einsum("ij,ij->i", d, d)), 0.0)
        k = self.k2 * np.sqrt(dl)
        ksum = np.bincount(np.concatenate([self.i, self.j]), weights=np.concatenate([k, k]),
                           minlength=masses.size)
        return float(np.sqrt(max(2.0 * float(np.max(ksum / masses)), 1e-300)))


def _residual(net: np.ndarray, fbar: float, f_floor: float) -> float:
    """max_i |F_net,i| / F̄; 0 when every net force is below ``f_floor`` (N): unjammed."""
    fmax = math.sqrt(float(np.einsum("ij,ij->i", net, net).max()))
    if fmax <= f_floor:
        return 0.0
    return fmax / fbar if fbar > 0 else math.inf


def fire_periodic(x: np.ndarray, masses: np.ndarray, kernel: _Kernel, tol: float,
                  f_floor: float, max_steps: int) -> tuple[np.ndarray, float, int, str]:
    """FIRE 2.0 minimisation of the Hertz energy at fixed cell (:func:`.fire.fire2`).

    Δt_MD = 0.2/ω_max (Gershgorin bound of M⁻¹K, recomputed at every neighbour
    rebuild); Δt_max = min(10 Δt_MD, 1.9/ω_max), Δt_min = 0.02 Δt_MD.

    Parameters
    ----------
    x : ndarray, shape (N, 3)
        Start centres in m.
    masses : ndarray, shape (N,)
        Masses in kg.
    kernel : _Kernel
        Forces in the cell.
    tol : float
        Stop when max_i |F_net,i| ≤ tol · F̄ (F̄ the mean contact force).
    f_floor : float
        Also stop when every |F_net,i| ≤ f_floor (N): the cell is unjammed.
    max_steps : int
        Step limit.

    Returns
    -------
    positions : ndarray
        Final centres in m.
    residual : float
        max_i |F_net,i| / F̄ (0 if unjammed).
    steps : int
        FIRE steps taken.
    stopped_by : str
        "tolerance", "unjammed", "step limit" or "no progress".
    """
    def forces(y: np.ndarray) -> tuple[np.ndarray, float, bool]:
        f, fbar, rebuilt = kernel.forces(y)
        return f, _residual(f, fbar, f_floor), rebuilt

    run = fire2(x, forces, lambda y: kernel.omega_max(y, masses), (1.0 / masses)[:, None],
                tol, max_steps, dt_first=True)
    stop = run.stopped_by
    if run.residual == 0.0 and stop == "tolerance":
        stop = "unjammed"
    return run.positions, run.residual, run.steps, stop


def newton_periodic(x: np.ndarray, radii: np.ndarray, cell: PeriodicCell, e_star: float,
                    tol: float, max_steps: int) -> tuple[np.ndarray, float, int, str]:
    """Newton on the full Hessian to max_i |F_net,i| ≤ tol · F̄, at fixed cell.

    (H + μ k̄ I) Δ = F with H = K (Eq. 21) + pre-stress, μ a Levenberg-Marquardt
    shift (raised ×100 on a failed step, lowered ×10 on a full one) that keeps
    the three translations and the rattlers regular; the mean displacement is
    removed; backtracking on the norm of the net forces.

    Parameters
    ----------
    x : ndarray, shape (N, 3)
        Start centres in m (near a minimum).
    radii : ndarray, shape (N,)
        Radii in m.
    cell : PeriodicCell
        The cell.
    e_star : float
        Contact modulus in Pa.
    tol : float
        Tolerance in units of the mean contact force.
    max_steps : int
        Iteration limit.

    Returns
    -------
    positions, residual, steps, message
        Final centres (m), max_i |F_net,i| / F̄, iterations and status.
    """
    n = radii.size
    x = np.array(x, dtype=float)
    c = pair_contacts(x, radii, cell, e_star)
    if len(c) == 0:
        return x, 0.0, 0, "no contacts"
    f = contact_net_forces(c, n)
    res = _residual(f, float(c.force.mean()), 0.0)
    lam = 1e-8
    step = 0
    message = "converged"
    while res > tol:
        if step >= max_steps:
            message = f"Newton step limit ({max_steps}) reached"
            break
        step += 1
        h = sp.csc_matrix(stiffness_matrix(c, n, full_hessian=True))
        diag = h.diagonal()
        kbar = float(diag[diag > 0].mean())
        norm0 = float(np.einsum("ij,ij->", f, f))
        accepted = False
        for _ in range(8):
            try:
                delta = spla.splu(h + sp.identity(3 * n, format="csc") * (lam * kbar)
                                  ).solve(f.ravel()).reshape(n, 3)
            except RuntimeError:
                lam *= 100.0
                continue
            delta -= delta.mean(axis=0)
            alpha = 1.0
            for _ in range(30):
                trial = x + alpha * delta
                ct = pair_contacts(trial, radii, cell, e_star)
                ft = contact_net_forces(ct, n)
                if float(np.einsum("ij,ij->", ft, ft)) < norm0:
                    accepted = True
                    break
                alpha *= 0.5
            if accepted:
                x, c, f = trial, ct, ft
                lam = max(lam * 0.1, 1e-14) if alpha == 1.0 else lam * 10.0
                break
            lam *= 100.0
        if not accepted:
            message = "Newton line search failed"
            break
        res = _residual(f, float(c.force.mean()), 0.0) if len(c) else 0.0
    return x, res, step, message


def _next_fraction(points: list[tuple[float, float]], target: float) -> float:
    """The next packing fraction from the secant of p^{2/3} against φ (Hertz: p ∝ Δφ^{3/2}).

    Parameters
    ----------
    points : list of (φ, p)
        Packing fraction and virial pressure (Pa) of the minimisations so far.
    target : float
        Target pressure in Pa.

    Returns
    -------
    float
        The packing fraction to try next (a step of at most 0.03; between the
        densest unjammed and the loosest over-compressed state tried so far).
    """
    yt = target ** (2.0 / 3.0)
    phi, p = points[-1]
    jammed = [(f, q ** (2.0 / 3.0)) for f, q in points if q > 0]
    unjammed = [f for f, q in points if q <= 0]
    if p > 0 and len(jammed) >= 2 and jammed[-1][0] != jammed[-2][0] \
            and jammed[-1][1] != jammed[-2][1]:
        (f1, y1), (f2, y2) = jammed[-2], jammed[-1]
        slope = (y2 - y1) / (f2 - f1)
        new = f2 + (yt - y2) / slope if slope > 0 else f2 - 0.01 * np.sign(y2 - yt)
    elif p > 0:
        phi_j = min(phi - 0.005, 0.64)  # a first guess of jamming for the first secant
        new = phi + (yt - p ** (2.0 / 3.0)) * (phi - phi_j) / p ** (2.0 / 3.0)
    else:
        new = phi + 0.01
    new = float(np.clip(new, phi - 0.03, phi + 0.03))
    lo = max(unjammed, default=-math.inf)
    above = [f for f, q in points if q > target]
    hi = min(above, default=math.inf)
    if new <= lo or new >= hi:
        a = lo if math.isfinite(lo) else new
        b = hi if math.isfinite(hi) else new
        new = 0.5 * (a + b)
    return new


def compress(params: CompressionParams, *, progress: bool = True,
             callback: Callback | None = None, raise_on_failure: bool = True) -> Packing:
    """Compress a random periodic packing to the target pressure (module docstring).

    Parameters
    ----------
    params : CompressionParams
        The system, the target pressure (Pa) and the tolerances.
    progress : bool, optional
        Show a tqdm bar (one tick per rescaling; φ, p and the residual as postfix).
    callback : callable, optional
        ``callback(stage, step, residual)`` after every minimisation.
    raise_on_failure : bool, optional
        Raise :class:`NotConvergedError` if a limit is reached first (default).

    Returns
    -------
    Packing
        ``packing.cell`` is the final cell; ``params.gravity`` is 0; the residual is
        in units of the mean contact force.

    Raises
    ------
    NotConvergedError
        If the pressure or the force tolerance is not reached within the limits.
    """
    t_start = time.perf_counter()
    rng = np.random.default_rng(params.seed)
    radii = params.radii()
    mat = params.material
    e_star = mat.plane_strain_modulus / 2.0
    masses = mat.density * 4.0 / 3.0 * np.pi * radii ** 3
    n = radii.size
    cell = PeriodicCell(side_for_fraction(radii, params.phi_start),
                        normalised_aspect(params.cell_aspect))
    cell.check_spheres(float(radii.max()))
    x = rng.uniform(0.0, cell.lengths, size=(n, 3))
    target = params.pressure
    f_floor = 1e-12 * target * (2.0 * float(radii.min())) ** 2
    points: list[tuple[float, float]] = []
    stages: list[dict] = []
    history: list[list] = []
    seconds: list[float] = []
    fire_total = 0
    res, p = math.inf, 0.0
    message = "compression limit reached"
    converged = False
    bar = tqdm(total=params.max_compressions, desc="compress", unit="step", leave=False,
               disable=not progress)
    try:
        for k in range(params.max_compressions):
            kernel = _Kernel(radii, e_star, cell)
            x, res, steps, stop = fire_periodic(x, masses, kernel, params.fire_tol, f_floor,
                                                params.fire_step_limit - fire_total)
            fire_total += steps
            contacts = pair_contacts(x, radii, cell, e_star)
            p = virial_pressure(contacts, cell)
            newton_steps, newton_msg = 0, ""
            if stop == "step limit":
                message = f"FIRE step limit ({params.fire_step_limit}) reached"
                stages.append(_stage(k, radii, cell, p, steps, stop, 0, "", res))
                break
            if p > 0 and abs(p / target - 1.0) <= 10.0 * params.pressure_rtol:
                x, res, newton_steps, newton_msg = newton_periodic(
                    x, radii, cell, e_star, params.tol, params.max_newton_steps)
                contacts = pair_contacts(x, radii, cell, e_star)
                p = virial_pressure(contacts, cell)
            stages.append(_stage(k, radii, cell, p, steps, stop, newton_steps, newton_msg, res))
            history.append(["compression", k, float(res)])
            seconds.append(time.perf_counter() - t_start)
            if callback is not None:
                callback("compression", k, float(res))
            phi = packing_fraction(radii, cell.side)
            bar.update(1)
            bar.set_postfix_str(f"phi {phi:.5f}, p {p:.3g} Pa, residual {res:.1e} F",
                                refresh=False)
            if abs(p / target - 1.0) <= params.pressure_rtol and res <= params.tol:
                converged, message = True, "converged"
                break
            points.append((phi, p))
            new = _next_fraction(points, target)
            scale = (phi / new) ** (1.0 / 3.0)
            x *= scale
            cell = PeriodicCell(cell.side * scale, cell.aspect)
            cell.check_spheres(float(radii.max()))
    finally:
        bar.close()
    contacts = pair_contacts(x, radii, cell, e_star)
    total = time.perf_counter() - t_start
    packing = Packing(
        params=params, positions=cell.wrap(x), positions_lo=np.zeros_like(x), radii=radii,
        masses=masses, contacts=contacts, converged=converged, residual=_finite(res),
        residual_float64=_finite(res), stages=stages, history=history,
        timing={"seconds": {"total": total}, "history_seconds": seconds},
        initial=(f"uniform random centres, seed {params.seed}, packing fraction"
                 f" {params.phi_start}"),
        software=software_versions(), message=message, cell=cell)
    if not converged and raise_on_failure:
        raise NotConvergedError(
            f"periodic packing did not converge: pressure {p:.4g} Pa (target {target:.4g},"
            f" rtol {params.pressure_rtol:g}), residual {res:.3g} mean contact forces"
            f" (tol {params.tol:g}): {message}", packing)
    return packing


def _stage(k: int, radii: np.ndarray, cell: PeriodicCell, p: float, fire_steps: int,
           stop: str, newton_steps: int, newton_msg: str, res: float) -> dict:
    return {"name": "compression", "step": k, "side_m": cell.side,
            "packing_fraction": packing_fraction(radii, cell.side), "pressure_pa": p,
            "fire_steps": fire_steps, "fire_stopped_by": stop, "newton_steps": newton_steps,
            "newton_message": newton_msg,
            "residual_mean_force": res if math.isfinite(res) else None}


def _finite(res: float) -> float:
    """The residual for the files (json has no infinity): capped at 1e300."""
    return float(min(res, 1e300))
