"""Non-linear refinement of the pole–residue model with lmfit, and its covariance.

The model of :mod:`invert.poles.model` (poles ω_p, residues A_p, M_∞; pairs
with their conjugate-symmetric partners, overdamped poles on the imaginary
axis) is fitted to M̃(ω) by weighted least squares (Levenberg–Marquardt,
``lmfit.minimize(method="leastsq")``), the real and imaginary parts of
(model − data)/σ as residuals, by variable projection: the poles are lmfit's
parameters and the residues, linear, are solved for at each step (by the corrected
semi-normal equations: a Cholesky factor of the Gram matrix, QR when it is
ill-conditioned). The covariance of the
parameters, (JᵀJ)⁻¹ at the optimum — scaled by the reduced χ² when σ is not
given (lmfit's ``scale_covar``), used as it is when it is — gives 1σ of Re ω_p
and Im ω_p, their 2 × 2 covariance (the error ellipses), 1σ of Re A_p, Im A_p
and of the modal mass m_p = −2 Re(A_p/ω_p) (pair) or a_p/γ_p (axis) by
first-order propagation.

With the same weights on the real and imaginary rows (σ of Re M̃ = σ of Im M̃), the
Gram matrices of the basis and of the derivative columns (AᵀA, AᵀD, DᵀD) come from
partial-fraction sums in O(m n) (:mod:`invert.poles.fractions`; ``FRACTION_SUMS``)
instead of O(m n²) products, the entries that would lose more than four digits summed
directly.

MINPACK is handed the problem reduced to n + 1 rows (n = pole parameters; the
2 × frequencies rows of residual and Jacobian rotated onto the span of [f, J],
``_Reduced``): the same Levenberg–Marquardt iterates, without MINPACK's unblocked QR
of the tall Jacobian at every step.

Parameters are fitted on scaled numbers (ω/ω_ref, M̃/M_ref) and converted back.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import lmfit
import numpy as np
import scipy.linalg as sla

from invert.poles.fractions import combine, flagged_rows, fraction_sums, gram_from_sums
from invert.poles.model import PoleModel

__all__ = ["PoleFit", "refine", "FRACTION_SUMS"]

#: Form the Gram matrices of the variable projection (AᵀA, AᵀD, DᵀD) from partial-fraction
#: sums in O(m n) (:mod:`invert.poles.fractions`) instead of O(m n²) products, when the Re and
#: Im rows have the same weights; False: the direct products everywhere.
FRACTION_SUMS = True
_EPS = float(np.finfo(float).eps)


@dataclass
class PoleFit:
    """The refined model with uncertainties.

    Attributes
    ----------
    model : PoleModel
        Poles (rad/s), residues ((mass unit)·rad/s), M_∞.
    cov_pole : ndarray, shape (n, 2, 2)
        Covariance of (Re ω_p, Im ω_p) in (rad/s)² (axis poles: Re fixed at 0,
        its variance 0).
    sigma_residue : ndarray, shape (n, 2)
        1σ of Re A_p and Im A_p.
    sigma_modal_mass : ndarray, shape (n,)
        1σ of the modal mass (mass unit).
    sigma_constant : float
        1σ of M_∞.
    chi2, redchi : float
        Weighted χ² and χ²/(N − k) at the optimum.
    n_data, n_params : int
        Real data (2 × frequencies) and real parameters.
    success : bool
        lmfit reported success and the covariance exists.
    info : dict
        Function evaluations, message, whether σ was given.
    """

    model: PoleModel
    cov_pole: np.ndarray
    sigma_residue: np.ndarray
    sigma_modal_mass: np.ndarray
    sigma_constant: float
    chi2: float
    redchi: float
    n_data: int
    n_params: int
    success: bool
    info: dict = field(default_factory=dict)

    @property
    def sigma_re(self) -> np.ndarray:
        """1σ of Re ω_p in rad/s."""
        return np.sqrt(np.maximum(self.cov_pole[:, 0, 0], 0.0))

    @property
    def sigma_im(self) -> np.ndarray:
        """1σ of Im ω_p in rad/s."""
        return np.sqrt(np.maximum(self.cov_pole[:, 1, 1], 0.0))


class _Layout:
    """Where each pole's parameters sit in the lmfit vector."""

    def __init__(self, model: PoleModel):
        self.axis = model.axis.copy()
        self.names: list[str] = []
        for j, ax in enumerate(self.axis):
            if ax:
                self.names += [f"g{j}", f"a{j}"]
            else:
                self.names += [f"x{j}", f"y{j}", f"u{j}", f"v{j}"]
        self.names.append("minf")
        self.n = len(self.names)


