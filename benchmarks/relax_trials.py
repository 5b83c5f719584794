"""Trials for issue 16 (settling that scales): a trust-region Newton–Krylov relaxation and a
Krylov solve of the Newton matrix, against the FIRE creep they would replace. A negative result.

The cost of ``simulate.packing.settle`` at large N is FIRE's creep at the true moduli from
10⁻² to 10⁻³ m g (benchmarks/README.md: 7.8 × 10⁵ steps at N = 10 000). This script
settles a bed of the ``bench_settle.py`` geometry through deposition and the FIRE
stiffening ladder to 10⁻² m g at the true moduli (the state the Newton stage starts
from) and runs, from that one state:

* **TR-NK**: minimisation of the energy U = Σ_c (8/15) E* √R* δ^{5/2} + Σ m g z
  (Eqs. 19-21) by a trust-region Newton method whose subproblem is solved by
  Steihaug–Toint truncated CG (Nocedal & Wright, *Numerical Optimization*, 2nd ed.,
  Algorithms 4.1 and 7.2) on the sparse Hessian of :mod:`simulate.packing.forces`,
  preconditioned by the 3×3 sphere blocks of K plus the pre-stress bound Σ F/r and
  m g/δ̄ (δ̄ the median overlap), per-sphere step clipped at 0.05 R, the actual
  decrease from the energies or, below their float64 resolution, from ½(F₀+F₁)·p;
  overlaps from the error-free path (:func:`simulate.packing.forces.precise_contacts`);
* **LU Newton**: the settler's own Newton stage (:func:`simulate.packing.settle.newton`,
  Levenberg–Marquardt shift, sparse LU, line search) without its divergence stop;
* **FIRE**: the settler's FIRE to 10⁻³ m g (what the settler does there today);

and, at the FIRE state, the linear solve of the Newton matrix (H + λ k̄ I) Δ = F by
block-Jacobi preconditioned CG (``scipy.sparse.linalg.cg``, relative tolerance 1e-8)
against the settler's sparse LU, for λ = 1e-6, 1e-4, 1e-2.

Usage::

    python benchmarks/relax_trials.py --sizes 314 1000 --iterations 400 --json out.json
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent))

from bench_settle import make_params  # noqa: E402

import simulate.packing.settle as settle_mod  # noqa: E402
from invert.common.files import write_text  # noqa: E402
from simulate.packing.forces import (  # noqa: E402
    ContactState,
    Grains,
    NeighbourList,
    _two_sum,
    hessian,
    precise_contacts,
)

#: trust-region constants (Nocedal & Wright, Algorithm 4.1)
ETA_ACCEPT = 1e-4
RATIO_LOW, RATIO_HIGH = 0.25, 0.75
#: below this |model decrease| / elastic energy the energy difference is rounding noise
ENERGY_RESOLUTION = 1e-9


@dataclass
class RelaxResult:
    """Outcome of :func:`relax`: configuration ``ref + disp`` (m), contacts, residual, status."""

    ref: np.ndarray
    disp: np.ndarray
    state: ContactState
    residual: float
    converged: bool
    message: str
    iterations: int = 0
    cg_iterations: int = 0
    extra: dict = field(default_factory=dict)


def _dot(a: np.ndarray, b: np.ndarray) -> float:
    """Σ a·b without BLAS."""
    return float(np.einsum("i,i->", a, b))


def block_jacobi(state: ContactState, n: int,
                 shift: float | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Preconditioner blocks: per sphere, the 3×3 block of K (Eq. 21) plus (Σ_c F_c/r_c + shift) I.

    The diagonal term bounds the pre-stress part −(F/r)(I − n̂n̂) of the Hessian's
    block, so the blocks are positive definite and at least as stiff as the
    Hessian's own blocks in every direction (a sphere on one contact is not
    "free" sideways in the trust-region norm).

    Parameters
    ----------
    state : ContactState
        Contacts (forces in N, stiffness in N/m, unit normals, distances in m).
    n : int
        Number of spheres.
    shift : float or ndarray, shape (N,)
        Added to the diagonal of every block (or of each) in N/m (> 0; keeps the
        block of a sphere without contacts invertible).

    Returns
    -------
    blocks, inverses : ndarray, shape (N, 3, 3)
        The blocks (N/m) and their inverses (m/N).
    """
    nn = state.pn[:, :, None] * state.pn[:, None, :] * state.pk[:, None, None]
    wn = state.wn[:, :, None] * state.wn[:, None, :] * state.wk[:, None, None]
    idx = np.concatenate([state.pi, state.pj, state.wi])
    vals = np.concatenate([nn, nn, wn]).reshape(-1, 9)
    blocks = np.empty((n, 9))
    for c in range(9):
        blocks[:, c] = np.bincount(idx, weights=vals[:, c], minlength=n)
    blocks = blocks.reshape(n, 3, 3)
    t = state.pf / state.pr
    pre = np.bincount(np.concatenate([state.pi, state.pj]), weights=np.concatenate([t, t]),
                      minlength=n)
    blocks[:, [0, 1, 2], [0, 1, 2]] += (pre + shift)[:, None]
    return blocks, np.linalg.inv(blocks)


