"""Preconditioned energy minimisation of a packing: the trials of ``bench_precon.py`` (issue 16).

A negative result (benchmarks/README.md, "Preconditioned relaxation"): not wired into
:mod:`simulate.packing.settle`; kept here so the measurement can be repeated.

The energy is the paper's Eqs. 19-21 for the packing, U = Σ_c (8/15) E* √R* δ_c^{5/2}
+ Σ_i m_i g z_i (pairs and sphere-wall contacts, :mod:`simulate.packing.forces`), its
gradient minus the net forces. Preconditioners P (:class:`Preconditioner`, ``kind``):

* ``"exp"`` — the connectivity preconditioner of Packwood, Kermode, Mones, Bernstein,
  Woolley, Gould, Ortner & Csányi, *A universal preconditioner for simulating condensed
  phase materials*, J. Chem. Phys. 144, 164109 (2016): a graph Laplacian over every
  neighbour pair closer than r_cut (touching or not, so contacts about to form are in it),
  P = μ (L + c_stab I), L_ij = −exp(−A (r_ij/r_nn − 1)), L_ii = −Σ_j L_ij, r_nn = R_i + R_j;
  one scalar N × N matrix per Cartesian component: the floor adds the weight of its
  mirror image (distance 2 z_i) to the z matrix, the side walls x = 0, L_x theirs to the
  x matrix (a frictionless wall holds only its normal component); μ per component is the
  Rayleigh quotient of the stiffness K (Eq. 21) over that of L for one long-wavelength
  displacement (where Packwood et al. fit μ by a finite difference);
* ``"contact"`` — the scalar Laplacian with the contact stiffnesses k_c as weights on
  touching pairs and walls (plus ``near`` k̄ × the Exp weight on every pair in the graph);
* ``"stiffness"`` — K + c_stab k̄ I (3N × 3N, k̄ the mean diagonal of K);
* ``"stiffness+exp"`` — K + c_stab k̄ (L/ℓ̄ ⊗ I₃ + ``near`` I), ℓ̄ the mean diagonal of L.

Each is factorised (sparse LU, or ILU with ``drop_tol``) when built and rebuilt only
after a sphere moved ``rebuild_move`` (or every ``rebuild_every`` calls).

Minimisers: :func:`precon_lbfgs`, L-BFGS (Nocedal & Wright, *Numerical Optimization*,
2nd ed., Algorithm 7.4) with P⁻¹ as the initial inverse Hessian, a per-sphere cap on the
step and a backtracking Armijo line search on U (below the float64 resolution of U, on
the trapezoid estimate −½(F₀ + F₁)·Δx); :func:`precon_fire`, FIRE 2.0 (Guénolé et al.,
Comput. Mater. Sci. 175, 109584 (2020)) with P in place of the mass matrix.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.spatial import cKDTree

from simulate.packing.fire import FIRE2
from simulate.packing.forces import ContactState, Grains, NeighbourList, fast_contacts, hessian

#: Packwood et al. (2016) defaults of the Exp preconditioner: A, r_cut / r_nn, c_stab
EXP_A = 3.0
EXP_CUTOFF = 2.0
EXP_C_STAB = 0.1


def _periodic_pairs(pos: np.ndarray, grains: Grains, cut: float) -> tuple[np.ndarray, ...]:
    """Pairs (i < j) with centre distance < ``cut`` (m), periodic in y; (i, j, r in m)."""
    pts = np.array(pos, dtype=float)
    pts[:, 1] = np.mod(pts[:, 1], grains.length)
    pts[:, 1][pts[:, 1] >= grains.length] = 0.0
    pts[:, 0] -= pts[:, 0].min()
    pts[:, 2] -= pts[:, 2].min()
    tree = cKDTree(pts, boxsize=[np.inf, grains.length, np.inf])
    pairs = tree.query_pairs(cut, output_type="ndarray")
    if pairs.size == 0:
        e = np.zeros(0, dtype=np.intp)
        return e, e, np.zeros(0)
    i = np.minimum(pairs[:, 0], pairs[:, 1])
    j = np.maximum(pairs[:, 0], pairs[:, 1])
    d = pos[j] - pos[i]
    d[:, 1] -= grains.length * np.rint(d[:, 1] / grains.length)
    return i, j, np.sqrt(np.einsum("ij,ij->i", d, d))


def exp_laplacians(pos: np.ndarray, grains: Grains, a: float = EXP_A,
                   cutoff: float = EXP_CUTOFF, state: ContactState | None = None,
                   near: float = 0.0) -> list[sp.csr_matrix]:
    """The three scalar Exp Laplacians (x, y, z) of Packwood et al. (2016), dimensionless.

    Parameters
    ----------
    pos : ndarray, shape (N, 3)
        Sphere centres in m.
    grains : Grains
        The spheres and the container.
    a : float, optional
        Decay A of the weights exp(−A (r/r_nn − 1)).
    cutoff : float, optional
        Pairs with r < cutoff · r_nn are in the graph (r_nn = R_i + R_j).

    Returns
    -------
    list of scipy.sparse.csr_matrix, shape (N, N)
        L_x, L_y, L_z: the pair Laplacian plus, on the diagonal, the mirror-image
        weight of the side walls (x) or of the floor (z).
    """
    n = grains.n
    radii = grains.radii
    i, j, r = _periodic_pairs(pos, grains, cutoff * 2.0 * float(radii.max()))
    rnn = radii[i] + radii[j]
    keep = r < cutoff * rnn
    i, j, r, rnn = i[keep], j[keep], r[keep], rnn[keep]
    w = np.exp(-a * (r / rnn - 1.0))
    if state is not None:  # contact stiffness on touching pairs, near * kbar * Exp on the rest
        kbar = float(state.pk.mean()) if state.pk.size else 1.0
        w = near * kbar * w
        key = i.astype(np.int64) * n + j
        ckey = state.pi.astype(np.int64) * n + state.pj
        order = np.argsort(key)
        key_s = key[order]
        loc = np.searchsorted(key_s, ckey)
        loc = np.minimum(loc, key_s.size - 1)
        found = key_s[loc] == ckey
        w[order[loc[found]]] += state.pk[found]
    off = sp.csr_matrix((np.concatenate([-w, -w]), (np.concatenate([i, j]),
                                                      np.concatenate([j, i]))), shape=(n, n))
    deg = np.bincount(np.concatenate([i, j]), weights=np.concatenate([w, w]), minlength=n)

    def image(dist: np.ndarray) -> np.ndarray:
        # a wall at distance d acts as a fixed neighbour at 2 d
        return np.where(2.0 * dist < cutoff * 2.0 * radii,
                        np.exp(-a * (dist / radii - 1.0)), 0.0)

    wall_x = image(pos[:, 0]) + image(grains.width - pos[:, 0])
    floor = image(pos[:, 2])
    if state is not None:
        wall_x = near * kbar * wall_x
        floor = near * kbar * floor
        side = np.abs(state.wn[:, 0]) > 0.5
        wall_x += np.bincount(state.wi[side], weights=state.wk[side], minlength=n)
        floor += np.bincount(state.wi[~side], weights=state.wk[~side], minlength=n)
    return [(off + sp.diags(deg + extra)).tocsr() for extra in (wall_x, np.zeros(n), floor)]


def laplacian_bruteforce(pos: np.ndarray, grains: Grains, a: float = EXP_A,
                         cutoff: float = EXP_CUTOFF) -> np.ndarray:
    """Dense (3, N, N) Exp Laplacians by a double loop over all pairs (reference for tests)."""
    n = grains.n
    out = np.zeros((3, n, n))
    for p in range(n):
        for q in range(p + 1, n):
            d = pos[q] - pos[p]
            d[1] -= grains.length * round(d[1] / grains.length)
            r = math.sqrt(float(d @ d))
            rnn = grains.radii[p] + grains.radii[q]
            if r < cutoff * rnn:
                w = math.exp(-a * (r / rnn - 1.0))
                out[:, p, q] -= w
                out[:, q, p] -= w
                out[:, p, p] += w
                out[:, q, q] += w
    for p in range(n):
        rad = grains.radii[p]
        for comp, dist in ((0, pos[p, 0]), (0, grains.width - pos[p, 0]), (2, pos[p, 2])):
            if 2.0 * dist < cutoff * 2.0 * rad:
                out[comp, p, p] += math.exp(-a * (dist / rad - 1.0))
    return out


def _long_wave(pos: np.ndarray, comp: int, grains: Grains) -> np.ndarray:
    """A smooth whole-bed displacement pattern of component ``comp`` (dimensionless)."""
    x = pos[:, 0] / grains.width
    z = (pos[:, 2] - pos[:, 2].min()) / max(float(np.ptp(pos[:, 2])), 1e-300)
    if comp == 0:
        return np.sin(np.pi * x) * (0.5 + z)
    if comp == 1:
        return np.sin(np.pi * x) * (0.5 + z)
    return np.sin(0.5 * np.pi * z) * (1.0 + 0.5 * np.sin(np.pi * x))


def _interleave(n: int) -> np.ndarray:
    """Permutation from component-blocked (x0..xN, y0.., z0..) to interleaved (x0, y0, z0, ...)."""
    return (np.arange(3)[None, :] * n + np.arange(n)[:, None]).ravel()


class Preconditioner:
    """The preconditioner P of one ``kind`` (module docstring), factorised, rebuilt rarely.

    Parameters
    ----------
    grains : Grains
        The spheres.
    a, cutoff, c_stab : float, optional
        Exp weights' decay A, the pair cutoff in units of r_nn, the stabilising shift
        (dimensionless; in units of μ or of k̄).
    rebuild_move : float, optional
        Rebuild once a sphere moved more than this (m) since the last build
        (default 0.1 R_min).
    kind : {"exp", "contact", "stiffness", "stiffness+exp"}, optional
        Which P.
    near : float, optional
        Weight of the Exp part in ``"contact"`` and of the identity in ``"stiffness+exp"``.
    drop_tol, fill_factor : float, optional
        ILU (``scipy.sparse.linalg.spilu``) instead of the exact LU when drop_tol > 0
        (``"stiffness"`` kinds).
    rebuild_every : int, optional
        Also rebuild every this many :meth:`update` calls (0: never).
    """

    def __init__(self, grains: Grains, a: float = EXP_A, cutoff: float = EXP_CUTOFF,
                 c_stab: float = EXP_C_STAB, rebuild_move: float | None = None,
                 kind: str = "exp", near: float = 1e-2, drop_tol: float = 0.0,
                 fill_factor: float = 4.0, rebuild_every: int = 0) -> None:
        self.grains = grains
        self.drop_tol, self.fill_factor = float(drop_tol), float(fill_factor)
        self.rebuild_every = int(rebuild_every)
        self._calls = 0
        self.kind, self.near = kind, float(near)
        self.a, self.cutoff, self.c_stab = float(a), float(cutoff), float(c_stab)
        self.rebuild_move = (0.1 * float(grains.radii.min()) if rebuild_move is None
                             else float(rebuild_move))
        self.builds = 0
        self.mu = np.ones(3)
        self._anchor: np.ndarray | None = None
        self._lu: list = []

    def build(self, pos: np.ndarray, state: ContactState) -> None:
        """Assemble and factorise P at ``pos`` (m); μ from the stiffness K of ``state``."""
        n = self.grains.n
        k = hessian(state, n, prestress=False)
        self._lu = []
        if self.kind in ("stiffness", "stiffness+exp"):
            kdiag = k.diagonal()
            kbar = float(kdiag[kdiag > 0].mean()) if np.any(kdiag > 0) else 1.0
            mat = k + sp.identity(3 * n) * (self.c_stab * kbar)
            if self.kind == "stiffness+exp":
                lap = exp_laplacians(pos, self.grains, self.a, self.cutoff)
                ell = float(np.mean(lap[2].diagonal()))
                blocks = [lap[c] * (self.c_stab * kbar / ell) for c in range(3)]
                mat = k + sp.block_diag(blocks, format="csr")[_interleave(n)][:, _interleave(n)]
                mat = mat + sp.identity(3 * n) * (self.near * self.c_stab * kbar)
            self.matrix = mat.tocsr()
            if self.drop_tol > 0:
                self._lu = [spla.spilu(mat.tocsc(), drop_tol=self.drop_tol,
                                       fill_factor=self.fill_factor)]
            else:
                self._lu = [spla.splu(mat.tocsc(), permc_spec="MMD_AT_PLUS_A",
                                      options={"SymmetricMode": True})]
            self._anchor = np.array(pos, dtype=float)
            self.builds += 1
            return
        if self.kind == "contact":
            lap = exp_laplacians(pos, self.grains, self.a, self.cutoff, state, self.near)
            kbar = float(state.pk.mean()) if state.pk.size else 1.0
            for c in range(3):
                self.mu[c] = 1.0
                mat = lap[c] + (self.c_stab * kbar) * sp.identity(n)
                self._lu.append(spla.splu(mat.tocsc(), permc_spec="MMD_AT_PLUS_A",
                                          options={"SymmetricMode": True}))
            self._anchor = np.array(pos, dtype=float)
            self.builds += 1
            return
        lap = exp_laplacians(pos, self.grains, self.a, self.cutoff)
        for c in range(3):
            v = _long_wave(pos, c, self.grains)
            full = np.zeros((n, 3))
            full[:, c] = v
            kv = float(full.ravel() @ (k @ full.ravel()))
            lv = float(v @ (lap[c] @ v))
            kdiag = k.diagonal()[c::3]
            floor = float(kdiag[kdiag > 0].mean()) * 1e-6 if np.any(kdiag > 0) else 1.0
            self.mu[c] = max(kv / lv, floor) if lv > 0 else floor
            mat = (lap[c] + self.c_stab * sp.identity(n)) * self.mu[c]
            self._lu.append(spla.splu(mat.tocsc(), permc_spec="MMD_AT_PLUS_A",
                                      options={"SymmetricMode": True}))
        self._anchor = np.array(pos, dtype=float)
        self.builds += 1

    def update(self, pos: np.ndarray, state: ContactState) -> bool:
        """Rebuild if a sphere moved more than ``rebuild_move``; True if rebuilt."""
        if self._anchor is None:
            self.build(pos, state)
            return True
        moved = pos - self._anchor
        self._calls += 1
        if (np.einsum("ij,ij->i", moved, moved).max() > self.rebuild_move ** 2
                or (self.rebuild_every and self._calls % self.rebuild_every == 0)):
            self.build(pos, state)
            return True
        return False

    def solve(self, r: np.ndarray) -> np.ndarray:
        """P⁻¹ r for r of shape (N, 3) in N; returns m."""
        if self.kind in ("stiffness", "stiffness+exp"):
            return self._lu[0].solve(np.ascontiguousarray(r.ravel())).reshape(r.shape)
        out = np.empty_like(r)
        for c in range(3):
            out[:, c] = self._lu[c].solve(np.ascontiguousarray(r[:, c]))
        return out


@dataclass
class PreconRun:
    """What one preconditioned minimisation ended with (positions in m, residual in m g)."""

    positions: np.ndarray
    residual: float
    iterations: int
    evaluations: int
    stopped_by: str
    precon_builds: int
    extra: dict = field(default_factory=dict)


def _dot(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.einsum("i,i->", a.ravel(), b.ravel()))


def precon_lbfgs(pos: np.ndarray, grains: Grains, tol: float, max_iter: int, *,
                 memory: int = 20, max_move: float | None = None,
                 precon: Preconditioner | None = None, e_scale: float = 1.0,
                 record: Callable[[int, float], None] | None = None) -> PreconRun:
    """Minimise U by preconditioned L-BFGS to max_i |F_net,i| ≤ tol m_i g.

    Parameters
    ----------
    pos : ndarray, shape (N, 3)
        Start centres in m.
    grains : Grains
        The spheres (true moduli).
    tol : float
        Force tolerance in units of m_i g (> 0).
    max_iter : int
        Iteration limit.
    memory : int, optional
        L-BFGS pairs kept.
    max_move : float, optional
        Largest move of one sphere in one step, m (default 0.01 R_min).
    precon : Preconditioner, optional
        The preconditioner (default: ``"exp"`` with the Packwood et al. defaults).
    e_scale : float, optional
        Factor on the contact moduli.
    record : callable, optional
        ``record(iteration, residual)`` after every iteration.

    Returns
    -------
    PreconRun
        The last configuration and how the run stopped.
    """
    rmin = float(grains.radii.min())
    cap = 0.01 * rmin if max_move is None else float(max_move)
    pc = Preconditioner(grains) if precon is None else precon
    x = np.array(pos, dtype=float)
    nl = NeighbourList(grains, skin=0.1 * rmin)
    nl.build(x)
    wts = grains.weights
    mg = grains.masses * grains.gravity

    def evaluate(xx):
        nl.update(xx)
        st = fast_contacts(xx, grains, nl, e_scale)
        return st, float((np.sqrt(np.einsum("ij,ij->i", st.net, st.net)) / wts).max())

    state, res = evaluate(x)
    pc.update(x, state)
    evals = 1
    s_hist: deque = deque(maxlen=memory)
    y_hist: deque = deque(maxlen=memory)
    it = 0
    stop = "tolerance"
    if record is not None:
        record(0, res)
    line_fails = 0
    while res > tol:
        if it >= max_iter:
            stop = "iteration limit"
            break
        it += 1
        g = -state.net
        # two-loop recursion with H0 = P⁻¹
        q = g.copy()
        alphas = []
        for s, y in zip(reversed(s_hist), reversed(y_hist), strict=True):
            rho = 1.0 / _dot(y, s)
            al = rho * _dot(s, q)
            alphas.append((al, rho))
            q -= al * y
        z = pc.solve(q)
        for (s, y), (al, rho) in zip(zip(s_hist, y_hist, strict=True), reversed(alphas),
                                     strict=True):
            b = rho * _dot(y, z)
            z += (al - b) * s
        p = -z
        p[:, 1] -= p[:, 1].mean()
        slope = _dot(g, p)
        if not slope < 0:
            s_hist.clear()
            y_hist.clear()
            p = -pc.solve(g)
            p[:, 1] -= p[:, 1].mean()
            slope = _dot(g, p)
        big = float(np.sqrt(np.einsum("ij,ij->i", p, p)).max())
        alpha = min(1.0, cap / max(big, 1e-300))
        e0 = state.elastic_energy(grains, e_scale)
        ok = False
        for _ in range(30):
            xt = x + alpha * p
            st_t, res_t = evaluate(xt)
            evals += 1
            pred = alpha * slope
            if -pred > 1e-10 * max(e0, 1e-300):
                d_e = st_t.elastic_energy(grains, e_scale) - e0 + _dot(mg, alpha * p[:, 2])
            else:
                d_e = -0.5 * _dot(state.net + st_t.net, alpha * p)
            if d_e <= 1e-4 * pred:
                ok = True
                break
            alpha *= 0.5
        if not ok:
            line_fails += 1
            s_hist.clear()
            y_hist.clear()
            if line_fails > 5:
                stop = "line search failed"
                break
            continue
        line_fails = 0
        s = alpha * p
        y = st_t.net * -1.0 - g
        if _dot(s, y) > 1e-300:
            s_hist.append(s)
            y_hist.append(y)
        x = xt
        state, res = st_t, res_t
        pc.update(x, state)
        if record is not None:
            record(it, res)
    return PreconRun(positions=x, residual=res, iterations=it, evaluations=evals,
                     stopped_by=stop, precon_builds=pc.builds, extra={"mu": pc.mu.tolist()})


def precon_fire(pos: np.ndarray, grains: Grains, tol: float, max_steps: int, *,
                precon: Preconditioner | None = None, e_scale: float = 1.0,
                max_move: float | None = None,
                record: Callable[[int, float], None] | None = None) -> PreconRun:
    """FIRE 2.0 with the mass matrix replaced by P (velocity kicked by P⁻¹F).

    Power test F·v, mixing v ← (1 − α) v + α (‖v‖_P / ‖P⁻¹F‖_P) P⁻¹F, Δt in units of
    1/√λ_max(P⁻¹H) (λ_max by 20 power iterations at every build). Other rules as
    :func:`simulate.packing.fire.fire2` (Table 1 of Guénolé et al.). ``precon`` must be
    of a ``"stiffness"`` kind (P's matrix is needed for the P-norm of v).

    Parameters
    ----------
    pos, grains, tol, max_steps, precon, e_scale, max_move, record
        As :func:`precon_lbfgs` (``max_steps`` the step limit).

    Returns
    -------
    PreconRun
        The last configuration and how the run stopped.
    """
    prm = FIRE2

    rmin = float(grains.radii.min())
    cap = 0.01 * rmin if max_move is None else float(max_move)
    pc = Preconditioner(grains, kind="stiffness") if precon is None else precon
    x = np.array(pos, dtype=float)
    nl = NeighbourList(grains, skin=0.1 * rmin)
    nl.build(x)
    wts = grains.weights

    def evaluate(xx):
        nl.update(xx)
        st = fast_contacts(xx, grains, nl, e_scale)
        return st, float((np.sqrt(np.einsum("ij,ij->i", st.net, st.net)) / wts).max())

    def omega(st):
        h = hessian(st, grains.n)
        v = np.random.default_rng(0).standard_normal((grains.n, 3))
        lam = 1.0
        for _ in range(20):
            w = pc.solve((h @ v.ravel()).reshape(-1, 3))
            lam = math.sqrt(_dot(w, w) / _dot(v, v))
            v = w / max(lam, 1e-300)
        return math.sqrt(max(lam, 1e-300))

    state, res = evaluate(x)
    pc.update(x, state)
    om = omega(state)
    dt_md = 0.2 / om
    dt, dt_max, dt_min = dt_md, min(prm["dt_max_factor"] * dt_md, 1.9 / om), \
        prm["dt_min_factor"] * dt_md
    alpha = prm["alpha_start"]
    v = np.zeros_like(x)
    n_pos = n_neg = 0
    step = 0
    stop = "tolerance"
    if record is not None:
        record(0, res)
    while res > tol:
        if step >= max_steps:
            stop = "step limit"
            break
        step += 1
        f = state.net
        if _dot(f, v) > 0:
            n_pos += 1
            n_neg = 0
            if n_pos > prm["n_delay"]:
                dt = min(dt * prm["f_inc"], dt_max)
                alpha *= prm["f_alpha"]
        else:
            n_pos = 0
            n_neg += 1
            if n_neg > prm["n_negative_max"]:
                stop = "no progress"
                break
            if step >= prm["n_delay"]:
                if dt * prm["f_dec"] >= dt_min:
                    dt *= prm["f_dec"]
                alpha = prm["alpha_start"]
            x = x - 0.5 * dt * v
            v[:] = 0.0
        g = pc.solve(f)
        g[:, 1] -= g[:, 1].mean()
        v += dt * g
        vp = math.sqrt(max(_dot(v, (pc.matrix @ v.ravel())), 0.0))
        gp = math.sqrt(max(_dot(g, f), 0.0))
        if gp > 0:
            v = (1.0 - alpha) * v + (alpha * vp / gp) * g
        dx = dt * v
        big = float(np.sqrt(np.einsum("ij,ij->i", dx, dx)).max())
        if big > cap:
            dx *= cap / big
        x = x + dx
        state, res = evaluate(x)
        if pc.update(x, state):
            om = omega(state)
            dt_max = min(prm["dt_max_factor"] * dt_md, 1.9 / om)
            dt = min(dt, dt_max)
        if record is not None:
            record(step, res)
    return PreconRun(positions=x, residual=res, iterations=step, evaluations=step + 1,
                     stopped_by=stop, precon_builds=pc.builds, extra={"omega": om})