def _values(params: lmfit.Parameters, lay: _Layout) -> np.ndarray:
    return np.array([params[n].value for n in lay.names])


def _unpack(v: np.ndarray, lay: _Layout):
    p = np.empty(lay.axis.size, complex)
    a = np.empty(lay.axis.size, complex)
    i = 0
    for j, ax in enumerate(lay.axis):
        if ax:
            p[j], a[j] = -1j * v[i], 1j * v[i + 1]
            i += 2
        else:
            p[j], a[j] = v[i] + 1j * v[i + 1], v[i + 2] + 1j * v[i + 3]
            i += 4
    return p, a, v[-1]


def _model_and_jac(v: np.ndarray, lay: _Layout, x: np.ndarray, jac: bool):
    p, a, minf = _unpack(v, lay)
    w = x[:, None]
    ax = lay.axis[None, :]
    d1 = 1.0 / (w - p[None, :])
    d2 = 1.0 / (w + np.conj(p)[None, :])
    terms = np.where(ax, a[None, :] * d1, a[None, :] * d1 - np.conj(a)[None, :] * d2)
    model = minf + terms.sum(axis=1)
    if not jac:
        return model, None
    J = np.empty((x.size, lay.n), complex)
    i = 0
    for j, isax in enumerate(lay.axis):
        if isax:
            # t = i a/(ω + iγ): ∂t/∂γ = a/(ω + iγ)², ∂t/∂a = i/(ω + iγ)
            J[:, i] = a[j].imag * d1[:, j] ** 2
            J[:, i + 1] = 1j * d1[:, j]
            i += 2
        else:
            e1, e2 = d1[:, j], d2[:, j]
            A, Ac = a[j], np.conj(a[j])
            J[:, i] = A * e1 ** 2 + Ac * e2 ** 2
            J[:, i + 1] = 1j * A * e1 ** 2 - 1j * Ac * e2 ** 2
            J[:, i + 2] = e1 - e2
            J[:, i + 3] = 1j * (e1 + e2)
            i += 4
    J[:, -1] = 1.0
    return model, J


def _linear_basis(p: np.ndarray, axis: np.ndarray, x: np.ndarray):
    """Complex basis of the linear parameters (u, v per pair, a per axis pole, M_∞)."""
    d1 = 1.0 / (x[:, None] - p[None, :])
    d2 = 1.0 / (x[:, None] + np.conj(p)[None, :])
    pos = _nonlinear_positions(axis)           # the same layout: 1 per axis pole, 2 per pair
    n_lin = int(np.count_nonzero(axis) + 2 * np.count_nonzero(~axis))
    phi = np.empty((x.size, n_lin + 1), complex)
    phi[:, pos[axis]] = 1j * d1[:, axis]
    phi[:, pos[~axis]] = d1[:, ~axis] - d2[:, ~axis]
    phi[:, pos[~axis] + 1] = 1j * (d1[:, ~axis] + d2[:, ~axis])
    phi[:, -1] = 1.0
    return phi, d1, d2


def _real_basis(p: np.ndarray, axis: np.ndarray, x: np.ndarray):
    """:func:`_linear_basis` as real rows [Re; Im] (2 × frequencies), built in place."""
    m = x.size
    d1 = 1.0 / (x[:, None] - p[None, :])
    d2 = 1.0 / (x[:, None] + np.conj(p)[None, :])
    n_lin = int(np.count_nonzero(axis) + 2 * np.count_nonzero(~axis))
    a = np.empty((2 * m, n_lin + 1))
    if axis.any():
        dm, dp = d1 - d2, d1 + d2
        # u, v of a pair: [Re; Im] of d1 − d2 and of i(d1 + d2); a of an axis pole: of i d1
        _fill_columns(a, axis, dm.real, dm.imag, -dp.imag, dp.real,
                      -d1.imag[:, axis], d1.real[:, axis])
    else:
        # the same numbers written straight into the columns (no temporaries)
        np.subtract(d1.real, d2.real, out=a[:m, 0:-1:2])
        np.subtract(d1.imag, d2.imag, out=a[m:, 0:-1:2])
        vr = a[:m, 1:-1:2]
        np.add(d1.imag, d2.imag, out=vr)
        np.negative(vr, out=vr)
        np.add(d1.real, d2.real, out=a[m:, 1:-1:2])
    a[:m, -1], a[m:, -1] = 1.0, 0.0
    return a, d1, d2