def _boundary_tau(p_mp: float, p_md: float, d_md: float, delta: float) -> float:
    """τ ≥ 0 with ‖p + τ d‖² = Δ² from pᵀMp, pᵀMd, dᵀMd."""
    disc = max(p_md * p_md + d_md * (delta * delta - p_mp), 0.0)
    return (-p_md + math.sqrt(disc)) / d_md


def steihaug(matvec, g: np.ndarray, precond, delta: float, eta: float,
             max_iter: int, scale: np.ndarray) -> tuple[np.ndarray, int, str]:
    """Truncated preconditioned CG for min g·p + ½ pᵀHp, ‖p‖_M ≤ Δ (M the preconditioner).

    Parameters
    ----------
    matvec : callable
        p ↦ H p (flat arrays of length 3N).
    g : ndarray, shape (3N,)
        Gradient of the energy (N; minus the net forces).
    precond : callable
        r ↦ M⁻¹ r.
    delta : float
        Trust radius in the M-norm (√(N·m), i.e. √J-like units; ``inf``: none).
    eta : float
        Relative tolerance on the weighted residual norm ‖r/w‖ ≤ η ‖g/w‖.
    max_iter : int
        CG iteration limit.
    scale : ndarray, shape (3N,)
        1/(m_i g) per component: the norm the tolerance is measured in.

    Returns
    -------
    p : ndarray
        The step (m).
    iterations : int
        CG iterations done.
    status : {"interior", "boundary", "negative curvature", "limit"}
        How CG ended.
    """
    p = np.zeros_like(g)
    r = g.copy()
    z = precond(r)
    d = -z
    rz = _dot(r, z)
    target = eta * math.sqrt(_dot(g * scale, g * scale))
    p_mp = p_md = 0.0
    d_md = rz
    for k in range(1, max_iter + 1):
        hd = matvec(d)
        kappa = _dot(d, hd)
        if kappa <= 0.0:
            tau = _boundary_tau(p_mp, p_md, d_md, delta) if math.isfinite(delta) else None
            if tau is None:
                return (p if k > 1 else d), k, "negative curvature"
            return p + tau * d, k, "negative curvature"
        alpha = rz / kappa
        new_mp = p_mp + 2.0 * alpha * p_md + alpha * alpha * d_md
        if new_mp >= delta * delta:
            tau = _boundary_tau(p_mp, p_md, d_md, delta)
            return p + tau * d, k, "boundary"
        p += alpha * d
        r += alpha * hd
        p_mp = new_mp
        rs = r * scale
        if math.sqrt(_dot(rs, rs)) <= target:
            return p, k, "interior"
        z = precond(r)
        rz_new = _dot(r, z)
        beta = rz_new / rz
        rz = rz_new
        p_md = beta * (p_md + alpha * d_md)
        d_md = rz + beta * beta * d_md
        d *= beta
        d -= z
    return p, max_iter, "limit"


