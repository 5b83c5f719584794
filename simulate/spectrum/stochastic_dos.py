"""Undamped density of states without diagonalising: KPM and stochastic Lanczos quadrature.

The undamped frequencies are ω0 = (eigenvalues of K̃)^{1/2}, K̃ = M^{-1/2} K M^{-1/2}
(Eq. 5 with ξ = 0). For large N the eigenvalues are not computed one by one;
their cumulative distribution F(λ) = #{n : ω_n0² ≤ λ} is estimated from
matrix–vector products with the sparse K̃ only:

* **KPM** (kernel polynomial method, Jackson kernel): Chebyshev moments
  μ_k = tr T_k(H) of the rescaled H = (K̃ − c)/h, estimated with random
  Rademacher vectors (Hutchinson trace), damped with the Jackson kernel; the
  cumulative follows in closed form, with x = cos θ,
  F(x)/n = [g_0 (π − θ) − 2 Σ_k g_k (μ_k/μ_0) sin(kθ)/k] / π.
  Resolution: the Jackson kernel broadens every eigenvalue into a near-Gaussian
  of width σ_λ ≈ h π/N_m · (1 − x²)^{1/2} (N_m moments), i.e. σ_ω ≈ σ_λ / (2ω0).
* **SLQ** (stochastic Lanczos quadrature): m Lanczos steps per random vector
  give an m-node Gauss quadrature of the vector's spectral measure. By the
  Chebyshev–Markov–Stieltjes inequalities the quadrature CDF differs from the
  vector's exact CDF by at most the largest weight of a node next to λ, which is
  reported as the resolution bound.

Error control reported with every estimate: the statistical standard error of
F (spread of the per-vector estimates / √R, R random vectors) and, for KPM, a
truncation estimate max |F_{N_m} − F_{N_m/2}| (the Jackson width halves when the
number of moments doubles, so the difference of the two is about the
truncation error of the coarser one and bounds the finer one's).

Zero modes are counted separately, as in :func:`simulate.spectrum.solvers.undamped`:
DOFs with zero rows in K (and B) are dropped; the remaining near-zero
eigenvalues (ω0² ≤ ``ZERO_RTOL`` · ‖K̃‖_∞: free translations, floppy modes) are
found and their eigenvectors projected out of the operator, so the estimated DOS
holds the nonzero modes only and its normalisation n is known exactly. Two
searches (``zero_method``), both for the eigenvalues of K̃ at or below the
threshold and both counting them as the dense route does:

* ``lu``: shift-invert Lanczos at σ = −threshold, one sparse LU of K̃ + threshold·I
  (SuperLU). Exact to rounding, but the LU's fill-in in a 3-D contact network
  grows like n^{4/3} and its work like n²: above ~3·10⁴ DOFs it dominates.
* ``amg``: LOBPCG for the smallest eigenvalues with a smoothed-aggregation
  algebraic-multigrid preconditioner (optional dependency ``pyamg``; its
  near-null space the three rigid translations), the null rigid translations of
  connected clusters (:func:`simulate.spectrum.solvers.null_translations`) put in
  as exact constraints. Cost O(n) per iteration at a number of iterations that
  does not grow with n. A converged Ritz value θ with residual r holds an
  eigenvalue within r of θ; blocks are deflated and repeated until one returns
  an eigenvalue above the threshold, so every eigenvalue at or below it is
  found (the same stopping rule as the ``lu`` search). ``auto`` takes ``amg``
  when pyamg is installed and K̃ is larger than ``AMG_MIN_DOFS``, else ``lu``.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from tqdm.auto import tqdm

from simulate.spectrum.matrices import mass_normalise
from simulate.spectrum.solvers import (
    ZERO_RTOL,
    ZeroModes,
    _inf_norm,
    isolated_dofs,
    null_translations,
)

#: Below this many active DOFs the zero subspace is found with a dense eigh.
DENSE_ZERO_MAX = 400
DOS_METHODS = ("kpm", "slq")
#: Searches of the zero subspace (module docstring).
ZERO_METHODS = ("auto", "lu", "amg")
#: ``zero_method="auto"``: the AMG-LOBPCG search from this many active DOFs on (when pyamg
#: is installed); below, the sparse LU is as fast or faster (synthetic network, N = 5000
#: spheres: LU 2.2 s, AMG 1.8 s; the settled 1000-sphere packing, whose soft bottom of the
#: spectrum slows LOBPCG: LU 0.3 s, AMG 4.1 s), above it the LU's n² work dominates.
AMG_MIN_DOFS = 20000
#: LOBPCG residual tolerance, relative to ‖K̃‖_∞: a true zero eigenvalue's Ritz value is
#: then ≤ r²/gap ≈ 1e-16/gap, far below the 1e-10 threshold for any gap above 1e-6.
AMG_TOL = 1e-8
#: LOBPCG block size of the first round (doubled while every value found is ≤ the threshold).
AMG_BLOCK = 8


@dataclass(frozen=True)
class ZeroSubspace:
    """The near-zero modes of K̃, found without a full diagonalisation.

    Attributes
    ----------
    active : ndarray of int
        DOFs with a nonzero row in K (or B).
    basis : ndarray, shape (len(active), z)
        Orthonormal near-zero eigenvectors of K̃ restricted to ``active``.
    zero_modes : ZeroModes
        Same account as the dense route (``other_spheres`` left empty).
    upper : float
        Upper bound of the spectrum of K̃ in (rad/s)² (Lanczos Ritz value plus
        its residual, capped by ‖K̃‖_∞).
    norm : float
        ‖K̃‖_∞ in (rad/s)².
    lower : float
        Lower bound of the spectrum in (rad/s)²: 0, or below the most negative
        eigenvalue when K is not positive semi-definite (full Hessian).
    method : str
        The search that ran: ``dense``, ``lu`` or ``amg``.
    """

    active: np.ndarray
    basis: np.ndarray
    zero_modes: ZeroModes
    upper: float
    norm: float
    lower: float = 0.0
    method: str = "dense"


def _lambda_max(A: sp.sparray, norm: float, seed: int) -> float:
    """Upper bound of the largest eigenvalue: Lanczos Ritz value + residual norm (≤ ‖A‖_∞)."""
    n = A.shape[0]
    if n <= DENSE_ZERO_MAX:
        return min(norm, float(np.linalg.eigvalsh(A.toarray())[-1]) * (1 + 1e-12) + 1e-300)
    v0 = np.random.default_rng(seed).standard_normal(n)
    w, v = spla.eigsh(A, k=1, which="LA", v0=v0, tol=1e-4, ncv=min(n, 40))
    res = float(np.linalg.norm(A @ v[:, 0] - w[0] * v[:, 0]))
    return float(min(norm, w[0] + res + 1e-6 * w[0]))


def _zero_lu(A: sp.csc_array, thr: float, rng: np.random.Generator
             ) -> tuple[np.ndarray, np.ndarray]:
    """Eigenpairs of A nearest σ = −thr (shift-invert Lanczos, one SuperLU), k doubled
    until one eigenvalue above ``thr`` is among them."""
    m = A.shape[0]
    k = min(m - 2, 24)
    while True:
        w, v = spla.eigsh(A, k=k, sigma=-thr, which="LM", v0=rng.standard_normal(m),
                          tol=1e-12)
        order = np.argsort(w)
        w, v = w[order], v[:, order]
        if np.any(np.abs(w) > thr) or k >= m - 2:
            return w, v
        k = min(m - 2, 2 * k)


def _translation_space(active: np.ndarray, masses: np.ndarray) -> np.ndarray:
    """Mass-weighted rigid translations M^{1/2} t along x, y, z on the active DOFs
    (the near-null space of K̃ that the AMG aggregates carry)."""
    out = np.zeros((active.size, 3))
    out[np.arange(active.size), active % 3] = np.sqrt(masses[active // 3])
    return out[:, np.any(out != 0, axis=0)]


def _zero_amg(A: sp.csr_array, thr: float, norm: float, known: np.ndarray,
              near_null: np.ndarray, rng: np.random.Generator, *, tol: float = AMG_TOL,
              block: int = AMG_BLOCK, maxiter: int = 400
              ) -> tuple[np.ndarray, np.ndarray, float] | None:
    """Eigenpairs of A at or below ``thr`` by AMG-preconditioned LOBPCG (module docstring).

    Parameters
    ----------
    A : sparse, shape (m, m)
        K̃ on the active DOFs, (rad/s)².
    thr : float
        Zero threshold in (rad/s)².
    norm : float
        ‖K̃‖_∞ in (rad/s)² (A is scaled by it).
    known : ndarray, shape (m, t)
        Orthonormal exact null vectors (rigid translations), kept as constraints.
    near_null : ndarray, shape (m, 3)
        Near-null space of the smoothed-aggregation hierarchy.
    rng : numpy Generator
        Start blocks.
    tol, block, maxiter
        LOBPCG residual tolerance (relative to ``norm``), first block size, iterations.

    Returns
    -------
    (w, v, wmin) or None
        Every eigenvalue ≤ ``thr`` found (w in (rad/s)², besides ``known``), their
        eigenvectors, and a lower bound of the smallest eigenvalue (θ_min − r) in
        (rad/s)²; None when LOBPCG did not converge (the caller falls back to LU).
    """
    import pyamg  # optional dependency (the ``large`` extra)

    m = A.shape[0]
    As = sp.csr_matrix(A / norm)                      # spectrum inside [-1, 1]
    t = thr / norm
    ml = pyamg.smoothed_aggregation_solver(As + 1e-8 * sp.identity(m, format="csr"),
                                           B=near_null, max_coarse=500)
    prec = ml.aspreconditioner(cycle="V")
    defl = [known] if known.shape[1] else []
    ws, vs, wmin = [], [], np.inf
    k = block
    while True:
        Y = np.hstack(defl) if defl else None
        n_free = m - (0 if Y is None else Y.shape[1])
        k = min(k, max(1, n_free // 5))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)    # "not reaching the tolerance"
            w, v = spla.lobpcg(As, rng.standard_normal((m, k)), M=prec, Y=Y, tol=tol,
                               largest=False, maxiter=maxiter)
        res = np.linalg.norm(As @ v - v * w, axis=0)
        if not np.all(res <= 10.0 * tol):
            return None
        wmin = min(wmin, float(np.min(w - res)))
        low = w <= t
        ws.append(w[low])
        vs.append(v[:, low])
        if not low.all():
            break
        if k >= n_free // 5:                          # cannot look further: let LU do it
            return None
        defl.append(v)                                # all ≤ thr: deflate, look further
        k *= 2
    return (np.concatenate(ws) * norm, np.hstack(vs), wmin * norm)


def zero_subspace(K: sp.sparray, masses: np.ndarray, *, B: sp.sparray | None = None,
                  zero_rtol: float = ZERO_RTOL, seed: int = 0,
                  zero_method: str = "auto") -> ZeroSubspace:
    """Near-zero modes of K̃ (isolated DOFs dropped first) without a full diagonalisation.

    Parameters
    ----------
    K : sparse, shape (3N, 3N)
        Stiffness in N/m.
    masses : ndarray, shape (N,)
        Sphere masses in kg.
    B : sparse, optional
        Damping in N/m (only to tell which DOFs are isolated, as the dense route).
    zero_rtol : float
        Zero modes: ω0² ≤ zero_rtol · ‖K̃‖_∞.
    seed : int
        Seed of the Lanczos/LOBPCG start vectors.
    zero_method : {"auto", "lu", "amg"}
        Search (module docstring): shift-invert Lanczos on a sparse LU, or LOBPCG
        with an algebraic-multigrid preconditioner (needs pyamg); ``auto``: ``amg``
        from ``AMG_MIN_DOFS`` active DOFs on when pyamg is installed. Below
        ``DENSE_ZERO_MAX`` active DOFs a dense eigh is used whatever the choice.

    Returns
    -------
    ZeroSubspace
    """
    if zero_method not in ZERO_METHODS:
        raise ValueError(f"zero_method must be one of {ZERO_METHODS}, got {zero_method!r}")
    Kt = mass_normalise(K, masses)
    Bt = None if B is None else mass_normalise(B, masses)
    iso = isolated_dofs(Kt) if Bt is None else isolated_dofs(Kt, Bt)
    active = np.flatnonzero(~iso)
    A = sp.csc_array(Kt[active][:, active])
    norm = _inf_norm(Kt)
    thr = zero_rtol * norm
    m = A.shape[0]
    rng = np.random.default_rng(seed)
    method = _zero_method(zero_method, m)
    wmin = None
    if method == "dense":
        w, v = np.linalg.eigh(A.toarray())
        keep = np.abs(w) <= thr
        basis, n_neg = v[:, keep], int(np.sum(w < -thr))
        wmin = float(w.min())
    else:
        got = None
        if method == "amg":
            known = [s[active] for s, _, _ in null_translations(Kt, None, masses)]
            known = (np.linalg.qr(np.column_stack(known))[0] if known
                     else np.zeros((m, 0)))
            got = _zero_amg(sp.csr_array(A), thr, norm, known,
                            _translation_space(active, masses), rng)
            if got is None:
                warnings.warn("the AMG-LOBPCG zero-mode search did not converge; "
                              "falling back to the sparse LU", RuntimeWarning, stacklevel=2)
                method = "lu"
            else:
                w, v, wmin = got
                keep = np.abs(w) <= thr
                basis = np.hstack([known, v[:, keep]])
                n_neg = int(np.sum(w < -thr))
        if method == "lu":
            w, v = _zero_lu(A, thr, rng)
            keep = np.abs(w) <= thr
            basis, n_neg = v[:, keep], int(np.sum(w < -thr))
        if basis.shape[1]:
            basis, _ = np.linalg.qr(basis)
    lower = 0.0
    if n_neg:
        if wmin is None:
            wl, vl = spla.eigsh(A, k=1, which="SA", v0=rng.standard_normal(m), tol=1e-6)
            wmin = float(wl[0]) - float(np.linalg.norm(A @ vl[:, 0] - wl[0] * vl[:, 0]))
        lower = min(0.0, 1.05 * wmin)
        warnings.warn(f"K has {n_neg} negative eigenvalues below -{thr:.3g} (rad/s)^2: the "
                      "configuration is not a stable equilibrium for this stiffness",
                      RuntimeWarning, stacklevel=2)
    n = Kt.shape[0] // 3
    rattlers = np.flatnonzero(iso.reshape(n, 3).all(axis=1))
    found = null_translations(Kt, Bt, masses)
    trans = [{"axis": "xyz"[ax], "n_spheres": int(sph.size)} for _, ax, sph in found]
    count = int(iso.sum()) + basis.shape[1]
    zm = ZeroModes(count=count, isolated_dofs=int(iso.sum()), rattlers=rattlers,
                   translations=trans, other=count - int(iso.sum()) - len(trans),
                   threshold=float(thr))
    return ZeroSubspace(active=active, basis=basis, zero_modes=zm,
                        upper=_lambda_max(A, norm, seed), norm=norm, lower=lower,
                        method=method)


def _zero_method(zero_method: str, m: int) -> str:
    """The search that runs: ``dense`` below DENSE_ZERO_MAX, else ``lu`` or ``amg``."""
    if m <= DENSE_ZERO_MAX:
        return "dense"
    if zero_method == "auto":
        return "amg" if m >= AMG_MIN_DOFS and have_pyamg() else "lu"
    return zero_method


def have_pyamg() -> bool:
    """Whether the optional pyamg (``zero_method="amg"``; ``pip install ".[large]"``) imports.

    Returns
    -------
    bool
    """
    try:
        import pyamg  # noqa: F401  (optional dependency)
    except ImportError:
        return False
    return True


def jackson_kernel(n_moments: int) -> np.ndarray:
    """Jackson damping factors g_k, k = 0 … N_m − 1 (g_0 = 1).

    Parameters
    ----------
    n_moments : int
        Number of Chebyshev moments N_m.

    Returns
    -------
    ndarray, shape (N_m,)
    """
    n = n_moments + 1
    k = np.arange(n_moments)
    return ((n - k) * np.cos(np.pi * k / n) + np.sin(np.pi * k / n) / np.tan(np.pi / n)) / n


@dataclass(frozen=True)
class StochasticDOS:
    """Estimated cumulative distribution of the nonzero undamped modes.

    Attributes
    ----------
    method : str
        ``kpm`` or ``slq``.
    omega : ndarray, shape (G,)
        Grid of ω0 in rad/s (ascending, from 0 to the spectrum's upper bound).
    cumulative : ndarray, shape (G,)
        Estimated number of nonzero modes with ω_n0 ≤ ω (monotone, 0 … n_modes).
    density : ndarray, shape (G,)
        dN/dω in modes per rad/s.
    stderr : ndarray, shape (G,)
        Statistical standard error of ``cumulative`` (modes).
    n_modes : int
        Number of nonzero modes (exact: 3N − zero modes).
    zero_modes : ZeroModes
        Account of the zero modes (counted apart, not in the DOS).
    n_moments : int
        KPM moments N_m (SLQ: Lanczos steps per vector).
    n_vectors : int
        Random vectors R.
    bounds : tuple of float
        Interval (a, b) in (rad/s)² that holds the spectrum of K̃.
    truncation_error : float
        KPM: max |F_{N_m} − F_{N_m/2}| in modes; SLQ: the mean over vectors of
        the largest Gauss weight × n_modes (Chebyshev–Markov–Stieltjes bound).
    resolution_omega : ndarray, shape (G,)
        KPM: the Jackson width σ_ω at each grid ω (rad/s); SLQ: NaN.
    matvecs : int
        Products of K̃ with a block of R vectors.
    seed : int
        Seed of the random vectors.
    """

    method: str
    omega: np.ndarray
    cumulative: np.ndarray
    density: np.ndarray
    stderr: np.ndarray
    n_modes: int
    zero_modes: ZeroModes
    n_moments: int
    n_vectors: int
    bounds: tuple
    truncation_error: float
    resolution_omega: np.ndarray
    matvecs: int
    seed: int
    extra: dict = field(default_factory=dict)

    def cdf(self, omega0: np.ndarray) -> np.ndarray:
        """Estimated number of nonzero modes with ω_n0 ≤ ω (linear interpolation, rad/s)."""
        return np.interp(np.asarray(omega0, dtype=float), self.omega, self.cumulative)

    def error_bound(self) -> float:
        """Stated bound of max |F_est − F_exact| in modes: 2·truncation + 3·max stderr + 1."""
        return float(2.0 * self.truncation_error + 3.0 * np.max(self.stderr, initial=0.0) + 1.0)

    def summary(self) -> dict:
        """JSON-ready parameters and error estimates."""
        return {"method": self.method, "n_modes": self.n_modes, "n_moments": self.n_moments,
                "n_vectors": self.n_vectors, "seed": self.seed,
                "bounds_omega0_sq": [float(b) for b in self.bounds],
                "truncation_error_modes": self.truncation_error,
                "max_stderr_modes": float(np.max(self.stderr, initial=0.0)),
                "stated_bound_modes": self.error_bound(),
                "stated_bound_fraction": self.error_bound() / max(self.n_modes, 1),
                "median_resolution_rad_s": float(np.nanmedian(self.resolution_omega))
                if np.isfinite(self.resolution_omega).any() else None,
                "matvecs": self.matvecs, **self.extra,
                "meaning": "cumulative = number of nonzero modes with omega0 <= omega; the "
                           "stated bound (2 truncation + 3 stderr + 1 mode) is the tested "
                           "limit of max |F_est - F_exact|"}


class _Operator:
    """K̃ on the active DOFs with the zero subspace projected out: P K̃ P."""

    def __init__(self, A: sp.sparray, Z: np.ndarray):
        self.A = sp.csr_array(A)
        self.Z = Z

    def project(self, X: np.ndarray) -> np.ndarray:
        if self.Z.shape[1]:
            X = X - self.Z @ (self.Z.T @ X)
        return X

    def __matmul__(self, X: np.ndarray) -> np.ndarray:
        return self.project(self.A @ self.project(X))


def _setup(K, masses, B, zero_rtol, seed, zero_method):
    zs = zero_subspace(K, masses, B=B, zero_rtol=zero_rtol, seed=seed, zero_method=zero_method)
    Kt = mass_normalise(K, masses)
    A = Kt[zs.active][:, zs.active]
    op = _Operator(A, zs.basis)
    n_modes = A.shape[0] - zs.basis.shape[1]
    if n_modes < 1:
        raise ValueError("K has no nonzero mode: nothing to estimate")
    return zs, op, n_modes


def _rademacher(rng, m, r, op):
    return op.project(rng.choice(np.array([-1.0, 1.0]), size=(m, r)))


def _grid(upper: float, n_grid: int) -> np.ndarray:
    return np.linspace(0.0, np.sqrt(upper), n_grid)


def kpm_dos(K: sp.sparray, masses: np.ndarray, *, B: sp.sparray | None = None,
            n_moments: int = 256, n_vectors: int = 16, n_grid: int = 2001, seed: int = 0,
            zero_rtol: float = ZERO_RTOL, progress: bool = False,
            zero_method: str = "auto") -> StochasticDOS:
    """Undamped DOS by the kernel polynomial method (Jackson kernel, Rademacher trace).

    Parameters
    ----------
    K : sparse, shape (3N, 3N)
        Stiffness in N/m.
    masses : ndarray, shape (N,)
        Sphere masses in kg.
    B : sparse, optional
        Damping in N/m (isolated DOFs as in the dense route).
    n_moments : int
        Chebyshev moments N_m (even, ≥ 8): resolution σ_λ ≈ h π / N_m.
    n_vectors : int
        Random vectors R (≥ 2): statistical error ∝ R^{-1/2}.
    n_grid : int
        Points of the ω grid.
    seed : int
        Seed of the random vectors (reproducible).
    zero_rtol : float
        Zero-mode threshold (see :mod:`simulate.spectrum.solvers`).
    progress : bool
        tqdm bar over the Chebyshev recursion.
    zero_method : {"auto", "lu", "amg"}
        Search of the zero modes (:func:`zero_subspace`).

    Returns
    -------
    StochasticDOS
        ω in rad/s.
    """
    if n_moments < 8 or n_moments % 2:
        raise ValueError(f"n_moments must be even and >= 8, got {n_moments}")
    if n_vectors < 2:
        raise ValueError(f"n_vectors must be >= 2, got {n_vectors}")
    zs, op, n_modes = _setup(K, masses, B, zero_rtol, seed, zero_method)
    a, b = zs.lower, zs.upper
    lo = a - 0.01 * (b - a)                   # margin: the rescaled spectrum stays in (-1, 1)
    hi = b + 0.01 * (b - a)
    c, h = 0.5 * (lo + hi), 0.5 * (hi - lo)
    rng = np.random.default_rng(seed)
    m = op.A.shape[0]
    v0 = _rademacher(rng, m, n_vectors, op)
    mu = np.zeros((n_moments, n_vectors))
    a0 = v0
    a1 = (op @ a0 - c * a0) / h
    mu[0] = np.einsum("ij,ij->j", a0, a0)
    mu[1] = np.einsum("ij,ij->j", a1, a0)
    half = n_moments // 2
    for k in tqdm(range(1, half), desc="KPM moments", unit="matvec", disable=not progress):
        mu[2 * k] = 2.0 * np.einsum("ij,ij->j", a1, a1) - mu[0]
        a2 = 2.0 * (op @ a1 - c * a1) / h - a0
        mu[2 * k + 1] = 2.0 * np.einsum("ij,ij->j", a2, a1) - mu[1]
        a0, a1 = a1, a2
    ratio = mu / mu[0]                         # per-vector normalised moments
    om = _grid(hi, n_grid)
    x = np.clip((om ** 2 - c) / h, -1.0, 1.0)
    theta = np.arccos(x)

    def cdf_of(nm):
        g = jackson_kernel(nm)
        k = np.arange(1, nm)
        s = np.sin(np.outer(theta, k)) / k                 # (G, nm-1)
        f = (g[0] * (np.pi - theta)[:, None] - 2.0 * s @ (g[1:, None] * ratio[1:nm])) / np.pi
        return n_modes * f                                 # (G, R)

    per_vec = cdf_of(n_moments)
    coarse = cdf_of(n_moments // 2).mean(axis=1)
    cum = per_vec.mean(axis=1)
    se = per_vec.std(axis=1, ddof=1) / np.sqrt(n_vectors)
    g = jackson_kernel(n_moments)
    t = np.cos(np.outer(theta, np.arange(n_moments)))     # T_k(x)
    mean_ratio = ratio.mean(axis=1)
    coef = g * mean_ratio
    coef[1:] *= 2.0
    with np.errstate(divide="ignore", invalid="ignore"):
        rho_x = n_modes * (t @ coef) / (np.pi * np.sqrt(1.0 - x ** 2))
        edge = np.abs(x) < np.cos(np.pi / n_moments)      # the 1/(1-x²)^½ ends: no resolution
        dens = np.where(edge, rho_x * 2.0 * om / h, 0.0)   # dN/dω = ρ_x dx/dλ dλ/dω
        sig_l = h * np.pi / n_moments * np.sqrt(np.maximum(1.0 - x ** 2, 1.0 / n_moments))
        res = np.where(om > 0, sig_l / (2.0 * om), np.sqrt(sig_l))
    cum = np.maximum.accumulate(np.clip(cum, 0.0, n_modes))
    return StochasticDOS(method="kpm", omega=om, cumulative=cum, density=np.maximum(dens, 0.0),
                         stderr=se, n_modes=n_modes, zero_modes=zs.zero_modes,
                         n_moments=n_moments, n_vectors=n_vectors, bounds=(lo, hi),
                         truncation_error=float(np.max(np.abs(cum - coarse))),
                         resolution_omega=res, matvecs=half, seed=seed,
                         extra={"zero_method": zs.method})


def slq_dos(K: sp.sparray, masses: np.ndarray, *, B: sp.sparray | None = None,
            n_steps: int = 100, n_vectors: int = 16, n_grid: int = 2001, seed: int = 0,
            zero_rtol: float = ZERO_RTOL, progress: bool = False,
            zero_method: str = "auto") -> StochasticDOS:
    """Undamped DOS by stochastic Lanczos quadrature (block of R Rademacher vectors).

    Parameters
    ----------
    K, masses, B, n_grid, seed, zero_rtol, progress, zero_method
        As :func:`kpm_dos`.
    n_steps : int
        Lanczos steps per vector m (Gauss nodes), ≥ 2 (capped at the problem size).
    n_vectors : int
        Random vectors R (≥ 2).

    Returns
    -------
    StochasticDOS
        ω in rad/s; ``truncation_error`` is the Chebyshev–Markov–Stieltjes bound
        (largest Gauss weight next to a grid point, mean over vectors, × n_modes).
    """
    if n_steps < 2:
        raise ValueError(f"n_steps must be >= 2, got {n_steps}")
    if n_vectors < 2:
        raise ValueError(f"n_vectors must be >= 2, got {n_vectors}")
    zs, op, n_modes = _setup(K, masses, B, zero_rtol, seed, zero_method)
    rng = np.random.default_rng(seed)
    m = op.A.shape[0]
    steps = min(n_steps, n_modes)
    z = _rademacher(rng, m, n_vectors, op)
    znorm2 = np.einsum("ij,ij->j", z, z)
    q = z / np.sqrt(znorm2)
    q_prev = np.zeros_like(q)
    alpha = np.zeros((steps, n_vectors))
    beta = np.zeros((steps, n_vectors))
    scale = zs.upper
    for j in tqdm(range(steps), desc="Lanczos steps", unit="matvec", disable=not progress):
        w = op @ q
        alpha[j] = np.einsum("ij,ij->j", q, w)
        w -= alpha[j] * q + (beta[j - 1] * q_prev if j else 0.0)
        bj = np.linalg.norm(w, axis=0)
        live = bj > 1e-10 * scale
        beta[j] = np.where(live, bj, 0.0)
        q_prev, q = q, np.where(live, w / np.where(live, bj, 1.0), 0.0)
    om = _grid(zs.upper, n_grid)
    lam = om ** 2
    per_vec = np.zeros((om.size, n_vectors))
    cmsb = np.zeros(n_vectors)
    for r in range(n_vectors):
        T = np.diag(alpha[:, r]) + np.diag(beta[:-1, r], 1) + np.diag(beta[:-1, r], -1)
        nodes, vecs = np.linalg.eigh(T)
        wts = vecs[0] ** 2
        order = np.argsort(nodes)
        nodes, wts = nodes[order], wts[order]
        cw = np.concatenate([[0.0], np.cumsum(wts)])
        per_vec[:, r] = n_modes * cw[np.searchsorted(nodes, lam, side="right")]
        cmsb[r] = wts.max()
    # ratio estimator: vector r carries weight ||z_r||² (Hutchinson), normalised to n_modes
    wv = znorm2 / znorm2.sum()
    cum = per_vec @ wv
    se = np.sqrt(np.sum(wv[None, :] ** 2 * (per_vec - cum[:, None]) ** 2, axis=1)
                 * n_vectors / max(n_vectors - 1, 1))
    dens = np.gradient(cum, om)
    return StochasticDOS(method="slq", omega=om, cumulative=cum, density=np.maximum(dens, 0.0),
                         stderr=se, n_modes=n_modes, zero_modes=zs.zero_modes,
                         n_moments=steps, n_vectors=n_vectors, bounds=(0.0, zs.upper),
                         truncation_error=float(n_modes * cmsb.mean()),
                         resolution_omega=np.full(om.size, np.nan), matvecs=steps, seed=seed,
                         extra={"zero_method": zs.method})


def undamped_dos(K: sp.sparray, masses: np.ndarray, *, method: str = "kpm",
                 **kwargs) -> StochasticDOS:
    """Dispatch to :func:`kpm_dos` (``n_moments``) or :func:`slq_dos` (``n_steps``)."""
    if method == "kpm":
        return kpm_dos(K, masses, **kwargs)
    if method == "slq":
        if "n_moments" in kwargs:
            kwargs["n_steps"] = kwargs.pop("n_moments")
        return slq_dos(K, masses, **kwargs)
    raise ValueError(f"method must be one of {DOS_METHODS}, got {method!r}")


def ks_distance(est: StochasticDOS, omega0_exact: np.ndarray) -> float:
    """Largest difference of the cumulative distributions, in modes.

    Parameters
    ----------
    est : StochasticDOS
    omega0_exact : ndarray
        Exact nonzero ω0 in rad/s (e.g. from :func:`simulate.spectrum.solvers.undamped`).

    Returns
    -------
    float
        max over the grid and just below/at each exact ω0 of |F_est − F_exact|.
    """
    w = np.sort(np.asarray(omega0_exact, dtype=float))
    pts = np.concatenate([est.omega, w, w * (1 - 1e-12)])
    exact = np.searchsorted(w, pts, side="right")
    return float(np.max(np.abs(est.cdf(pts) - exact)))