def _fill_columns(out: np.ndarray, axis: np.ndarray, ur, ui, vr, vi, wr, wi) -> None:
    """Write the real rows [Re; Im] of the columns of a model with axis poles into
    ``out`` in the parameter layout (two columns u, v per pair, one w per axis pole,
    in pole order): ``ur``/``ui``, ``vr``/``vi`` (frequencies × poles) the real and
    imaginary rows of each pole's u and v columns (read at the pairs), ``wr``/``wi``
    (frequencies × axis poles) of the axis poles' column. Runs of consecutive pairs are
    written by strided slices, not by index arrays (about 10 × faster for 3000
    frequencies and 50 poles; the same numbers)."""
    m, n = ur.shape[0], axis.size
    j = c = ia = 0
    while j < n:
        if axis[j]:
            out[:m, c], out[m:2 * m, c] = wr[:, ia], wi[:, ia]
            c, j, ia = c + 1, j + 1, ia + 1
            continue
        k = j
        while k < n and not axis[k]:
            k += 1
        e = c + 2 * (k - j)
        out[:m, c:e:2], out[m:2 * m, c:e:2] = ur[:, j:k], ui[:, j:k]
        out[:m, c + 1:e:2], out[m:2 * m, c + 1:e:2] = vr[:, j:k], vi[:, j:k]
        c, j = e, k


def _residues_from_linear(c: np.ndarray, axis: np.ndarray) -> tuple[np.ndarray, float]:
    a = np.empty(axis.size, complex)
    i = 0
    for j, ax in enumerate(axis):
        if ax:
            a[j] = 1j * c[i]
            i += 1
        else:
            a[j] = c[i] + 1j * c[i + 1]
            i += 2
    return a, float(c[-1])


def _poles_from_nonlinear(theta: np.ndarray, axis: np.ndarray) -> np.ndarray:
    p = np.empty(axis.size, complex)
    i = 0
    for j, ax in enumerate(axis):
        if ax:
            p[j] = -1j * theta[i]
            i += 1
        else:
            p[j] = theta[i] + 1j * theta[i + 1]
            i += 2
    return p