def relax(pos: np.ndarray, grains: Grains, tol: float, *, e_scale: float = 1.0,
          max_iter: int = 500, max_cg: int = 2000, max_move: float | None = None,
          record=None, ref_lo: np.ndarray | None = None) -> RelaxResult:
    """Minimise the energy to max_i |F_net,i| ≤ tol m_i g by trust-region Newton–Krylov.

    Parameters
    ----------
    pos : ndarray, shape (N, 3)
        Start centres in m.
    grains : Grains
        The spheres.
    tol : float
        Force tolerance in units of m_i g (dimensionless, > 0).
    e_scale : float, optional
        Factor on the contact moduli (softened grains).
    max_iter : int, optional
        Newton iteration limit.
    max_cg : int, optional
        CG iteration limit per Newton iteration.
    max_move : float, optional
        Largest displacement of one sphere in one step in m (default 0.05 R_min).
    record : callable, optional
        ``record(iteration, residual)`` after every iteration.
    ref_lo : ndarray, shape (N, 3), optional
        Low-order part of the start positions (``pos + ref_lo`` exact).

    Returns
    -------
    RelaxResult
        The final configuration if converged, else the one with the lowest residual.
    """
    n = grains.n
    rmin = float(grains.radii.min())
    cap = 0.05 * rmin if max_move is None else float(max_move)
    ref = np.array(pos, dtype=float)
    disp = np.zeros_like(ref) if ref_lo is None else np.array(ref_lo, dtype=float)
    nl = NeighbourList(grains, skin=0.2 * rmin)
    nl.build(ref + disp)
    wts = grains.weights
    scale = np.repeat(1.0 / wts, 3)
    mg = grains.masses * grains.gravity
    state = precise_contacts(ref, disp, grains, nl, e_scale)
    res = float(_res(state.net, wts).max())
    best = (res, ref, disp, state)
    delta = math.inf
    it = cg_total = 0
    message = "converged"
    rejected = 0
    if record is not None:
        record(0, res)
    while res > tol:
        if it >= max_iter:
            message = f"Newton–Krylov iteration limit ({max_iter}) reached"
            break
        it += 1
        f = state.net.copy()
        f[:, 1] -= f[:, 1].mean()
        g = -f.ravel()
        h = hessian(state, n, prestress=True)
        kdiag = h.diagonal()
        kbar = float(kdiag[kdiag > 0].mean()) if np.any(kdiag > 0) else 1.0
        dbar = float(np.median(state.pdelta)) if state.pdelta.size else cap
        blocks, inv_blocks = block_jacobi(state, n, 1e-6 * kbar + wts / min(dbar, cap))

        def precond(r, inv_blocks=inv_blocks):
            return np.einsum("nij,nj->ni", inv_blocks, r.reshape(n, 3)).ravel()

        rel = math.sqrt(_dot(g * scale, g * scale) / n)
        eta = min(0.1, math.sqrt(rel))
        if not math.isfinite(delta):
            z0 = precond(g)
            delta = math.sqrt(max(_dot(g, z0), 1e-300))  # ‖M⁻¹g‖_M: the Jacobi step
        p, k, status = steihaug(h.dot, g, precond, delta, eta, max_cg, scale)
        cg_total += k
        p = p.reshape(n, 3)
        p[:, 1] -= p[:, 1].mean()
        move = np.sqrt(np.einsum("ij,ij->i", p, p))
        clipped = move > cap
        if np.any(clipped):
            p[clipped] *= (cap / move[clipped])[:, None]
        hp = h.dot(p.ravel())
        pred = _dot(g, p.ravel()) + 0.5 * _dot(p.ravel(), hp)  # model change (< 0)
        if not pred < 0.0:
            delta = 0.25 * _m_norm(p, blocks)
            rejected += 1
            if rejected > 30:
                message = "Newton–Krylov: no descent step (trust region collapsed)"
                break
            continue
        trial = disp + p
        nl.update(ref + trial)
        st_t = precise_contacts(ref, trial, grains, nl, e_scale)
        e0 = state.elastic_energy(grains, e_scale)
        if -pred > ENERGY_RESOLUTION * max(e0, 1e-300):
            actual = st_t.elastic_energy(grains, e_scale) - e0 + _dot(mg, p[:, 2])
        else:
            f1 = st_t.net.copy()
            f1[:, 1] -= f1[:, 1].mean()
            actual = -0.5 * _dot((f + f1).ravel(), p.ravel())
        ratio = actual / pred
        p_norm = _m_norm(p, blocks)
        if ratio < RATIO_LOW:
            delta = 0.25 * p_norm
        elif ratio > RATIO_HIGH and (status in ("boundary", "negative curvature")
                                     or np.any(clipped)):
            delta = max(delta, 3.0 * p_norm) if math.isfinite(delta) else delta
        if ratio > ETA_ACCEPT:
            rejected = 0
            ref, disp = _two_sum(ref, trial)
            state = st_t
            res = float(_res(state.net, wts).max())
            if res < best[0]:
                best = (res, ref, disp, state)
        else:
            rejected += 1
            if rejected > 30:
                message = "Newton–Krylov: no acceptable step (trust region collapsed)"
                break
        if record is not None:
            record(it, res)
    converged = res <= tol
    if not converged and best[0] < res:
        res, ref, disp, state = best
        message += f"; best configuration kept (residual {res:.3g} m g)"
    return RelaxResult(ref, disp, state, res, converged, message, it, cg_total,
                       {"neighbour_builds": nl.builds})


