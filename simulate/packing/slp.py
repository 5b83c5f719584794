"""Hard-sphere relaxation by sequential linear programming, then Hertz overlaps from its forces.

An experimental start for the Newton stage of :func:`simulate.packing.settle.settle`
(``PackingParams(relaxation="slp")``; docs in benchmarks/README.md, "Settling
that scales"). The rearrangement of the bed (spheres rolling off saddles,
contacts opening and forming) is done on the *hard-sphere* problem, where no
contact stiffness limits the step, following the sequential linear programming
of Torquato & Jiao, Phys. Rev. E 82, 061302 (2010) (and Donev, Torquato,
Stillinger & Connelly, J. Comput. Phys. 197, 139 (2004)):

    minimise  Σ_i m_i g Δz_i
    subject to  n̂_ij · (Δx_j − Δx_i) ≥ −h_ij    every pair with a gap h_ij < h_cut,
                floor and walls   z_i + Δz_i ≥ R_i,  R_i ≤ x_i + Δx_i ≤ L_x − R_i,
                the box   |Δx_i|_∞ ≤ s,   Σ_i Δy_i = 0   (the free slide along the periodic y),

with n̂_ij the unit vector from i to j, h_ij = |r_ij| − R_i − R_j, and the cut
h_cut = 2√3 s, beyond which two spheres cannot meet within the box. The
linearised constraint is conservative (|r + Δr| ≥ n̂·(r + Δr) ≥ R_i + R_j), so the
exact update never creates an overlap beyond the LP's feasibility tolerance. The
energy is linear, so each step lowers it by exactly the LP's optimum; the box s
is halved when a step lowers the energy by less than a quarter of the previous
one (the tangent planes' curvature error, second order in s, is then what limits
the step) and the iteration stops when the decrease per step is below
``energy_tol`` · Σ m_i g R_i and the duals (below) balance every weight.

The LP only sees first-order motions, so it can stop on a saddle: a sphere balanced
on a floppy mode of the contact network, along which the energy falls at second
order through the pre-stress −(F/r)(I − n̂n̂) of Eq. 21's Hessian. Each relaxed bed
is therefore tested at its Hertz start (below) by the lowest eigenpairs of the
Hertz Hessian (shift-invert Lanczos); a negative mode is followed by a kick of
10⁻² R and the relaxation resumes, until the bed is stable.

At the end the LP's dual variables are the contact forces of the hard-sphere bed
(λ_c ≥ 0, in N; ``-ineqlin.marginals`` for pairs, the bound marginals for the
floor and the walls): Σ_c λ_c (±n̂_c) − m_i g ẑ = 0 per sphere is the KKT
stationarity of the LP (its residual is reported). The Hertz stage turns each
force into the overlap of Eq. 19, δ_c = (3 λ_c / (4 E* √R*))^{2/3}, and moves the
spheres so that the contacts of the network overlap by δ_c, the force-free pairs in
reach of an overlap held at contact (a sparse least-squares problem for the
displacements, normal equations and a sparse LU): a start near the Hertz equilibrium
with its contact network known, which the settler's Newton stage finishes (40
spheres: from 3 × 10⁻⁴ m g in 2 iterations; 314: a few near-mechanisms of the
network leave ~10³ m g on some spheres, about 20 iterations).

Measured against the default relaxation in benchmarks/README.md ("Settling that
scales", the SLP subsection): on par at N = 314, slower at N = 1000, where the
saddle cycles do not end (the LP's vertex solutions keep placing spheres on saddles).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from types import SimpleNamespace

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.optimize import linprog
from scipy.spatial import cKDTree
from tqdm.auto import tqdm

from simulate.packing.forces import Grains, NeighbourList, hessian, precise_contacts

#: first and largest box half-width s, in mean radii
SLP_STEP = 0.25
#: smallest box half-width (mean radii) before the iteration stops
SLP_MIN_STEP = 1e-9
#: ε of the free-motion cost ε Σ|Δx| (mean weights; 0: none) used by :func:`slp_stage`
SLP_PENALTY = 0.0
#: the LP duals must balance every weight to this (in m_i g) before the iteration stops
BALANCE_TOL = 1e-6
#: HiGHS tolerances (variables in mean radii, objective in mean weights × mean radius)
HIGHS_OPTIONS = {"primal_feasibility_tolerance": 1e-10, "dual_feasibility_tolerance": 1e-10}


@dataclass
class HardSphereResult:
    """The hard-sphere bed at the end of the SLP iteration and its LP contact forces.

    Attributes
    ----------
    positions : ndarray, shape (N, 3)
        Centres in m (no overlap beyond the LP's feasibility tolerance).
    pair_i, pair_j : ndarray of int
        Pair contacts (λ > 0); the normal points from i to j's image.
    pair_shift : ndarray
        y offset (m, a multiple of L_y) of j's image.
    pair_force : ndarray
        λ_c in N (≥ 0).
    wall_sphere : ndarray of int
        Sphere of each floor/wall contact.
    wall_normal : ndarray, shape (k, 3)
        Unit normal from the sphere towards the wall (floor: −ẑ).
    wall_force : ndarray
        λ in N (≥ 0).
    iterations : int
        LP solves.
    energy_drop : float
        Σ m_i g (z_i,start − z_i,end) in J.
    imbalance : float
        max_i |Σ_c λ_c (±n̂_c) − m_i g ẑ| / (m_i g) of the last LP's duals.
    max_overlap : float
        Largest overlap of the final positions in m (≤ 0 means none).
    message : str
        Why the iteration stopped.
    history : list of dict
        Per LP: step s (m), energy decrease (J), constraints, seconds.
    """

    positions: np.ndarray
    pair_i: np.ndarray
    pair_j: np.ndarray
    pair_shift: np.ndarray
    pair_force: np.ndarray
    wall_sphere: np.ndarray
    wall_normal: np.ndarray
    wall_force: np.ndarray
    iterations: int
    energy_drop: float
    imbalance: float
    max_overlap: float
    message: str
    history: list = field(default_factory=list)

    def net_forces(self, grains: Grains) -> np.ndarray:
        """Σ of the LP contact forces and the weight on every sphere, (N, 3) in N."""
        return _net(grains, self.positions, self.pair_i, self.pair_j, self.pair_shift,
                    self.pair_force,
                    self.wall_sphere, self.wall_normal, self.wall_force)


def _separation(pos: np.ndarray, i: np.ndarray, j: np.ndarray, shift: np.ndarray) -> np.ndarray:
    """r_j − r_i + shift ŷ (m): the pair's vector to the periodic image of j it meets."""
    d = pos[j] - pos[i]
    d[:, 1] += shift
    return d


def _net(grains: Grains, pos, pi, pj, ps, pf, wi, wn, wf) -> np.ndarray:
    n = grains.n
    d = _separation(pos, pi, pj, ps)
    nrm = d / np.sqrt(np.einsum("ij,ij->i", d, d))[:, None] if pi.size else np.zeros((0, 3))
    out = np.zeros((n, 3))
    for c in range(3):
        out[:, c] = (np.bincount(pi, weights=-pf * nrm[:, c], minlength=n)
                     + np.bincount(pj, weights=pf * nrm[:, c], minlength=n)
                     + np.bincount(wi, weights=-wf * wn[:, c], minlength=n))
    out[:, 2] -= grains.weights
    return out


def near_pairs(pos: np.ndarray, grains: Grains, reach: float) -> tuple[np.ndarray, ...]:
    """Pairs with a gap h_ij = |r_ij| − R_i − R_j < ``reach`` (m), periodic along y.

    In a periodic length below 2 (2 R_max + reach) a pair can come within reach
    through two images; both are listed then.

    Returns
    -------
    i, j : ndarray of int
    shift : ndarray
        The y offset (m, a multiple of L_y) of j's image.
    normal : ndarray, shape (k, 3)
        Unit vectors from i to j's image.
    gap : ndarray
        h_ij in m.
    """
    pts = np.array(pos, dtype=float)
    ly = grains.length
    pts[:, 1] = np.mod(pts[:, 1], ly)
    pts[:, 1][pts[:, 1] >= ly] = 0.0
    pts[:, 0] -= pts[:, 0].min()
    pts[:, 2] -= pts[:, 2].min()
    tree = cKDTree(pts, boxsize=[np.inf, ly, np.inf])
    cut = 2.0 * float(grains.radii.max()) + reach
    pairs = tree.query_pairs(cut, output_type="ndarray")
    if pairs.size == 0:
        e = np.zeros(0, dtype=np.intp)
        return e, e, np.zeros(0), np.zeros((0, 3)), np.zeros(0)
    i, j = pairs[:, 0].astype(np.intp), pairs[:, 1].astype(np.intp)
    dy = pos[j, 1] - pos[i, 1]
    shift = -ly * np.rint(dy / ly)
    if ly < 2.0 * cut:  # the second-nearest image may be within reach too
        second = shift - np.where(dy + shift > 0, ly, -ly)
        i, j = np.concatenate([i, i]), np.concatenate([j, j])
        shift = np.concatenate([shift, second])
    d = _separation(pos, i, j, shift)
    r = np.sqrt(np.einsum("ij,ij->i", d, d))
    gap = r - grains.radii[i] - grains.radii[j]
    keep = gap < reach
    return i[keep], j[keep], shift[keep], d[keep] / r[keep, None], gap[keep]


def max_overlap(pos: np.ndarray, grains: Grains) -> float:
    """Largest overlap (pairs, floor, walls) in m; ≤ 0 when no two bodies overlap."""
    gap = near_pairs(pos, grains, 0.0)[-1]
    r = grains.radii
    walls = np.concatenate([r - pos[:, 2], r - pos[:, 0], r - (grains.width - pos[:, 0])])
    return float(max(-gap.min() if gap.size else -np.inf, walls.max()))


def _lp(pos: np.ndarray, grains: Grains, s: float, unit: float, m_unit: float,
        penalty: float = 0.0):
    """One linear program at ``pos`` with box half-width ``s`` (m); (result, pairs, bounds).

    ``penalty`` > 0 adds ε Σ|Δx| (ε in mean weights; split variables)."""
    n = grains.n
    r = grains.radii
    i, j, shift, nrm, gap = near_pairs(pos, grains, 2.0 * math.sqrt(3.0) * s * 1.001)
    k = i.size
    rows = np.repeat(np.arange(k), 6)
    cols = np.concatenate([3 * i[:, None] + np.arange(3), 3 * j[:, None] + np.arange(3)],
                          axis=1).ravel()
    # −n·(u_j − u_i) ≤ h: +n on i's columns, −n on j's
    vals = np.concatenate([nrm, -nrm], axis=1).ravel()
    a_ub = sp.csr_matrix((vals, (rows, cols)), shape=(k, 3 * n))
    b_ub = gap / unit  # an overlap (h < 0) must open: the start may overlap slightly
    su = s / unit
    lo = np.full((n, 3), -su)
    hi = np.full((n, 3), su)
    lo[:, 0] = np.maximum(lo[:, 0], (r - pos[:, 0]) / unit)
    hi[:, 0] = np.minimum(hi[:, 0], (grains.width - r - pos[:, 0]) / unit)
    lo[:, 2] = np.maximum(lo[:, 2], (r - pos[:, 2]) / unit)
    c = np.zeros((n, 3))
    c[:, 2] = grains.masses / m_unit
    a_eq = sp.csr_matrix((np.ones(n), (np.zeros(n, dtype=np.intp), 3 * np.arange(n) + 1)),
                         shape=(1, 3 * n))
    if penalty <= 0:
        res = linprog(c.ravel(), A_ub=a_ub, b_ub=b_ub, A_eq=a_eq, b_eq=[0.0],
                      bounds=np.column_stack([lo.ravel(), hi.ravel()]), method="highs-ipm",
                      options=HIGHS_OPTIONS)
        return res, (i, j, shift, nrm, gap), (lo, hi)
    # u = p − q with p, q ≥ 0 and the cost ε Σ (p + q) = ε |u|₁: of the motions that gain the
    # same energy the LP takes the shortest, so free (floppy) motions stay zero
    lo_f, hi_f = lo.ravel(), hi.ravel()
    bounds = np.column_stack([np.concatenate([np.maximum(lo_f, 0.0), np.maximum(-hi_f, 0.0)]),
                              np.concatenate([np.maximum(hi_f, 0.0), np.maximum(-lo_f, 0.0)])])
    cf = c.ravel()
    res = linprog(np.concatenate([cf + penalty, -cf + penalty]), A_ub=sp.hstack([a_ub, -a_ub]),
                  b_ub=b_ub, A_eq=sp.hstack([a_eq, -a_eq]), b_eq=[0.0], bounds=bounds,
                  method="highs-ipm", options=HIGHS_OPTIONS)
    if res.status != 0:
        return res, (i, j, shift, nrm, gap), (lo, hi)
    m = 3 * n
    lp_, lq = np.asarray(res.lower.marginals[:m]), np.asarray(res.lower.marginals[m:])
    up, uq = np.asarray(res.upper.marginals[:m]), np.asarray(res.upper.marginals[m:])
    out = SimpleNamespace(
        status=res.status, message=res.message, x=res.x[:m] - res.x[m:], ineqlin=res.ineqlin,
        # the marginal of u's bound is that of the split variable that carries it
        lower=SimpleNamespace(marginals=np.where(lo_f > 0, lp_, -uq)),
        upper=SimpleNamespace(marginals=np.where(hi_f >= 0, up, -lq)))
    return out, (i, j, shift, nrm, gap), (lo, hi)


def relax_hard_spheres(pos: np.ndarray, grains: Grains, *, energy_tol: float = 1e-13,
                       max_iterations: int = 2000, step: float = SLP_STEP,
                       penalty: float = 0.0, progress: bool = False,
                       callback=None) -> HardSphereResult:
    """Sequential linear programming of the hard-sphere bed under gravity (module docstring).

    Parameters
    ----------
    pos : ndarray, shape (N, 3)
        Start centres in m, without overlaps (e.g. a ballistic deposition or an
        insertion gas).
    grains : Grains
        The spheres and the container.
    energy_tol : float, optional
        Stop when one LP lowers the energy by less than this times Σ m_i g R_i (and by
        no less than 0: a step that opens overlaps may raise it) and its duals balance
        every weight to :data:`BALANCE_TOL`.
    max_iterations : int, optional
        Limit on LP solves.
    step : float, optional
        First (and largest) box half-width s in mean radii.
    penalty : float, optional
        ε of a cost ε Σ_i |Δx_i|₁ (ε in mean weights m̄g, > 0 switches it on): of the
        steps that gain the same energy the LP then takes the shortest, so motions
        that gain nothing (floppy spheres) are zero instead of anywhere in the box.
    progress : bool, optional
        tqdm bar of the LP solves.
    callback : callable, optional
        ``callback(iteration, imbalance)`` after every LP (imbalance: max_i of the duals'
        force residual in m_i g).

    Returns
    -------
    HardSphereResult

    Raises
    ------
    RuntimeError
        If HiGHS fails on an LP (infeasible start: overlapping spheres).
    """
    x = np.array(pos, dtype=float)
    n = grains.n
    unit = float(grains.radii.mean())
    m_unit = float(grains.masses.mean())
    w = grains.weights
    e_unit = float(np.sum(w * grains.radii))
    s = step * unit
    s_max = s
    prev = math.inf
    history = []
    message = "iteration limit"
    e0 = float(np.sum(w * x[:, 2]))
    bar = tqdm(total=max_iterations, desc="SLP", unit="LP", disable=not progress, leave=False)
    imb = math.nan
    it = 0
    try:
        while it < max_iterations:
            t0 = time.perf_counter()
            res, pairs, (lo, hi) = _lp(x, grains, s, unit, m_unit, penalty)
            it += 1
            if res.status != 0:
                raise RuntimeError(f"SLP: HiGHS failed at iteration {it}: {res.message}")
            u = res.x.reshape(n, 3) * unit
            drop = -float(np.sum(w * u[:, 2]))
            x = x + u
            forces = _duals(res, pairs, lo, hi, x, grains, unit, m_unit)
            imb = float(np.max(np.linalg.norm(_net(grains, x, *forces), axis=1) / w))
            history.append({"step_m": s, "energy_drop_J": drop, "constraints": int(pairs[0].size),
                            "max_move_m": float(np.abs(u).max()), "imbalance": imb,
                            "seconds": time.perf_counter() - t0})
            bar.update(1)
            bar.set_postfix_str(f"s {s / unit:.1e} R, dE {drop / e_unit:.1e}, imb {imb:.1e}",
                                refresh=False)
            if callback is not None:
                callback(it, imb)
            if 0.0 <= drop < energy_tol * e_unit and imb < BALANCE_TOL:
                message = "converged (energy decrease below tolerance, duals balanced)"
                break
            if 0.0 <= drop < 0.25 * prev:
                s *= 0.5
            elif drop > 0.75 * prev:
                s = min(2.0 * s, s_max)
            prev = drop
            if s < SLP_MIN_STEP * unit:
                message = "step below its minimum"
                break
    finally:
        bar.close()
    pi, pj, ps, pf, wi, wn, wf = forces
    return HardSphereResult(positions=x, pair_i=pi, pair_j=pj, pair_shift=ps, pair_force=pf,
                            wall_sphere=wi,
                            wall_normal=wn, wall_force=wf, iterations=it,
                            energy_drop=e0 - float(np.sum(w * x[:, 2])), imbalance=imb,
                            max_overlap=max_overlap(x, grains), message=message,
                            history=history)


def _duals(res, pairs, lo, hi, x, grains: Grains, unit: float, m_unit: float):
    """Contact forces (N) from the LP's marginals: pairs, then floor/walls at their bounds."""
    i, j, shift = pairs[:3]
    f_unit = m_unit * grains.gravity
    lam = -np.asarray(res.ineqlin.marginals) * f_unit
    on = lam > 0
    pi, pj, ps, pf = i[on], j[on], shift[on], lam[on]
    n = grains.n
    lower = np.asarray(res.lower.marginals).reshape(n, 3) * f_unit
    upper = -np.asarray(res.upper.marginals).reshape(n, 3) * f_unit
    su = float(hi[:, 1].max())  # the box half-width (y has no wall)
    # a bound is the floor's or a wall's where it is tighter than the box
    f_floor = np.where(lo[:, 2] > -su, lower[:, 2], 0.0)
    f_lo = np.where(lo[:, 0] > -su, lower[:, 0], 0.0)
    f_hi = np.where(hi[:, 0] < su, upper[:, 0], 0.0)
    parts = [(f_floor, (0.0, 0.0, -1.0)), (f_lo, (-1.0, 0.0, 0.0)), (f_hi, (1.0, 0.0, 0.0))]
    wi = np.concatenate([np.flatnonzero(f > 0) for f, _ in parts]).astype(np.intp)
    wf = np.concatenate([f[f > 0] for f, _ in parts])
    wn = np.concatenate([np.tile(v, (np.count_nonzero(f > 0), 1)) for f, v in parts])
    return pi, pj, ps, pf, wi, wn, wf


def hertz_start(hs: HardSphereResult, grains: Grains) -> tuple[np.ndarray, dict]:
    """Positions whose contacts overlap by the Hertz overlaps of the hard-sphere forces.

    δ_c = (3 λ_c / (4 E* √R*))^{2/3} (Eq. 19 inverted; E* and R* of the pair or of
    the wall). The displacements v (m) solve in the least-squares sense

        n̂_c · (v_j − v_i) = −(δ_c + h_c)   (pairs),   ±v_{x,z} = −(δ_c + h_c)   (walls),

    with h_c the contact's gap at the hard-sphere positions (≈ 0), through the
    normal equations (AᵀA + ε I) v = Aᵀb (ε = 1e-12 of the mean diagonal: the
    directions no contact constrains, such as the slide along y, stay put) and a
    sparse LU.

    Parameters
    ----------
    hs : HardSphereResult
        The relaxed hard-sphere bed and its forces.
    grains : Grains
        The spheres (moduli in Pa).

    Returns
    -------
    positions : ndarray, shape (N, 3)
        Centres in m.
    info : dict
        Contacts used, largest and median target overlap (m), the least-squares
        residual (m).
    """
    n = grains.n
    r = grains.radii
    x = hs.positions
    # every pair within reach of a Hertz overlap: the force-free ones are held at contact
    # (a target overlap 0), else a near-mechanism of the network would carry its spheres
    # through their force-free neighbours
    delta_max = float((0.75 * max(hs.pair_force.max(initial=0.0), hs.wall_force.max(initial=0.0))
                       / (min(grains.e_pair, grains.e_wall) * math.sqrt(0.5 * r.min())))
                      ** (2.0 / 3.0))
    pi, pj, ps, _, _ = near_pairs(x, grains, 2.0 * delta_max)
    force = dict(zip(zip(hs.pair_i.tolist(), hs.pair_j.tolist(), hs.pair_shift.tolist(),
                         strict=True), hs.pair_force.tolist(), strict=True))
    pf = np.array([force.get(k, 0.0)
                   for k in zip(pi.tolist(), pj.tolist(), ps.tolist(), strict=True)])
    d = _separation(x, pi, pj, ps)
    dist = np.sqrt(np.einsum("ij,ij->i", d, d))
    nrm = d / dist[:, None] if pi.size else np.zeros((0, 3))
    rs = r[pi] * r[pj] / (r[pi] + r[pj])
    delta_p = (0.75 * pf / (grains.e_pair * np.sqrt(rs))) ** (2.0 / 3.0)
    gap_p = dist - r[pi] - r[pj]
    wi, wn, wf = hs.wall_sphere, hs.wall_normal, hs.wall_force
    delta_w = (0.75 * wf / (grains.e_wall * np.sqrt(r[wi]))) ** (2.0 / 3.0)
    axis = np.where(wn[:, 2] != 0, 2, 0) if wi.size else np.zeros(0, dtype=np.intp)
    hi_wall = (wn[:, 0] > 0) if wi.size else np.zeros(0, dtype=bool)
    pos_w = x[wi, axis] if wi.size else np.zeros(0)
    gap_w = np.where(hi_wall, grains.width - r[wi] - pos_w, pos_w - r[wi])
    kp, kw = pi.size, wi.size
    rows = np.concatenate([np.repeat(np.arange(kp), 6), kp + np.arange(kw)])
    cols = np.concatenate([
        np.concatenate([3 * pi[:, None] + np.arange(3), 3 * pj[:, None] + np.arange(3)],
                       axis=1).ravel(), 3 * wi + axis])
    # wall rows: the overlap grows with −v along the wall's normal: −n̂_w · v = δ + h
    vals = np.concatenate([np.concatenate([-nrm, nrm], axis=1).ravel(),
                           -np.where(hi_wall, 1.0, -1.0) * 1.0])
    a = sp.csr_matrix((vals, (rows, cols)), shape=(kp + kw, 3 * n))
    b = np.concatenate([-(delta_p + gap_p), -(delta_w + gap_w)])
    ata = (a.T @ a).tocsc()
    diag = ata.diagonal()
    eps = 1e-12 * float(diag[diag > 0].mean()) if np.any(diag > 0) else 1.0
    lu = spla.splu(ata + eps * sp.identity(3 * n, format="csc"))
    v = lu.solve(a.T @ b)
    misfit = float(np.abs(a @ v - b).max()) if b.size else 0.0
    info = {"contacts": int(kp + kw), "max_overlap_m": float(max(delta_p.max(initial=0.0),
                                                                   delta_w.max(initial=0.0))),
            "median_overlap_m": float(np.median(np.concatenate([delta_p, delta_w])))
            if b.size else 0.0, "misfit_m": misfit}
    return x + v.reshape(n, 3), info


def unstable_modes(pos: np.ndarray, grains: Grains, k: int = 6) -> tuple[np.ndarray, np.ndarray]:
    """The Hertz Hessian's negative-curvature modes at ``pos`` (a bed near its equilibrium).

    The hard-sphere iteration stops where no first-order motion lowers the energy;
    along a floppy mode of the contact network (one that keeps every contact to
    first order) the energy can still fall at second order, through the pre-stress
    term −(F/r)(I − n̂n̂) of the Hessian (e.g. a sphere balanced on a saddle): such a
    bed is a saddle point. Its Hertz Hessian H (:func:`simulate.packing.forces.hessian`)
    then has eigenvalues below zero; the ``k`` lowest are found by shift-invert
    Lanczos (``eigsh``, shift −m̄g/R̄).

    Parameters
    ----------
    pos : ndarray, shape (N, 3)
        Centres in m (with Hertz overlaps).
    grains : Grains
        The spheres.
    k : int, optional
        Eigenpairs computed.

    Returns
    -------
    values : ndarray
        Negative eigenvalues below −10⁻³ m̄g/R̄, in N/m.
    vectors : ndarray, shape (3N, m)
        Their unit eigenvectors.
    """
    n = grains.n
    nl = NeighbourList(grains, skin=0.1 * float(grains.radii.min()))
    nl.build(pos)
    state = precise_contacts(pos, np.zeros_like(pos), grains, nl)
    h = hessian(state, n, prestress=True).tocsc()
    scale = float(grains.weights.mean() / grains.radii.mean())
    k = min(k, 3 * n - 2)
    v0 = np.random.default_rng(0).standard_normal(3 * n)  # ARPACK's own start is random
    vals, vecs = spla.eigsh(h, k=k, sigma=-scale, which="LM", v0=v0)
    neg = vals < -1e-3 * scale
    return vals[neg], vecs[:, neg]


def saddle_kick(vecs: np.ndarray, grains: Grains, size: float) -> np.ndarray:
    """The displacement that leaves a saddle along its unstable modes.

    Each mode (most are one sphere on a saddle) is taken with the sign that lowers
    the weights' energy, the modes are summed and the sum is scaled so that no
    sphere moves by more than ``size``.

    Parameters
    ----------
    vecs : ndarray, shape (3N, m)
        Unit eigenvectors of the negative-curvature modes (:func:`unstable_modes`).
    grains : Grains
        The spheres.
    size : float
        Largest sphere displacement in m.

    Returns
    -------
    ndarray, shape (N, 3)
        Displacements in m.
    """
    signs = np.where(grains.masses @ vecs.reshape(grains.n, 3, -1)[:, 2, :] > 0, -1.0, 1.0)
    v = (vecs * signs).sum(axis=1).reshape(-1, 3)
    return v * (size / float(np.sqrt(np.einsum("ij,ij->i", v, v)).max()))


def slp_stage(pos: np.ndarray, grains: Grains, monitor, log, max_cycles: int = 30,
              kick: float = 1e-2) -> np.ndarray:
    """The settler's SLP stage: hard-sphere relaxation, then the Hertz start for Newton.

    Cycles of: :func:`relax_hard_spheres`; :func:`hertz_start`; the stability test of
    :func:`unstable_modes`. A saddle is left along its negative modes (every sphere
    moved by at most ``kick`` mean radii, the sign that lowers the weight's energy)
    and the hard-sphere relaxation resumes; a stable bed ends the stage.

    Parameters
    ----------
    pos : ndarray, shape (N, 3)
        Start centres in m (the placement).
    grains : Grains
        The spheres.
    monitor : simulate.packing.settle._Monitor
        Progress and residual history (``open``/``record``; the residual recorded
        per LP is the duals' force imbalance, in m_i g).
    log : simulate.packing.settle.StageLog
        Filled in (steps = LP solves).
    max_cycles : int, optional
        Limit on relaxation cycles (the stage then hands on its last Hertz start).
    kick : float, optional
        Largest sphere displacement along an unstable mode, in mean radii.

    Returns
    -------
    ndarray, shape (N, 3)
        Centres in m with the Hertz overlaps of the LP forces.

    Raises
    ------
    RuntimeError
        If an LP of the first cycle fails (in a later cycle the last Hertz start is
        handed on, and the cycle's record says why).
    """
    monitor.open("SLP", 10.0, 1e-8)
    x = np.array(pos, dtype=float)
    lps = 0
    cycles = []
    unit = float(grains.radii.mean())
    for _ in range(max_cycles):
        def record(it: int, imb: float, done: int = lps) -> None:
            monitor.record("SLP", done + it, imb)

        try:
            hs = relax_hard_spheres(x, grains, callback=record, penalty=SLP_PENALTY)
        except RuntimeError as exc:
            if not cycles:
                raise
            # HiGHS failed on a kicked bed (seen once, from a near-rest bed with Hertz
            # overlaps): the last Hertz start goes on to Newton, FIRE after a failed attempt
            cycles.append({"lps": None, "message": f"{exc}; the last Hertz start handed on"})
            break
        lps += hs.iterations
        xh, info = hertz_start(hs, grains)
        vals, vecs = unstable_modes(xh, grains, k=8 + grains.n // 100)
        cycles.append({"lps": hs.iterations, "message": hs.message, "imbalance": hs.imbalance,
                       "max_overlap_m": hs.max_overlap, "unstable_eigenvalues_N_per_m":
                       vals.tolist(), "hertz_start": info})
        if vals.size == 0:
            break
        x = hs.positions + saddle_kick(vecs, grains, kick * unit)
    log.steps = lps
    log.residual_start = monitor.history[0][2] if monitor.history else math.nan
    log.residual_end = hs.imbalance
    log.extra = {"message": cycles[-1]["message"], "cycles": cycles,
                 "stable": bool(vals.size == 0 and cycles[-1]["lps"] is not None)}
    return xh