class _VarPro:
    """Variable projection (Golub & Pereyra 1973; Kaufman's Jacobian): the residues and
    M_∞ enter linearly and are solved for at every step, only the poles are iterated."""

    def __init__(self, axis, x, h, wr, wi, sums: bool = True):
        self.axis, self.x, self.h = axis, x, h
        self.w = np.concatenate([wr, wi])
        self.hw = np.concatenate([h.real, h.imag]) * self.w
        self._key = None
        # Gram matrices from partial-fraction sums (invert.poles.fractions) when the Re and
        # Im rows have the same weights (then Σ w² (Re φ Re ψ + Im φ Im ψ) = Re Σ w² φ ψ*)
        self.sums = bool(sums) and bool(np.array_equal(wr, wi))
        self.u = wr * wr
        n = axis.size
        pairs = np.nonzero(~axis)[0]
        pos = _nonlinear_positions(axis)
        # fractions: 1/(x − p_j) (all poles), then 1/(x + p_j*) (the pairs' partners)
        self._rows_pair = (pairs, n + np.arange(pairs.size))
        self._pos_pair, self._pos_axis = pos[pairs], pos[axis]
        self._axis_idx = np.nonzero(axis)[0]
        n_cols = int(np.count_nonzero(axis) + 2 * pairs.size)
        # each column of the basis as (fraction, coefficient) × 2: u = d1 − d2, v = i(d1 + d2)
        # of a pair, i d1 (and a 0) of an axis pole
        rows = np.zeros((2, n_cols), int)
        coef = np.zeros((2, n_cols), complex)
        r1, r2 = self._rows_pair
        rows[0, self._pos_pair] = rows[0, self._pos_pair + 1] = r1
        rows[1, self._pos_pair] = rows[1, self._pos_pair + 1] = r2
        coef[0, self._pos_pair], coef[1, self._pos_pair] = 1.0, -1.0
        coef[0, self._pos_pair + 1] = coef[1, self._pos_pair + 1] = 1j
        rows[:, self._pos_axis] = self._axis_idx
        coef[0, self._pos_axis] = 1j
        self._rows, self._ea = rows, coef

    def _solve(self, theta):
        key = theta.tobytes()
        if key == self._key:
            return self._cache
        p = _poles_from_nonlinear(theta, self.axis)
        a, d1, d2 = _real_basis(p, self.axis, self.x)
        a *= self.w[:, None]
        norm = np.sqrt(np.einsum("ij,ij->j", a, a))
        norm[norm == 0] = 1.0
        sums = self._fraction_sums(p, d1, d2) if self.sums else None
        g, self._gerr = (None, None) if sums is None else self._gram_basis(sums, a, norm)
        a /= norm                                   # unit columns, in place
        proj = _Projector(a, g)
        cn = proj.coefficients(self.hw)
        c = cn / norm
        resid = a @ cn - self.hw
        self._key, self._cache = key, (p, d1, d2, proj, c, resid)
        self._sums, self._norm = sums, norm
        return self._cache

    def _fraction_sums(self, p, d1, d2):
        """The fractions' poles, their weighted sums S₁, S₂ and bounds (w_re² weights),
        and d1², d2² (kept for the derivative columns)."""
        pr = self._rows_pair[0]
        d1s, d2s = d1 * d1, d2 * d2
        s1, t1 = fraction_sums(self.u, d1, d1s, poles=p)
        s2, t2 = fraction_sums(self.u, d2, d2s, poles=-np.conj(p))
        f = np.concatenate([p, -np.conj(p[pr])])
        s = np.concatenate([s1, s2[:, pr]], axis=1)
        t = np.concatenate([t1, t2[:, pr]], axis=1)
        return f, s, t, d1s, d2s

    def _gram_basis(self, sums, a, norm):
        """(A/‖A‖)ᵀ(A/‖A‖) of the weighted real basis from the fraction sums; rows whose
        partial-fraction entries lose more than 4 digits taken from ``a`` itself."""
        f, s, t = sums[:3]
        m11, e11 = gram_from_sums(f, s, t, np.conj(f), np.conj(s), t, 1, 1)
        gc, ec = combine(m11, e11, self._rows, self._ea, self._rows, self._ea)
        k = norm.size
        g = np.empty((k, k))
        g[:-1, :-1] = gc.real
        # Re Σ w² φ_i: the M_∞ column
        g[:-1, -1] = g[-1, :-1] = np.einsum("lj,lj->j", self._ea, s[0][self._rows]).real
        g[-1, -1] = norm[-1] ** 2
        err = np.zeros((k, k))
        err[:-1, :-1] = ec
        _fix_rows(g, err, a, a, norm, norm, symmetric=True)
        scale = np.outer(norm, norm)
        g /= scale
        np.fill_diagonal(g, 1.0)
        return g, err / scale

    def residual(self, theta):
        return self._solve(theta)[5]

    def _derivatives(self, theta):
        key = theta.tobytes()
        if key == getattr(self, "_dkey", None):
            return self._dcache
        p, d1, d2, proj, c, _ = self._solve(theta)
        a, _ = _residues_from_linear(c, self.axis)
        ax = self.axis
        m = self.x.size
        # ∂/∂Re ω_p = A d1² + A* d2², ∂/∂Im ω_p = i (A d1² − A* d2²) of a pair;
        # ∂/∂γ of an axis pole (i a/(ω + iγ)) = a d1²; real rows [Re; Im], 1 or 2 columns
        if self._sums is not None:
            d1s, d2s = self._sums[3:5]
            t1 = d1s * a[None, :]
            t2 = d2s * np.conj(a)[None, :]
        else:
            t1 = d1 * d1
            t1 *= a[None, :]
            t2 = d2 * d2
            t2 *= np.conj(a)[None, :]
        s_ = t1 + t2
        t1 -= t2                                  # i × this is ∂/∂Im ω_p
        n_cols = int(np.count_nonzero(ax) + 2 * np.count_nonzero(~ax))
        D = np.empty((2 * m, n_cols))
        if ax.any():
            dg = d1[:, ax] ** 2 * a.imag[None, ax]
            _fill_columns(D, ax, s_.real, s_.imag, -t1.imag, t1.real, dg.real, dg.imag)
        else:
            D[:m, 0::2], D[m:, 0::2] = s_.real, s_.imag
            D[:m, 1::2], D[m:, 1::2] = -t1.imag, t1.real
        D *= self.w[:, None]
        self._dkey, self._dcache = key, D
        return D

    def jacobian(self, theta):
        D = self._derivatives(theta)
        key = theta.tobytes()
        if key == getattr(self, "_xkey", None):
            # (AᵀA)⁻¹AᵀD left by :meth:`gram` at this θ: P D = A X without AᵀD again
            return D - self._solve(theta)[3].a @ self._xcache
        return D - self._solve(theta)[3].project(D)

    def _derivative_coefficients(self, res):
        """Coefficients of the derivative columns on the fractions 1/(x − f)²: A d1² + A* d2²
        and i(A d1² − A* d2²) per pair, a d1² per axis pole (the layout of the basis)."""
        ed = np.zeros(self._ea.shape, complex)
        pos = self._pos_pair
        ap = res[self._rows_pair[0]]
        ed[0, pos], ed[1, pos] = ap, np.conj(ap)
        ed[0, pos + 1], ed[1, pos + 1] = 1j * ap, -1j * np.conj(ap)
        ed[0, self._pos_axis] = res[self._axis_idx].imag
        return ed

    def gram(self, theta):
        """CᵀC for C = [f, J] (residual and Kaufman Jacobian), without forming J: with D the
        weighted derivative columns and P the projector on the basis, fᵀJ = fᵀD and
        JᵀJ = DᵀD − (AᵀD)ᵀ(AᵀA)⁻¹(AᵀD) (one m × n product fewer than J itself; AᵀD and DᵀD
        from the fraction sums when they are used). None when the projector is the QR one
        or the subtraction may lose more than 10⁻⁴ of a diagonal element: with
        X = (AᵀA)⁻¹AᵀD (columns of unit norm in A), the rounding of the Cholesky solve and
        of the products and the error bounds E of the sums' entries change the diagonal
        by at most ε (n ‖X_j‖₁² + 2 √(2m) ‖D_j‖ ‖X_j‖₁) + |X_j|ᵀ E_AA |X_j| + 2 |X_j|ᵀ E_AD,j
        (first order). The test needs only the diagonals, so DᵀD is formed only when it
        passes, and X is kept for :meth:`jacobian` at the same θ (the fall-back then costs
        no second AᵀD)."""
        _, _, _, proj, c, f = self._solve(theta)
        if proj.c is None:
            return None
        D = self._derivatives(theta)
        dd_diag = np.einsum("ij,ij->j", D, D)
        dnorm = np.sqrt(dd_diag)
        sums = self._sums
        if sums is not None:
            # AᵀD from the fraction sums (rows losing > 4 digits directly)
            fr, s, t = sums[:3]
            ed = self._derivative_coefficients(_residues_from_linear(c, self.axis)[0])
            m12, e12 = gram_from_sums(fr, s, t, np.conj(fr), np.conj(s), t, 1, 2)
            gc, ec = combine(m12, e12, self._rows, self._ea, self._rows, ed)
            b = np.empty((gc.shape[0] + 1, gc.shape[1]))
            err = np.zeros(b.shape)
            b[:-1], err[:-1] = gc.real, ec
            b[-1] = np.einsum("lj,lj->j", ed, s[1][self._rows]).real  # Re Σ w² ψ_j (M_∞)
            b /= self._norm[:, None]
            err /= self._norm[:, None]
            _fix_rows(b, err, proj.a, D, np.ones(b.shape[0]), dnorm, symmetric=False)
        else:
            b = proj.a.T @ D
        x = sla.cho_solve(proj.c, b, check_finite=False)
        self._xkey, self._xcache = theta.tobytes(), x
        diag = dd_diag - np.einsum("ij,ij->j", b, x)
        ax = np.abs(x)
        x1 = ax.sum(axis=0)
        lost = _EPS * (x.shape[0] * x1 * x1 + 2.0 * np.sqrt(D.shape[0]) * dnorm * x1)
        if sums is not None:
            lost += np.einsum("ij,ij->j", ax, self._gerr @ ax) + 2.0 * np.einsum(
                "ij,ij->j", ax, err)
        if np.any(diag <= 0) or np.any(lost > 1e-4 * diag):
            return None
        if sums is not None:
            m22, e22 = gram_from_sums(fr, s, t, np.conj(fr), np.conj(s), t, 2, 2)
            gc, ec = combine(m22, e22, self._rows, ed, self._rows, ed)
            dtd = gc.real
            _fix_rows(dtd, ec, D, D, dnorm, dnorm, symmetric=True)
            np.fill_diagonal(dtd, dd_diag)
        else:
            dtd = D.T @ D
        jj = dtd - b.T @ x
        fd = f @ D
        g = np.empty((D.shape[1] + 1, D.shape[1] + 1))
        g[0, 0] = f @ f
        g[0, 1:] = g[1:, 0] = fd
        g[1:, 1:] = jj
        return g