def _res(net: np.ndarray, wts: np.ndarray) -> np.ndarray:
    return np.sqrt(np.einsum("ij,ij->i", net, net)) / wts


def _m_norm(p: np.ndarray, blocks: np.ndarray) -> float:
    """‖p‖_M = √(Σ_i p_iᵀ M_i p_i) with the preconditioner blocks M_i."""
    return math.sqrt(max(float(np.einsum("ni,nij,nj->", p, blocks, p)), 0.0))




def _ladder_state(n: int, seed: int) -> tuple[np.ndarray, Grains, dict]:
    """Deposition and the settler's FIRE ladder to 10⁻² m g at the true moduli."""
    from simulate.packing.placement import insert_spheres, sphere_radii

    params = make_params(n, seed, 1e-10)
    rng = np.random.default_rng(params.seed)
    radii = sphere_radii(n, params.radius, params.polydispersity, params.size_distribution, rng)
    grains = settle_mod.make_grains(params, radii)
    t0 = time.perf_counter()
    pos = insert_spheres(radii, params.container, rng, params.insertion_fraction)
    mon = settle_mod._Monitor(False, None, t0)
    es = settle_mod.auto_softening(grains, float(pos[:, 2].max()))
    x = settle_mod.deposit(pos, grains, params, es, mon, settle_mod.StageLog("deposition"))
    n_up = max(math.ceil(math.log10(1.0 / es) - 1e-9), 0)
    levels = [es ** (1.0 - k / n_up) if n_up else 1.0 for k in range(n_up + 1)]
    levels[-1] = 1.0
    steps = []
    for e in levels:
        sub = settle_mod.StageLog("FIRE")
        x, _ = settle_mod.fire(x, grains, params.fire_tol, params.fire_step_limit, e, mon, sub)
        steps.append(sub.steps)
    return x, grains, {"ladder_fire_steps": steps, "ladder_seconds": time.perf_counter() - t0}


