"""Damped frequencies in a chosen band by shift-invert Arnoldi (Eqs. 4, 5, 23), window by window.

The roots of Eq. 5, [−ω² I − iωξB̃ + K̃] ẽ = 0, are ω = iλ with λ the
eigenvalues of the mass-normalised companion matrix of Eq. 23,
A = [[0, I], [−K̃, −ξB̃]] (as :mod:`simulate.spectrum.solvers`). Near a shift σ = −iω_s,
ARPACK (``scipy.sparse.linalg.eigs``, complex mode 3) finds the k eigenvalues
of A nearest σ from the operator (A − σI)⁻¹, applied without forming A:
for (A − σI)(x, y) = (a, b),

    Q(σ) x = −b − (ξB̃ + σI) a,    y = a + σx,    Q(σ) = K̃ + σξB̃ + σ²I,

one sparse LU of the 3N × 3N complex Q(σ) (``scipy.sparse.linalg.splu``) per window,
ordered by nested dissection of the sphere graph (METIS, when pymetis is installed) or by
SuperLU's symmetric minimum degree (``LU_OPTIONS``), :mod:`simulate.spectrum.ordering`;
the ordering is computed once per band, Q(σ)'s pattern being the same for every σ.
Since |λ − σ| = |ω − ω_s|, a window that returns the k nearest roots certifies that it
holds *every* root within the disk |ω − ω_s| < r, r the distance of the farthest one it returned.

A band lo ≤ |ω| ≤ hi (rad/s; |ω| = ω0 under Eq. 10) in the 4th quadrant and
on the negative imaginary axis is covered by such disks. Where the roots can
be: an underdamped root with unit displacement x has λ² + ξbλ + k = 0,
b = x*B̃x, k = x*K̃x, hence Im ω = −ξb/2 ≥ −ξβ/2 (β = λ_max(B̃)) and, if
B̃ ≤ c K̃ (c = max_c b_c/k_c over the contacts, passed as ``damping_ratio``),
Im ω ≥ −ξc|ω|²/2; overdamped roots lie on the negative imaginary axis. That
region (sampled on a polar grid, each sample's cell included) is covered
adaptively: first windows along the Eq. 9 locus, then new shifts at the
uncovered samples, until all are covered. Windows are independent tasks
and run through :mod:`simulate.validation.executor` (serially, in local processes or on
a dask cluster). A root is taken from the first window whose certified disk
holds it, so roots found by several windows are merged (the distances of the
duplicates are reported) and none is counted twice.

Isolated DOFs (zero rows of K and B) are dropped: their roots are exact zeros,
as in the dense route, and are not in any band with lo > 0. Free translations
(common null vectors of K̃ and B̃) give defective double zeros on which ARPACK
stalls; they are moved far above the band by a rank-t update of K̃ (Woodbury
in the solve) and left out, as the dense route deflates them.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from invert.modes import OVERDAMPED, UNDERDAMPED
from simulate.spectrum.matrices import mass_normalise
from simulate.spectrum.ordering import MMD_OPTIONS, OrderedLU, Ordering, choose_ordering
from simulate.spectrum.solvers import AXIS_RTOL, _inf_norm, isolated_dofs, null_translations
from simulate.validation.executor import LocalExecutor

#: default roots per window
WINDOW_K = 40
#: SuperLU options of Q(σ) with the ``"mmd"`` ordering (no pymetis): Q is complex symmetric,
#: so a symmetric fill-reducing ordering (minimum degree on Qᵀ + Q) with pivots preferred on
#: the diagonal; fill-in 18 × nnz(Q) instead of COLAMD's 26 ×, 2.2 × less time at N = 3000
#: (benchmarks/README.md). The ``"nd"`` ordering keeps the same pivoting options.
LU_OPTIONS = dict(MMD_OPTIONS)


@dataclass(frozen=True)
class WindowTask:
    """One shift-invert window (picklable task for the executor).

    Attributes
    ----------
    Kt, Bt : scipy.sparse.csc_array
        Mass-normalised K̃, B̃ on the active DOFs, (rad/s)².
    xi : float
        ξ in s.
    shift : complex
        ω_s in rad/s (the shift of A is σ = −iω_s).
    k : int
        Roots asked for.
    seed : int
        Seed of the ARPACK start vector.
    nulls : ndarray, shape (m, t), optional
        Orthonormal common null vectors of K̃ and B̃ (free translations): their
        defective double roots at ω = 0 (Jordan blocks, on which ARPACK stalls)
        are moved to ω = ±``null_shift`` by K̃ → K̃ + null_shift² S Sᵀ
        (Woodbury in the solve, no fill-in) and left out of the results.
    null_shift : float
        rad/s, far above every band asked for.
    vectors : bool
        Also return each root's displacement vector (for the root ↔ mode map).
    ordering : Ordering or str
        Fill-reducing ordering of Q(σ) (:mod:`simulate.spectrum.ordering`): an
        :class:`~simulate.spectrum.ordering.Ordering` computed once for the band, or
        ``"auto"``, ``"nd"``, ``"mmd"`` to compute it here (``"nd"`` then orders each
        DOF as a vertex: pass an Ordering built with the spheres as groups instead).
    """

    Kt: sp.sparray
    Bt: sp.sparray
    xi: float
    shift: complex
    k: int
    seed: int = 0
    nulls: np.ndarray | None = None
    null_shift: float = 0.0
    vectors: bool = False
    ordering: Ordering | str = "auto"


@dataclass(frozen=True)
class WindowResult:
    """Roots found by one window.

    Attributes
    ----------
    shift : complex
        ω_s in rad/s.
    omega : ndarray of complex
        The k roots nearest ω_s, rad/s (e^{-iωt}).
    radius : float
        Certified radius (rad/s): every root with |ω − ω_s| < radius is in ``omega``.
    backward_error : ndarray
        ‖Q(λ)x‖ / ((‖K̃‖ + ξ|λ|‖B̃‖ + |λ|²)‖x‖) of each root.
    seconds : float
        Wall time of the window (LU + Arnoldi).
    vectors : ndarray of complex, shape (m, k), or None
        With ``task.vectors``: the displacement part x of each root's eigenvector
        (mass-normalised coordinates of the active DOFs, unit norm), column by column
        as ``omega``.
    ordering : str
        Ordering of the LU: ``"nd"`` (METIS nested dissection) or ``"mmd"``.
    lu_nnz : int
        Nonzeros of the LU factors L and U (the fill).
    """

    shift: complex
    omega: np.ndarray
    radius: float
    backward_error: np.ndarray
    seconds: float
    vectors: np.ndarray | None = None
    ordering: str = "mmd"
    lu_nnz: int = 0


def solve_window(task: WindowTask) -> WindowResult:
    """The ``task.k`` damped roots nearest ``task.shift`` (module docstring).

    Parameters
    ----------
    task : WindowTask

    Returns
    -------
    WindowResult
    """
    t0 = time.perf_counter()
    Kt = sp.csc_array(task.Kt, dtype=complex)
    Bt = sp.csc_array(task.Bt, dtype=complex)
    m = Kt.shape[0]
    xi = float(task.xi)
    sigma = -1j * complex(task.shift)
    eye = sp.eye_array(m, dtype=complex, format="csc")
    order = task.ordering
    if isinstance(order, str):
        order = choose_ordering(Kt + Bt, method=order)
    lu = OrderedLU(Kt + (sigma * xi) * Bt + sigma ** 2 * eye, order, mmd_options=LU_OPTIONS)
    xiB = xi * Bt
    S = task.nulls if task.nulls is not None and task.nulls.size else None
    gamma = float(task.null_shift) ** 2
    if S is not None:                        # Woodbury: (Q + γ S Sᵀ)⁻¹
        QS = lu.solve(np.asarray(S, dtype=complex))
        cap = np.linalg.inv(np.eye(S.shape[1]) / gamma + S.T @ QS)

    def qsolve(rhs):
        x = lu.solve(rhs)
        if S is not None:
            x = x - QS @ (cap @ (S.T @ x))
        return x

    def kmul(x):
        y = Kt @ x
        return y if S is None else y + gamma * (S @ (S.T @ x))

    def opinv(r):
        r = np.asarray(r).ravel()
        a, b = r[:m], r[m:]
        x = qsolve(-b - xiB @ a - sigma * a)
        return np.concatenate([x, a + sigma * x])

    def amul(r):
        r = np.asarray(r).ravel()
        return np.concatenate([r[m:], -kmul(r[:m]) - xiB @ r[m:]])

    n2 = 2 * m
    k = min(task.k, n2 - 2)
    A = spla.LinearOperator((n2, n2), matvec=amul, dtype=complex)
    Op = spla.LinearOperator((n2, n2), matvec=opinv, dtype=complex)
    v0 = np.random.default_rng(task.seed).standard_normal(n2).astype(complex)
    try:
        lam, vec = spla.eigs(A, k=k, sigma=sigma, OPinv=Op, v0=v0, which="LM", tol=1e-13,
                             ncv=min(n2, max(2 * k + 1, 20)), maxiter=100)
        converged = True
    except spla.ArpackNoConvergence as exc:   # keep what converged, certify nothing
        lam, vec, converged = exc.eigenvalues, exc.eigenvectors, False
    omega = 1j * lam
    dist = np.abs(omega - task.shift)
    order = np.argsort(dist)
    omega, vec, dist = omega[order], vec[:, order], dist[order]
    x = vec[:m]
    res = kmul(x) + (lam[order] * xi) * (Bt @ x) + lam[order] ** 2 * x
    scale = (_inf_norm(task.Kt) + xi * np.abs(lam[order]) * _inf_norm(task.Bt)
             + np.abs(lam[order]) ** 2)
    berr = np.linalg.norm(res, axis=0) / (scale * np.linalg.norm(x, axis=0))
    if not converged or not dist.size:
        radius = 0.0
    else:
        radius = float(dist[-1]) * (1.0 - 1e-9) if k < n2 - 2 else np.inf
    if S is not None:                        # the moved null roots are not roots of Eq. 5
        moved = np.abs(np.abs(omega) - task.null_shift) <= 1e-6 * task.null_shift
        omega, berr, x = omega[~moved], berr[~moved], x[:, ~moved]
    vecs = None
    if task.vectors:
        vecs = x / np.maximum(np.linalg.norm(x, axis=0), np.finfo(float).tiny)[None, :]
    return WindowResult(shift=complex(task.shift), omega=omega, radius=radius,
                        backward_error=berr, seconds=time.perf_counter() - t0, vectors=vecs,
                        ordering=lu.ordering, lu_nnz=lu.nnz)


def locus(omega0: np.ndarray, xi: float) -> np.ndarray:
    """4th-quadrant (or upper overdamped) root of Eq. 9 for each ω0 (rad/s), B̃ = K̃."""
    w0 = np.asarray(omega0, dtype=float)
    disc = np.sqrt((1.0 - (xi * w0 / 2.0) ** 2).astype(complex))
    return -1j * xi * w0 ** 2 / 2.0 + w0 * disc


@dataclass(frozen=True)
class BandSpectrum:
    """All damped roots in a band, merged over windows.

    Attributes
    ----------
    xi : float
        ξ in s.
    band : tuple of float
        (lo, hi): the band lo ≤ |ω| ≤ hi, rad/s.
    omega : ndarray of complex
        The roots in the band with Re ω ≥ 0 (4th quadrant and the negative
        imaginary axis), sorted by |ω|, rad/s.
    cls : ndarray of str
        ``underdamped`` or ``overdamped`` (|Re ω| ≤ AXIS_RTOL |ω|).
    windows : list of WindowResult
    n_duplicates : int
        Roots found again by a later window (merged).
    max_duplicate_distance : float
        Largest |ω_a − ω_b| / |ω_a| between a duplicate and the root kept.
    covered : bool
        Every sample of the possible region lies in a certified disk.
    region : dict
        The region covered (bounds of Im ω used).
    vectors : ndarray of complex, shape (3N, len(omega)), or None
        With ``band_roots(..., vectors=True)``: the displacement part of each
        root's eigenvector in mass-normalised coordinates (zero on isolated DOFs),
        unit norm, column by column as ``omega``.
    """

    xi: float
    band: tuple
    omega: np.ndarray
    cls: np.ndarray
    windows: list
    n_duplicates: int
    max_duplicate_distance: float
    covered: bool
    region: dict = field(default_factory=dict)
    vectors: np.ndarray | None = None

    def summary(self) -> dict:
        """JSON-ready account of the windows."""
        return {"xi": self.xi, "band_rad_s": list(self.band), "n_roots": int(self.omega.size),
                "counts": {c: int(np.sum(self.cls == c)) for c in (UNDERDAMPED, OVERDAMPED)},
                "n_windows": len(self.windows), "n_duplicates_merged": self.n_duplicates,
                "max_duplicate_relative_distance": self.max_duplicate_distance,
                "covered": self.covered, "region": self.region,
                "max_backward_error": float(max((w.backward_error.max() for w in self.windows),
                                                default=0.0)),
                "window_seconds": [w.seconds for w in self.windows],
                "shifts_rad_s": [[w.shift.real, w.shift.imag] for w in self.windows],
                "radii_rad_s": [w.radius for w in self.windows],
                "lu_ordering": ",".join(sorted({w.ordering for w in self.windows})) or None,
                "lu_nnz": [w.lu_nnz for w in self.windows]}


def _samples(lo, hi, xi, beta, ratio, im_floor=None, n_r=48, n_a=96):
    """Polar samples (and their cell half-diagonals) of the region where band roots can be."""
    r = np.linspace(lo, hi, n_r)
    # with a floor the region is the sliver -Im w <= -im_floor: its angles are all at most
    # asin(-im_floor / lo) below the real axis, so the angular grid spans that range only
    # (fine cells, hence small certificates, for a narrow band at high frequency)
    span = np.pi / 2
    if im_floor is not None:
        span = float(np.arcsin(min(1.0, 1.05 * -float(im_floor) / lo)))
        span = min(np.pi / 2, span + 2 * (np.pi / 2) / n_a)
    a = np.linspace(-span, 0.0, n_a)
    R, T = np.meshgrid(r, a, indexing="ij")
    p = R * np.exp(1j * T)
    depth = 0.5 * xi * beta * np.ones_like(R)
    if ratio is not None:
        depth = np.minimum(depth, 0.5 * xi * ratio * R ** 2)
    if im_floor is not None:
        depth = np.minimum(depth, -float(im_floor))
    keep = -p.imag <= depth + (hi - lo) / n_r + R * span / n_a
    if im_floor is None:
        keep[:, 0] = True                               # the overdamped axis
    dr = (hi - lo) / max(n_r - 1, 1)
    half = 0.5 * np.sqrt(dr ** 2 + (R * span / max(n_a - 1, 1)) ** 2)
    return p[keep], half[keep], float(depth.max())


def band_roots(K: sp.sparray, B: sp.sparray, masses: np.ndarray, xi: float,
               band: tuple[float, float], *, n_windows: int = 4, k: int = WINDOW_K,
               damping_ratio: float | None = None, im_floor: float | None = None,
               executor=None, max_rounds: int = 8,
               seed: int = 0, progress: bool = False, vectors: bool = False,
               ordering: str = "auto") -> BandSpectrum:
    """Every damped root with lo ≤ |ω| ≤ hi and Re ω ≥ 0, by shift-invert windows.

    Parameters
    ----------
    K, B : sparse, shape (3N, 3N)
        Stiffness and damping in N/m.
    masses : ndarray, shape (N,)
        Sphere masses in kg.
    xi : float
        ξ in s (> 0).
    band : (float, float)
        lo < hi in rad/s (lo > 0).
    n_windows : int
        Windows of the first round, placed along the Eq. 9 locus.
    k : int
        Roots per window.
    damping_ratio : float, optional
        c with B̃ ≤ c K̃ (max over contacts of b_c/k_c): bounds how deep below
        the real axis a root of modulus |ω| can lie (module docstring). None:
        only the bound λ_max(B̃) is used.
    im_floor : float, optional
        rad/s (< 0): cover only Im ω ≥ im_floor, the user's assertion that no
        root of the band lies deeper (recorded in the summary; the default, the
        bounds above, needs windows far from the roots, whose Arnoldi
        iterations converge slowly).
    executor : Executor, optional
        Where windows run (:func:`simulate.validation.executor.make_executor`); None: serially here.
    max_rounds : int
        Refinement rounds before giving up on coverage (``covered`` False).
    seed : int
        Seed of the start vectors.
    progress : bool
        tqdm bar over the windows of each round.
    vectors : bool
        Also return the roots' displacement vectors (``BandSpectrum.vectors``).
    ordering : {"auto", "nd", "mmd"}
        Fill-reducing ordering of the windows' LU (:mod:`simulate.spectrum.ordering`),
        computed once for all windows; ``"auto"``: METIS nested dissection of the
        sphere graph when pymetis is installed, else SuperLU's minimum degree.

    Returns
    -------
    BandSpectrum
    """
    lo, hi = (float(b) for b in band)
    if not (np.isfinite(lo) and np.isfinite(hi) and 0 < lo < hi):
        raise ValueError(f"--band {lo} {hi}: need 0 < lo < hi (rad/s)")
    if not np.isfinite(xi) or xi <= 0:
        raise ValueError(f"xi = {xi!r} s must be finite and > 0 for the band windows")
    if k < 2:
        raise ValueError(f"k (roots per window) must be >= 2, got {k}")
    Kt = mass_normalise(K, masses)
    Bt = mass_normalise(B, masses)
    active = np.flatnonzero(~isolated_dofs(Kt, Bt))
    Kt = sp.csc_array(Kt[active][:, active])
    Bt = sp.csc_array(Bt[active][:, active])
    beta = _inf_norm(Bt)                                   # ≥ λ_max(B̃)
    trans = null_translations(mass_normalise(K, masses), mass_normalise(B, masses), masses)
    nulls = (np.stack([t[active] for t, _, _ in trans], axis=1) if trans
             else np.zeros((active.size, 0)))
    null_shift = 10.0 * max(np.sqrt(_inf_norm(Kt)), hi)     # far above the band
    lu_order = choose_ordering(Kt + Bt, groups=active // 3, method=ordering)
    if im_floor is not None and not (np.isfinite(im_floor) and im_floor < 0):
        raise ValueError(f"im_floor = {im_floor!r} rad/s must be finite and < 0")
    pts, half, depth = _samples(lo, hi, xi, beta, damping_ratio, im_floor)
    ex = executor if executor is not None else LocalExecutor(1)
    shifts = list(locus(np.linspace(lo, hi, max(n_windows, 1) + 2)[1:-1] if n_windows > 1
                        else np.array([0.5 * (lo + hi)]), xi))
    windows: list[WindowResult] = []
    covered = False
    for rnd in range(max_rounds):
        tasks = [WindowTask(Kt=Kt, Bt=Bt, xi=float(xi), shift=complex(s), k=k,
                            seed=seed + len(windows) + q, nulls=nulls, null_shift=null_shift,
                            vectors=vectors, ordering=lu_order)
                 for q, s in enumerate(shifts)]
        windows += ex.map(solve_window, tasks, desc=f"damped windows (round {rnd + 1})",
                          progress=progress)
        s = np.array([w.shift for w in windows])
        r = np.array([w.radius for w in windows])
        inside = (np.abs(pts[:, None] - s[None, :]) + half[:, None] < r[None, :]).any(axis=1)
        if inside.all():
            covered = True
            break
        todo = pts[~inside]
        step = max(float(np.median(r[r > 0])) if np.any(r > 0) else hi - lo, 1e-300)
        shifts = []
        while todo.size and len(shifts) < 4 * max(n_windows, 1):
            c0 = todo[np.argmin(np.abs(todo))]
            # off the imaginary axis: a shift on it is equidistant from each mirror pair
            # ω, −ω* (conjugate λ), which stalls ARPACK when k splits a pair; a sample
            # away from the axis is taken as it is
            off = (0.02 * (rnd + 1)) * abs(c0)
            c = c0 + off if c0.real < off else c0
            shifts.append(c)
            # the samples near the uncovered one go too (else, with c moved off a sample
            # by more than 0.7 step, the same sample would be picked again and again)
            todo = todo[(np.abs(todo - c) > 0.7 * step) & (np.abs(todo - c0) > 0.7 * step)]
    kept, dup_d = [], []
    tol = AXIS_RTOL
    for j, w in enumerate(windows):
        for q, om in enumerate(w.omega):
            if not (np.abs(om - w.shift) < w.radius):
                continue
            a = abs(om)
            if a < lo or a > hi or om.real < -tol * a:
                continue
            earlier = [p for p in range(j) if abs(om - windows[p].shift) < windows[p].radius]
            if earlier:
                prev = np.array([x for x, _, _ in kept]) if kept else np.zeros(0, complex)
                if prev.size:
                    dup_d.append(float(np.min(np.abs(prev - om)) / a))
                continue
            kept.append((om, j, q))
    omega = np.array([x for x, _, _ in kept], dtype=complex)
    order = np.lexsort((-omega.real, np.abs(omega))) if omega.size else np.zeros(0, int)
    omega = omega[order]
    vecs = None
    if vectors:
        n_full = K.shape[0]
        vecs = np.zeros((n_full, omega.size), dtype=complex)
        for c, p in enumerate(order):
            _, j, q = kept[p]
            vecs[active, c] = windows[j].vectors[:, q]
    cls = np.where(np.abs(omega.real) <= AXIS_RTOL * np.abs(omega), OVERDAMPED,
                   UNDERDAMPED).astype(object)
    return BandSpectrum(xi=float(xi), band=(lo, hi), omega=omega, cls=cls, windows=windows,
                        n_duplicates=len(dup_d),
                        max_duplicate_distance=float(max(dup_d, default=0.0)), covered=covered,
                        region={"im_floor_rad_s": -depth,
                                "im_floor_source": "bound" if im_floor is None else "user",
                        "lambda_max_B_bound": beta,
                                "damping_ratio": damping_ratio, "n_samples": int(pts.size)},
                        vectors=vecs)