class _Reduced:
    """The same least-squares problem in n + 1 rows instead of 2 × frequencies.

    At each point θ the residual f (m rows) and Kaufman's Jacobian J (m × n) lie in
    the span of the columns of C = [f, J]; with C = Q R (Q: m × (n + 1) orthonormal, its
    first column f/‖f‖), f = Q (‖f‖ e₀) and J = Q R[:, 1:]. MINPACK is handed
    f̃ = ‖f‖ e₀ and J̃ = R[:, 1:]: every quantity its Levenberg–Marquardt step uses
    (‖f‖, JᵀJ, Jᵀf, ‖J p‖, the column norms of J) is the same as for the full problem,
    so the iterates are the same (to rounding), while its own unblocked QR works on
    (n + 1) × n instead of m × n. f̃ needs only ‖f‖, so a trial point that is rejected
    costs no Jacobian. R comes from Cholesky QR twice (two Gram products, BLAS 3), or
    from LAPACK's Householder QR when the scaled Gram matrix is ill-conditioned."""

    def __init__(self, vp: _VarPro, n: int):
        self.vp, self.n = vp, n

    def residual(self, theta: np.ndarray) -> np.ndarray:
        f = self.vp.residual(theta)
        out = np.zeros(self.n + 1)
        out[0] = np.sqrt(f @ f)
        return out

    def jacobian(self, theta: np.ndarray) -> np.ndarray:
        g = self.vp.gram(theta)
        r = None if g is None else _r_from_gram(g)
        if r is None:
            r = _r_factor(np.column_stack([self.vp.residual(theta), self.vp.jacobian(theta)]))
        sgn = np.where(np.diag(r) < 0, -1.0, 1.0)
        return (r * sgn[:, None])[:, 1:]