def _trial_linear(x: np.ndarray, grains: Grains) -> list[dict]:
    """PCG (block Jacobi) against sparse LU on (H + λ k̄ I) Δ = F at ``x``."""
    n = grains.n
    nl = NeighbourList(grains, 0.1 * float(grains.radii.min()))
    nl.build(x)
    st = precise_contacts(x, np.zeros_like(x), grains, nl)
    h = hessian(st, n)
    diag = h.diagonal()
    kbar = float(diag[diag > 0].mean())
    rhs = st.net.copy()
    rhs[:, 1] -= rhs[:, 1].mean()
    rhs = rhs.ravel()
    rows = []
    for lam in (1e-6, 1e-4, 1e-2):
        a = (h + sp.identity(3 * n) * (lam * kbar)).tocsr()
        _, inv_blocks = block_jacobi(st, n, lam * kbar)
        prec = spla.LinearOperator(a.shape, dtype=float, matvec=lambda r, ib=inv_blocks: np.einsum(
            "nij,nj->ni", ib, r.reshape(n, 3)).ravel())
        count = [0]
        t0 = time.perf_counter()
        sol, info = spla.cg(a, rhs, rtol=1e-8, maxiter=50_000, M=prec,
                            callback=lambda _x, c=count: c.__setitem__(0, c[0] + 1))
        t1 = time.perf_counter()
        ref = settle_mod._solve(a, rhs)
        t2 = time.perf_counter()
        rows.append({"lambda": lam, "cg_iterations": count[0], "cg_info": int(info),
                     "cg_s": t1 - t0, "lu_s": t2 - t1,
                     "rel_diff": float(np.abs(sol - ref).max() / np.abs(ref).max())})
    return rows


def run(n: int, seed: int, iterations: int) -> dict:
    """All trials for one (N, seed); a JSON-ready record."""
    x, grains, rec = _ladder_state(n, seed)
    rec.update({"n": n, "seed": seed})
    t0 = time.perf_counter()
    r = relax(x, grains, 1e-10, max_iter=iterations)
    rec["tr_nk"] = {"seconds": time.perf_counter() - t0, "iterations": r.iterations,
                    "cg_iterations": r.cg_iterations, "best_residual": r.residual,
                    "converged": r.converged, "message": r.message}
    mon = settle_mod._Monitor(False, None, time.perf_counter())
    log = settle_mod.StageLog("Newton")
    t0 = time.perf_counter()
    nr = settle_mod.newton(x, grains, 1e-10, iterations, mon, log, divergence=math.inf)
    rec["lu_newton"] = {"seconds": time.perf_counter() - t0, "iterations": log.steps,
                        "best_residual": nr.residual, "converged": nr.converged,
                        "message": nr.message}
    log = settle_mod.StageLog("FIRE")
    t0 = time.perf_counter()
    xf, res = settle_mod.fire(x, grains, 1e-3, 10 ** 7, 1.0, mon, log)
    rec["fire"] = {"seconds": time.perf_counter() - t0, "steps": log.steps, "residual": res}
    rec["linear"] = _trial_linear(xf, grains)
    return rec


def main(argv: list[str] | None = None) -> int:
    """Run the trials; print a table (and write JSON with ``--json``)."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[314, 1000])
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--iterations", type=int, default=400,
                    help="iteration limit of the TR-NK and the LU Newton trials")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    print(f"# from the FIRE ladder's 1e-2 m g state at the true moduli; load average"
          f" {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores,"
          f" OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS', 'unset')}", flush=True)
    records = []
    for n in args.sizes:
        rec = run(n, args.seed, args.iterations)
        records.append(rec)
        t, u, f = rec["tr_nk"], rec["lu_newton"], rec["fire"]
        print(f"N={n}: TR-NK {t['iterations']} it ({t['cg_iterations']} CG) {t['seconds']:.1f} s,"
              f" best {t['best_residual']:.2e} m g, converged {t['converged']};"
              f" LU Newton {u['iterations']} it {u['seconds']:.1f} s, best"
              f" {u['best_residual']:.2e}, converged {u['converged']};"
              f" FIRE to 1e-3: {f['steps']} steps {f['seconds']:.1f} s", flush=True)
        for row in rec["linear"]:
            print(f"    lambda {row['lambda']:.0e}: PCG {row['cg_iterations']} it"
                  f" {row['cg_s']:.2f} s vs LU {row['lu_s']:.3f} s, max rel diff"
                  f" {row['rel_diff']:.1e}", flush=True)
    if args.json is not None:
        write_text(args.json, json.dumps({"records": records, "loadavg": os.getloadavg()},
                                         indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
