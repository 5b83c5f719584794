"""Undamped and damped spectra of a contact network (Eqs. 4, 5, 9, 23).

Undamped (Eq. 5 with ξ = 0): ω0² are the eigenvalues of the symmetric
K̃ = M^{-1/2} K M^{-1/2}, found with a symmetric solver (``scipy.linalg.eigh``).

Damped (Eq. 4): the complex ω of [−ω² M − iωξB + K] e = 0 are ω = iλ with λ
the eigenvalues of A of Eq. 23. A is built in mass-normalised form,

    A = [[0, I], [−K̃, −ξB̃]],

which is similar to Eq. 23 (by diag(M^{1/2}, M^{1/2})) and has the same
eigenvalues; its right eigenvectors are (ẽ, λẽ) with ẽ = M^{1/2} e.

Near-zero modes. A mode is "zero" when ω0² ≤ ``ZERO_RTOL`` · ‖K̃‖_∞, i.e.
|ω0| ≤ 1e-5 · ω_ref with ω_ref = ‖K̃‖_∞^{1/2} (‖·‖_∞ the largest absolute row
sum, an upper bound of max ω0²). Damped roots with |ω| ≤ 1e-5 · ω_ref are
"zero" too. They come from

* rattlers and other isolated degrees of freedom: DOFs whose rows of K and B
  are exactly zero (a sphere without contact: 3 DOFs; a sphere touching only
  the floor: its x and y);
* rigid translations of a connected cluster that nothing resists: the free
  slide of the whole packing along the periodic y direction (1 mode), and x
  or z for a cluster touching no x-wall or no floor;
* anything else (floppy modes of under-coordinated spheres, a free rotation
  of a cluster), counted as "other" and reported.

Deflation. The first two kinds are common null vectors of K̃ and B̃ and give
exact double zeros λ = 0 of A (Jordan blocks, which LAPACK would return only
to ~√ε). They are removed before the dense solve — isolated DOFs by dropping
their rows and columns, translations by one Householder reflection each
(O(n²)) — and put back as exact zeros, so every call still returns all 6N
roots, and faster than a bare LAPACK call on the full matrix.

Classification of damped roots (shared rule with :mod:`invert.modes`): zero
as above; overdamped if |Re ω| ≤ ``AXIS_RTOL`` · |ω| (on the negative imaginary
axis; LAPACK returns real λ exactly real); underdamped otherwise.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components
from tqdm.auto import tqdm

from invert.common.units import XI_UNITS
from invert.modes import AXIS_RTOL, OVERDAMPED, UNDERDAMPED, ZERO
from simulate.model.contacts import Contacts
from simulate.spectrum.matrices import mass_diagonal, mass_normalise, stiffness_matrix

#: Undamped zero modes: ω0² ≤ ZERO_RTOL · ‖K̃‖_∞ (so |ω0| ≤ 1e-5 ω_ref).
ZERO_RTOL = 1e-10
#: Damped zero roots: |ω| ≤ ZERO_OMEGA_RTOL · ω_ref.
ZERO_OMEGA_RTOL = float(np.sqrt(ZERO_RTOL))
#: A rigid translation is a null vector when ‖K̃ s‖ ≤ NULL_RTOL · ‖K̃‖_∞ ‖s‖.
NULL_RTOL = 1e-10

XI_FORMS = ("s", "2pi-ms")


def xi_to_seconds(xi: float | Sequence[float] | np.ndarray, xi_form: str = "s") -> np.ndarray:
    """Convert damping parameters to ξ in s.

    Parameters
    ----------
    xi : float or array_like
        ξ in s (``xi_form="s"``) or 2πξ in ms (``xi_form="2pi-ms"``, as the
        paper's Fig. 1 legend quotes it beside f in kHz), or in any other unit of
        :data:`invert.common.units.XI_UNITS` (``ms``, ``2pi-us``, ...).
    xi_form : str
        How ``xi`` is given (a key of :data:`invert.common.units.XI_UNITS`).

    Returns
    -------
    ndarray of float
        ξ in s (finite, >= 0).
    """
    arr = np.atleast_1d(np.asarray(xi, dtype=float))
    if xi_form == "s":
        out = arr.copy()
    elif xi_form == "2pi-ms":
        out = arr * 1e-3 / (2.0 * np.pi)
    elif xi_form in XI_UNITS:
        out = arr * XI_UNITS[xi_form]
    else:
        raise ValueError(f"xi_form must be one of {XI_FORMS} or another unit of "
                         f"invert.common.units.XI_UNITS, got {xi_form!r}")
    bad = np.flatnonzero(~np.isfinite(out) | (out < 0))
    if bad.size:
        raise ValueError(f"xi[{bad[0]}] = {arr[bad[0]]} ({xi_form}) must be finite and >= 0")
    return out


def _inf_norm(mat: sp.sparray) -> float:
    """Largest absolute row sum of a sparse matrix."""
    return float(np.max(np.abs(mat).sum(axis=1), initial=0.0))


def isolated_dofs(*mats: sp.sparray) -> np.ndarray:
    """Boolean mask of the DOFs whose rows are exactly zero in every matrix given.

    Parameters
    ----------
    *mats : sparse, shape (n, n)
        K, B (any unit).

    Returns
    -------
    ndarray of bool, shape (n,)
    """
    n = mats[0].shape[0]
    used = np.zeros(n, dtype=bool)
    for m in mats:
        coo = sp.coo_array(m)
        used[coo.row[coo.data != 0]] = True
    return ~used


def null_translations(Kt: sp.sparray, Bt: sp.sparray | None, masses: np.ndarray,
                      *, rtol: float = NULL_RTOL) -> list[tuple[np.ndarray, int, np.ndarray]]:
    """Rigid translations of connected clusters that are null vectors of K̃ (and B̃).

    Parameters
    ----------
    Kt, Bt : sparse, shape (3N, 3N)
        Mass-normalised K̃ and B̃ in (rad/s)² (``Bt`` may be None).
    masses : ndarray, shape (N,)
        Sphere masses in kg.
    rtol : float
        Acceptance: ‖K̃ s‖ ≤ rtol · ‖K̃‖_∞ ‖s‖ (and the same for B̃).

    Returns
    -------
    list of (vector, axis, spheres)
        Unit mass-weighted vectors s̃ = M^{1/2} t/‖M^{1/2} t‖ (t a unit translation
        along ``axis`` of the spheres ``spheres`` that it moves), one per null translation;
        clusters are the connected components of the sphere–sphere contacts
        among spheres that have any contact; isolated DOFs are left out of t
        (they are deflated separately). Mutually orthogonal.
    """
    n3 = Kt.shape[0]
    n = n3 // 3
    mats = [Kt] if Bt is None else [Kt, Bt]
    iso = isolated_dofs(*mats).reshape(n, 3)
    active_sph = ~iso.all(axis=1)
    coo = sp.coo_array(Kt + (Bt if Bt is not None else 0 * Kt))
    keep = coo.data != 0
    r, c = coo.row[keep] // 3, coo.col[keep] // 3
    adj = sp.coo_array((np.ones(r.size), (r, c)), shape=(n, n))
    _, labels = connected_components(adj, directed=False)
    sqrt_m3 = np.sqrt(mass_diagonal(masses))
    norms = [max(_inf_norm(m), np.finfo(float).tiny) for m in mats]
    out = []
    for lab in np.unique(labels[active_sph]):
        spheres = np.flatnonzero((labels == lab) & active_sph)
        for axis in range(3):
            t = np.zeros((n, 3))
            t[spheres, axis] = 1.0
            t[iso] = 0.0                 # isolated DOFs are deflated on their own
            if not t.any():
                continue
            s = sqrt_m3 * t.ravel()
            s /= np.linalg.norm(s)
            if all(np.linalg.norm(m @ s) <= rtol * nm for m, nm in zip(mats, norms, strict=True)):
                out.append((s, axis, np.flatnonzero(t[:, axis])))
    return out


@dataclass(frozen=True)
class ZeroModes:
    """What the near-zero undamped modes are.

    Attributes
    ----------
    count : int
        Number of zero modes (ω0² ≤ threshold).
    isolated_dofs : int
        DOFs with zero rows in K (and B): rattlers give 3 each.
    rattlers : ndarray of int
        Spheres with no contact at all.
    translations : list of dict
        Null rigid translations: ``{"axis": "x"|"y"|"z", "n_spheres": int}``
        (the free slide along periodic y is one of them).
    other : int
        ``count − isolated_dofs − len(translations)``: floppy modes of
        under-coordinated spheres or free rotations; > 0 only for packings
        with such defects (negative would mean a translation was counted
        that the threshold missed).
    threshold : float
        The ω0² threshold in (rad/s)².
    other_spheres : list of dict
        With eigenvectors: the spheres carrying the "other" zero modes,
        ``{"sphere": i, "weight": w, "sphere_neighbours": c}``, w the share of the
        other modes' squared amplitude on sphere i (listed if w ≥ 5 %).
    """

    count: int
    isolated_dofs: int
    rattlers: np.ndarray
    translations: list
    other: int
    threshold: float
    other_spheres: list = field(default_factory=list)

    def explain(self) -> str:
        """One-line human-readable account of the zero modes."""
        tr = ", ".join(f"{t['axis']}-slide of {t['n_spheres']} spheres" for t in self.translations)
        return (f"{self.count} near-zero modes (omega0^2 <= {self.threshold:.3g} (rad/s)^2): "
                f"{self.isolated_dofs} isolated DOFs ({self.rattlers.size} rattlers x 3 + "
                f"{self.isolated_dofs - 3 * self.rattlers.size} single DOFs), "
                f"{len(self.translations)} free translations ({tr or 'none'}), "
                f"{self.other} other"
                + (" (on spheres " + ", ".join(str(o["sphere"]) for o in self.other_spheres)
                   + ": under-coordinated)" if self.other_spheres else ""))

    def to_dict(self) -> dict:
        """JSON-ready summary."""
        return {"count": self.count, "isolated_dofs": self.isolated_dofs,
                "rattlers": [int(r) for r in self.rattlers], "translations": self.translations,
                "other": self.other, "other_spheres": self.other_spheres,
                "threshold_omega0_sq": self.threshold, "explanation": self.explain()}


@dataclass(frozen=True)
class UndampedSpectrum:
    """Undamped frequencies of K̃ (Eq. 5 with ξ = 0).

    Attributes
    ----------
    omega0 : ndarray, shape (3N,)
        ω0 in rad/s, ascending (sqrt of max(ω0², 0)).
    omega0_sq : ndarray, shape (3N,)
        Eigenvalues ω0² of K̃ in (rad/s)², ascending (tiny negatives kept).
    vectors : ndarray, shape (3N, 3N), or None
        Orthonormal eigenvectors ẽ (columns), mass-normalised coordinates.
    zero : ndarray of bool, shape (3N,)
        Near-zero modes (not counted in any DOS).
    omega_ref : float
        ‖K̃‖_∞^{1/2} in rad/s, the scale of the zero thresholds.
    zero_modes : ZeroModes
        Account of the zero modes.
    """

    omega0: np.ndarray
    omega0_sq: np.ndarray
    vectors: np.ndarray | None
    zero: np.ndarray
    omega_ref: float
    zero_modes: ZeroModes

    @property
    def nonzero(self) -> np.ndarray:
        """Indices of the modes that count (not near-zero)."""
        return np.flatnonzero(~self.zero)


def undamped(K: sp.sparray, masses: np.ndarray, *, B: sp.sparray | None = None,
             vectors: bool = False, zero_rtol: float = ZERO_RTOL) -> UndampedSpectrum:
    """Undamped spectrum: eigenvalues (and vectors) of K̃ = M^{-1/2} K M^{-1/2}.

    Parameters
    ----------
    K : sparse, shape (3N, 3N)
        Stiffness matrix in N/m.
    masses : array_like, shape (N,)
        Sphere masses in kg.
    B : sparse, optional
        Damping matrix (N/m); only used to tell which zero modes are also null
        for B.
    vectors : bool
        Also return the eigenvectors (costs ~3× more).
    zero_rtol : float
        Zero modes: ω0² ≤ zero_rtol · ‖K̃‖_∞.

    Returns
    -------
    UndampedSpectrum
        ω0 in rad/s.
    """
    Kt = mass_normalise(K, masses)
    dense = np.asarray(Kt.toarray(), order="F")
    if not np.allclose(dense, dense.T, rtol=1e-10, atol=1e-12 * np.abs(dense).max(initial=1.0)):
        raise ValueError("K is not symmetric")
    if vectors:
        w, v = sla.eigh(dense, overwrite_a=True, check_finite=False, driver="evd")
    else:
        w = sla.eigh(dense, eigvals_only=True, overwrite_a=True, check_finite=False)
        v = None
    norm = _inf_norm(Kt)
    threshold = zero_rtol * norm
    zero = np.abs(w) <= threshold
    if np.any(w < -threshold):
        warnings.warn(f"K has {int(np.sum(w < -threshold))} negative eigenvalues below "
                      f"-{threshold:.3g} (rad/s)^2: the configuration is not a stable "
                      "equilibrium for this stiffness", RuntimeWarning, stacklevel=2)
    Bt = None if B is None else mass_normalise(B, masses)
    iso = isolated_dofs(Kt) if Bt is None else isolated_dofs(Kt, Bt)
    n = Kt.shape[0] // 3
    rattlers = np.flatnonzero(iso.reshape(n, 3).all(axis=1))
    found = null_translations(Kt, Bt, masses)
    trans = [{"axis": "xyz"[ax], "n_spheres": int(sph.size)} for _, ax, sph in found]
    other = int(zero.sum()) - int(iso.sum()) - len(trans)
    other_spheres = []
    if v is not None and other > 0:
        # the zero subspace minus the isolated DOFs and the translations
        z = v[:, zero].copy()
        z[iso] = 0.0
        for s_vec, _, _ in found:
            z -= np.outer(s_vec, s_vec @ z)
        weight = (z ** 2).reshape(n, 3, -1).sum(axis=(1, 2))
        weight /= max(weight.sum(), np.finfo(float).tiny)
        ncont = np.zeros(n, dtype=int)
        coo = sp.coo_array(K)
        off = (coo.row // 3 != coo.col // 3) & (coo.data != 0)
        pairs = set(zip((coo.row[off] // 3).tolist(), (coo.col[off] // 3).tolist(),
                        strict=True))
        for a, _ in pairs:
            ncont[a] += 1
        for i in np.argsort(weight)[::-1]:
            if weight[i] < 0.05:
                break
            other_spheres.append({"sphere": int(i), "weight": float(weight[i]),
                                  "sphere_neighbours": int(ncont[i])})
    zm = ZeroModes(count=int(zero.sum()), isolated_dofs=int(iso.sum()), rattlers=rattlers,
                   translations=trans, other=other, threshold=float(threshold),
                   other_spheres=other_spheres)
    return UndampedSpectrum(omega0=np.sqrt(np.maximum(w, 0.0)), omega0_sq=w, vectors=v,
                            zero=zero, omega_ref=float(np.sqrt(norm)), zero_modes=zm)


def classify_roots(omega: np.ndarray, zero_atol: float, *,
                   axis_rtol: float = AXIS_RTOL) -> np.ndarray:
    """Class of each damped root: ``zero``, ``overdamped`` or ``underdamped``.

    Parameters
    ----------
    omega : ndarray of complex
        Roots in rad/s (e^{-iωt}).
    zero_atol : float
        |ω| ≤ zero_atol (rad/s) is a zero root.
    axis_rtol : float
        |Re ω| ≤ axis_rtol · |ω| is on the imaginary axis (overdamped).

    Returns
    -------
    ndarray of str (object)
    """
    absw = np.abs(omega)
    on_axis = np.abs(omega.real) <= axis_rtol * absw
    return np.where(absw <= zero_atol, ZERO,
                    np.where(on_axis, OVERDAMPED, UNDERDAMPED)).astype(object)


@dataclass(frozen=True)
class DampedSpectrum:
    """All 6N complex frequencies at one ξ (Eq. 23, ω = iλ).

    Attributes
    ----------
    xi : float
        ξ in s.
    omega : ndarray of complex, shape (6N,)
        Roots in rad/s, e^{-iωt} convention (Im ω ≤ 0), sorted by |ω| then
        by decreasing Re ω (the 4th-quadrant member of a pair first).
    cls : ndarray of str, shape (6N,)
        ``underdamped``, ``overdamped`` or ``zero``.
    vectors : ndarray of complex, shape (3N, 6N), or None
        Displacement part ẽ (mass-normalised, unit norm) of each root's
        eigenvector, when asked for.
    zero_atol : float
        Zero threshold used, rad/s.
    n_deflated : int
        Roots put back as exact zeros by deflation (2 per deflated DOF).
    """

    xi: float
    omega: np.ndarray
    cls: np.ndarray
    vectors: np.ndarray | None
    zero_atol: float
    n_deflated: int

    def counts(self) -> dict[str, int]:
        """Number of roots per class."""
        return {c: int(np.sum(self.cls == c)) for c in (UNDERDAMPED, OVERDAMPED, ZERO)}

    def measured(self, all_roots: bool = False) -> np.ndarray:
        """Indices of the roots an experiment would list.

        Parameters
        ----------
        all_roots : bool
            Return all 6N roots instead.

        Returns
        -------
        ndarray of int
            The 4th-quadrant member of each underdamped pair (Re ω > 0) and
            every overdamped root; zero roots left out.
        """
        if all_roots:
            return np.arange(self.omega.size)
        keep = ((self.cls == UNDERDAMPED) & (self.omega.real > 0)) | (self.cls == OVERDAMPED)
        return np.flatnonzero(keep)


@dataclass
class DampedSolver:
    """Damped spectra of one (K, B, M) at any ξ, prepared once.

    Build with :meth:`from_matrices`. The dense mass-normalised K̃ and B̃ are
    kept with isolated DOFs and null translations deflated (module docstring).

    Attributes
    ----------
    n_dof : int
        3N.
    Kd, Bd : ndarray, shape (m, m)
        Deflated dense K̃, B̃ in (rad/s)², Fortran order.
    active : ndarray of int
        DOFs kept before the Householder deflation.
    reflectors : list of (v, k)
        Householder vectors and the deleted coordinate, in order applied.
    null_vectors : list of ndarray
        The deflated null vectors (3N, mass-weighted) — isolated DOFs are
        unit vectors — one per deflated DOF.
    omega_ref : float
        ‖K̃‖_∞^{1/2} in rad/s.
    """

    n_dof: int
    Kd: np.ndarray
    Bd: np.ndarray
    active: np.ndarray
    reflectors: list = field(default_factory=list)
    null_vectors: list = field(default_factory=list)
    omega_ref: float = 1.0

    @classmethod
    def from_matrices(cls, K: sp.sparray, B: sp.sparray, masses: np.ndarray, *,
                      deflate: bool = True) -> DampedSolver:
        """Prepare the solver.

        Parameters
        ----------
        K, B : sparse, shape (3N, 3N)
            Stiffness and damping in N/m.
        masses : array_like, shape (N,)
            Sphere masses in kg.
        deflate : bool
            Remove isolated DOFs and null translations (exact zeros put back).

        Returns
        -------
        DampedSolver
        """
        if K.shape != B.shape:
            raise ValueError(f"K {K.shape} and B {B.shape} differ in shape")
        Kt = mass_normalise(K, masses)
        Bt = mass_normalise(B, masses)
        n3 = Kt.shape[0]
        omega_ref = float(np.sqrt(max(_inf_norm(Kt), np.finfo(float).tiny)))
        if not deflate:
            return cls(n_dof=n3, Kd=np.asarray(Kt.toarray(), order="F"),
                       Bd=np.asarray(Bt.toarray(), order="F"), active=np.arange(n3),
                       omega_ref=omega_ref)
        iso = isolated_dofs(Kt, Bt)
        active = np.flatnonzero(~iso)
        nulls = [np.eye(1, n3, d).ravel() for d in np.flatnonzero(iso)]
        Kd = np.asarray(Kt[active][:, active].toarray(), order="F")
        Bd = np.asarray(Bt[active][:, active].toarray(), order="F")
        reflectors = []
        trans = [s for s, _, _ in null_translations(Kt, Bt, masses)]
        zs = [s[active] for s in trans]
        for q in range(len(zs)):
            z = zs[q]
            k = int(np.argmax(np.abs(z)))
            alpha = -np.copysign(np.linalg.norm(z), z[k])
            v = z.copy()
            v[k] -= alpha
            v /= np.linalg.norm(v)
            for mat in (Kd, Bd):
                w = mat @ v
                p = 2.0 * w - 2.0 * (v @ w) * v
                mat -= np.outer(v, p)
                mat -= np.outer(p, v)
            keep = np.arange(Kd.shape[0]) != k
            Kd = np.asarray(Kd[np.ix_(keep, keep)], order="F")
            Bd = np.asarray(Bd[np.ix_(keep, keep)], order="F")
            for r in range(q + 1, len(zs)):
                zr = zs[r] - 2.0 * (v @ zs[r]) * v
                zs[r] = zr[keep]
            reflectors.append((v, k))
        nulls += trans
        return cls(n_dof=n3, Kd=Kd, Bd=Bd, active=active, reflectors=reflectors,
                   null_vectors=nulls, omega_ref=omega_ref)

    @property
    def size(self) -> int:
        """Size m of the deflated problem (the dense A is 2m × 2m)."""
        return int(self.Kd.shape[0])

    def companion(self, xi: float) -> np.ndarray:
        """The deflated mass-normalised A = [[0, I], [−K̃, −ξB̃]] (Fortran order).

        Parameters
        ----------
        xi : float
            ξ in s.

        Returns
        -------
        ndarray, shape (2m, 2m)
            A in rad/s (its eigenvalues are λ = −iω).
        """
        m = self.size
        A = np.zeros((2 * m, 2 * m), order="F")
        idx = np.arange(m)
        A[idx, idx + m] = 1.0
        np.negative(self.Kd, out=A[m:, :m])
        np.multiply(self.Bd, -float(xi), out=A[m:, m:])
        return A

    def _expand(self, y: np.ndarray) -> np.ndarray:
        """Map displacement vectors of the deflated problem back to all 3N DOFs."""
        x = y
        for v, k in reversed(self.reflectors):
            x = np.insert(x, k, 0.0, axis=0)
            x = x - 2.0 * np.outer(v, v @ x)
        full = np.zeros((self.n_dof, y.shape[1]), dtype=y.dtype)
        full[self.active] = x
        return full

    def solve(self, xi: float, *, vectors: bool = False) -> DampedSpectrum:
        """All 6N complex frequencies at one ξ.

        Parameters
        ----------
        xi : float
            ξ in s (>= 0).
        vectors : bool
            Also compute eigenvectors (``scipy.linalg.eig``, ~2-4× slower).

        Returns
        -------
        DampedSpectrum
            ω in rad/s.
        """
        if not np.isfinite(xi) or xi < 0:
            raise ValueError(f"xi = {xi!r} s must be finite and >= 0")
        A = self.companion(xi)
        m = self.size
        if vectors:
            lam, vr = sla.eig(A, overwrite_a=True, check_finite=False)
            y = vr[:m]
        else:
            lam = sla.eigvals(A, overwrite_a=True, check_finite=False)
        del A
        n_null = len(self.null_vectors)
        omega = np.concatenate([1j * lam, np.zeros(2 * n_null, dtype=complex)])
        vecs = None
        if vectors:
            x = self._expand(y)
            z = np.zeros((self.n_dof, 2 * n_null), dtype=complex)
            for q, s in enumerate(self.null_vectors):
                z[:, 2 * q] = s
                z[:, 2 * q + 1] = s
            vecs = np.concatenate([x, z], axis=1)
            vecs /= np.linalg.norm(vecs, axis=0, keepdims=True)
        order = np.lexsort((-omega.real, np.abs(omega)))
        omega = omega[order]
        if vecs is not None:
            vecs = vecs[:, order]
        zero_atol = ZERO_OMEGA_RTOL * self.omega_ref
        return DampedSpectrum(xi=float(xi), omega=omega, cls=classify_roots(omega, zero_atol),
                              vectors=vecs, zero_atol=zero_atol, n_deflated=2 * n_null)


def damped(K: sp.sparray, B: sp.sparray, masses: np.ndarray, xi: float | Sequence[float], *,
           xi_form: str = "s", vectors: bool = False, deflate: bool = True,
           progress: bool = False) -> list[DampedSpectrum]:
    """All 6N complex frequencies at each ξ of a list (Eqs. 4, 23).

    Parameters
    ----------
    K, B : sparse, shape (3N, 3N)
        Stiffness and damping in N/m.
    masses : array_like, shape (N,)
        Sphere masses in kg.
    xi : float or sequence of float
        Damping parameters, in s or as 2πξ in ms (``xi_form``).
    xi_form : {"s", "2pi-ms"}
        Unit of ``xi``.
    vectors : bool
        Also return eigenvectors.
    deflate : bool
        Deflate exact zero modes (see :class:`DampedSolver`).
    progress : bool
        Show a tqdm progress bar over ξ.

    Returns
    -------
    list of DampedSpectrum
        One per ξ, ω in rad/s.
    """
    xis = xi_to_seconds(xi, xi_form)
    solver = DampedSolver.from_matrices(K, B, masses, deflate=deflate)
    return [solver.solve(x, vectors=vectors)
            for x in tqdm(xis, desc="damped spectra", unit="xi", leave=False, disable=not progress)]


@dataclass(frozen=True)
class PrestressEffect:
    """Effect of the full Hessian's pre-stress term on ω0.

    Attributes
    ----------
    omega0_paper, omega0_full : ndarray, shape (3N,)
        Sorted ω0 (rad/s) with K of Eq. 21 and with the full Hessian.
    relative_change : ndarray
        (ω0_full − ω0_paper) / ω0_paper over the modes that are nonzero in
        the paper's form, matched by rank (the pre-stress term is negative
        semidefinite for repulsive contacts, so by Weyl's inequality every
        ranked ω0 can only decrease).
    """

    omega0_paper: np.ndarray
    omega0_full: np.ndarray
    relative_change: np.ndarray

    def summary(self) -> dict[str, float]:
        """max, median and rms of |relative change| (dimensionless)."""
        a = np.abs(self.relative_change)
        if a.size == 0:
            return {"max_abs": 0.0, "median_abs": 0.0, "rms": 0.0}
        return {"max_abs": float(a.max()), "median_abs": float(np.median(a)),
                "rms": float(np.sqrt(np.mean(a ** 2)))}


def prestress_effect(contacts: Contacts, masses: np.ndarray) -> PrestressEffect:
    """Relative change of every ω0 when the pre-stress term −(F/r)(I − n̂n̂) is added.

    Parameters
    ----------
    contacts : Contacts
        Contact list (force in N, distance in m).
    masses : array_like, shape (N,)
        Sphere masses in kg.

    Returns
    -------
    PrestressEffect
    """
    n = np.asarray(masses).size
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        paper = undamped(stiffness_matrix(contacts, n), masses)
        full = undamped(stiffness_matrix(contacts, n, full_hessian=True), masses)
    nz = ~paper.zero
    rel = (full.omega0[nz] - paper.omega0[nz]) / paper.omega0[nz]
    return PrestressEffect(omega0_paper=paper.omega0, omega0_full=full.omega0,
                           relative_change=rel)