def _fix_rows(g: np.ndarray, err: np.ndarray, ar: np.ndarray, ac: np.ndarray,
              scale_r: np.ndarray, scale_c: np.ndarray, symmetric: bool) -> int:
    """Recompute in place, as ``ar[:, rows]ᵀ ac``, the rows of a Gram matrix from fraction
    sums whose error bound ``err`` exceeds 10⁴ ε × ``scale_r`` ⊗ ``scale_c`` (and the same
    columns when ``symmetric``), their bounds set to 0 (a direct product's rounding is
    counted apart); returns how many rows."""
    rows = flagged_rows(err, scale_r, scale_c)
    if rows.size:
        g[rows, :] = ar[:, rows].T @ ac
        err[rows, :] = 0.0
        if symmetric:
            g[:, rows] = g[rows, :].T
            err[:, rows] = 0.0
    return int(rows.size)


def _r_from_gram(g: np.ndarray) -> np.ndarray | None:
    """R with RᵀR = g by one Cholesky of the unit-diagonal g, when its factor's diagonal
    spans less than 10³ (else None: :func:`_r_factor` on the matrix itself)."""
    norm = np.sqrt(np.diag(g))
    norm[norm == 0] = 1.0
    try:
        r = sla.cholesky(g / np.outer(norm, norm), lower=False, check_finite=False)
    except np.linalg.LinAlgError:
        return None
    d = np.abs(np.diag(r))
    if not np.all(np.isfinite(d)) or d.min() < 1e-3 * d.max():
        return None
    return r * norm[None, :]


def _r_factor(c: np.ndarray) -> np.ndarray:
    """Upper-triangular R with RᵀR = CᵀC, by Cholesky of the Gram matrix of the unit columns:
    one pass when its factor's diagonal spans less than 10³ (the scaled C then has a
    condition number of about that, and R is exact to ~1e-9 relative), two passes
    (CholeskyQR2) up to 10⁶, else LAPACK's Householder QR."""
    g = c.T @ c
    norm = np.sqrt(np.diag(g))
    norm[norm == 0] = 1.0
    try:
        r1 = sla.cholesky(g / np.outer(norm, norm), lower=False, check_finite=False)
        d = np.abs(np.diag(r1))
        if not np.all(np.isfinite(d)) or d.min() < 1e-6 * d.max():
            raise np.linalg.LinAlgError("ill-conditioned")
        if d.min() >= 1e-3 * d.max():
            # R₁ᵀR₁ = CᵀC to O(ε); R₁ itself is off by O(ε κ²) ≲ 1e-9 relative here
            return r1 * norm[None, :]
        # second pass: Q₁ = C diag(1/norm) R₁⁻¹ is orthonormal to O(ε κ²); its Gram's
        # factor corrects R₁ to working precision
        s1 = sla.solve_triangular(r1, np.eye(norm.size), lower=False, check_finite=False)
        q1 = c @ (s1 / norm[:, None])
        r = sla.cholesky(q1.T @ q1, lower=False, check_finite=False) @ r1
    except np.linalg.LinAlgError:
        return np.linalg.qr(c, mode="r")
    return r * norm[None, :]


def _nonlinear_positions(axis: np.ndarray) -> np.ndarray:
    """Index of each pole's first non-linear parameter (1 per axis pole, 2 per pair)."""
    size = np.where(axis, 1, 2)
    return np.concatenate([[0], np.cumsum(size)[:-1]]).astype(int)


class _Projector:
    """Least squares and the orthogonal projector onto the columns of ``a`` (columns of unit
    norm) by the normal equations: a Cholesky factor of aᵀa (an m × n product, about 10×
    cheaper than a Householder QR with its Q for m ≫ n), the coefficients corrected by one
    step of iterative refinement (the corrected semi-normal equations, Björck 1987). When
    aᵀa is numerically singular (condition above ~1e13) the QR is used instead."""

    def __init__(self, a: np.ndarray, g: np.ndarray | None = None):
        self.a = a
        self.q = None
        if g is None:
            g = a.T @ a
        try:
            self.c = sla.cho_factor(g, lower=False, check_finite=False)
            dg = np.abs(np.diag(self.c[0]))
            if not np.all(np.isfinite(dg)) or dg.min() < 3e-7 * dg.max():
                raise np.linalg.LinAlgError("ill-conditioned")
        except np.linalg.LinAlgError:
            self.c = None
            self.q, self.r = np.linalg.qr(a)

    def coefficients(self, b: np.ndarray) -> np.ndarray:
        if self.q is not None:
            return np.linalg.solve(self.r, self.q.T @ b)
        x = sla.cho_solve(self.c, self.a.T @ b, check_finite=False)
        return x + sla.cho_solve(self.c, self.a.T @ (b - self.a @ x), check_finite=False)

    def project(self, d: np.ndarray) -> np.ndarray:
        if self.q is not None:
            return self.q @ (self.q.T @ d)
        return self.a @ sla.cho_solve(self.c, self.a.T @ d, check_finite=False)


def refine(model: PoleModel, omega: np.ndarray, data: np.ndarray, *,
           sigma_re: np.ndarray | None = None, sigma_im: np.ndarray | None = None,
           max_nfev: int | None = None, ftol: float = 1e-5, xtol: float = 1e-9) -> PoleFit:
    """Refine a pole–residue model by weighted non-linear least squares (lmfit).

    The poles are lmfit's parameters (Re ω_p, Im ω_p per pair, γ_p per axis
    pole); the residues and M_∞, which enter linearly, are solved for at every
    evaluation (variable projection, with Kaufman's Jacobian). The covariance of
    every parameter — poles, residues, M_∞ — is then (JᵀJ)⁻¹ of the full model's
    Jacobian at the optimum (the same optimum and covariance as a fit of all
    parameters at once), times the reduced χ² when σ is not given.

    Parameters
    ----------
    model : PoleModel
        Starting model (rad/s, mass unit), e.g. from vector fitting and clean-up.
    omega : array of float
        Angular frequency in rad/s.
    data : array of complex
        M̃(ω) in the mass unit, e^{-iωt}.
    sigma_re, sigma_im : array of float, optional
        1σ of Re M̃ and Im M̃. When given the covariance is used as it is
        (absolute σ); when not, every point has the same unknown σ and the
        covariance is scaled by the reduced χ².
    max_nfev : int, optional
        Bound on function evaluations (default 100 + 2 × poles; a fit stopped by
        it is reported as not converged).
    ftol, xtol : float
        MINPACK's relative tolerances on χ² and on the poles. ftol = 10⁻⁵ stops
        when χ² changes by less than 10⁻⁵ χ² ≈ 10⁻⁵ × (2 × frequencies), far
        below 1 for any spectrum up to 10⁵ frequencies: statistically nothing.

    Returns
    -------
    PoleFit
    """
    w_ref = float(np.max(omega))
    m_ref = float(np.max(np.abs(data))) or 1.0
    x = np.asarray(omega, dtype=float) / w_ref
    h = np.asarray(data, dtype=complex) / m_ref
    given = sigma_re is not None and sigma_im is not None
    if given:
        sr = np.asarray(sigma_re, dtype=float) / m_ref
        si = np.asarray(sigma_im, dtype=float) / m_ref
    else:
        sr = si = np.ones(x.size)
    wr, wi = 1.0 / sr, 1.0 / si
    axis = model.axis.copy()
    lay = _Layout(model)
    vp = _VarPro(axis, x, h, wr, wi, sums=FRACTION_SUMS)
    params = lmfit.Parameters()
    names = []
    for j, (p, ax) in enumerate(zip(model.poles / w_ref, axis, strict=True)):
        if ax:
            params.add(f"g{j}", value=-p.imag)
            names.append(f"g{j}")
        else:
            params.add(f"x{j}", value=p.real)
            params.add(f"y{j}", value=p.imag)
            names += [f"x{j}", f"y{j}"]

    def theta_of(pars):
        return np.array([pars[n].value for n in names])

    nfev = 100 + 2 * axis.size if max_nfev is None else int(max_nfev)
    if names:
        red = _Reduced(vp, len(names))
        res = lmfit.minimize(lambda pars: red.residual(theta_of(pars)), params,
                             method="leastsq", Dfun=lambda pars: red.jacobian(theta_of(pars)),
                             max_nfev=nfev, ftol=ftol, xtol=xtol)
        theta = theta_of(res.params)
        success, message, n_ev = bool(res.success), str(res.message), int(res.nfev)
    else:
        theta = np.zeros(0)
        success, message, n_ev = True, "no poles: M_inf only", 1
    p, _, _, _, c, resid = vp._solve(theta)
    a, minf = _residues_from_linear(c, axis)
    # the full parameter vector in _Layout's order and the full Jacobian there
    v = np.empty(lay.n)
    i = 0
    for j, ax in enumerate(axis):
        if ax:
            v[i], v[i + 1] = -p[j].imag, a[j].imag
            i += 2
        else:
            v[i:i + 4] = p[j].real, p[j].imag, a[j].real, a[j].imag
            i += 4
    v[-1] = minf
    _, J = _model_and_jac(v, lay, x, True)
    Jw = np.concatenate([J.real * wr[:, None], J.imag * wi[:, None]], axis=0)
    chi2 = float(resid @ resid)
    ndata = 2 * x.size
    redchi = chi2 / max(ndata - lay.n, 1)
    norm = np.linalg.norm(Jw, axis=0)
    norm[norm == 0] = 1.0
    try:
        # the singular values and right vectors of Jw/norm are those of its R factor
        _, sv, vt = np.linalg.svd(_r_factor(Jw / norm), full_matrices=False)
        ok_rank = sv[-1] > 1e-12 * sv[0]
        cov = (vt.T / sv ** 2) @ vt / np.outer(norm, norm)
    except np.linalg.LinAlgError:
        ok_rank, cov = False, np.full((lay.n, lay.n), np.nan)
    if not given:
        cov = cov * redchi
    ok = success and bool(ok_rank)
    n = lay.axis.size
    cov_pole = np.zeros((n, 2, 2))
    sig_res = np.zeros((n, 2))
    sig_mm = np.zeros(n)
    i = 0
    for j, isax in enumerate(lay.axis):
        if isax:
            g, av = v[i], v[i + 1]
            c = cov[i:i + 2, i:i + 2]
            cov_pole[j] = [[0.0, 0.0], [0.0, c[0, 0] * w_ref ** 2]]
            sig_res[j] = [0.0, np.sqrt(max(c[1, 1], 0.0)) * w_ref * m_ref]
            grad = np.array([-av / g ** 2, 1.0 / g])          # m = a/γ (scaled: × m_ref)
            sig_mm[j] = np.sqrt(max(grad @ c @ grad, 0.0)) * m_ref
            i += 2
        else:
            xr, yi, u, vv = v[i:i + 4]
            c = cov[i:i + 4, i:i + 4]
            cov_pole[j] = c[:2, :2] * w_ref ** 2
            sig_res[j] = np.sqrt(np.maximum(np.diag(c)[2:], 0.0)) * w_ref * m_ref
            D = xr * xr + yi * yi
            N = u * xr + vv * yi
            grad = -2.0 * np.array([(u * D - 2 * xr * N) / D ** 2, (vv * D - 2 * yi * N) / D ** 2,
                                    xr / D, yi / D])
            sig_mm[j] = np.sqrt(max(grad @ c @ grad, 0.0)) * m_ref
            i += 4
    sig_c = float(np.sqrt(max(cov[-1, -1], 0.0)) * m_ref) if np.isfinite(cov[-1, -1]) \
        else float("nan")
    out = PoleModel(p * w_ref, a * w_ref * m_ref, float(minf) * m_ref,
                    {"method": "lmfit leastsq"})
    return PoleFit(model=out, cov_pole=cov_pole, sigma_residue=sig_res,
                   sigma_modal_mass=sig_mm, sigma_constant=sig_c, chi2=chi2, redchi=redchi,
                   n_data=ndata, n_params=lay.n, success=ok,
                   info={"nfev": n_ev, "message": message, "sigma_given": bool(given),
                         "full_rank": bool(ok_rank)})
