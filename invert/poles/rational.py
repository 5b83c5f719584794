"""Starting poles of M̃(ω): vector fitting and the AAA rational approximation.

Two standard routes from samples of a rational function to its poles:

* **Vector fitting** (Gustavsen & Semlyen, IEEE Trans. Power Delivery 14, 1052
  (1999), in its relaxed form, Gustavsen, ibid. 21, 1587 (2006)): starting from
  trial poles, a linear least-squares problem for a scaling function σ(s) is
  solved and the zeros of σ become the next poles; a final linear least-squares
  problem gives the residues. It works in s = −iω on the real-system form of
  :mod:`invert.poles.model` (conjugate pairs and real poles, i.e. the pairs
  ω_p, −ω_p* and the overdamped roots on the imaginary axis of ω), so the
  conjugate symmetry M̃(−ω*) = M̃(ω)* holds exactly at every step.
* **AAA** (Nakatsukasa, Sète & Trefethen, SIAM J. Sci. Comput. 40, A1494
  (2018); :class:`scipy.interpolate.AAA`, scipy ≥ 1.15): a barycentric
  rational interpolant whose order grows until it fits to a tolerance; its
  poles, residues and zeros are returned for the clean-up of
  :mod:`invert.poles.cleanup` (Froissart doublets are pole–zero pairs). It is
  run on the data and their mirror image M̃(−ω) = M̃(ω)*, so that the partners
  −ω_p* are fitted too.

Both work on scaled numbers (ω/ω_ref, M̃/M_ref) and return a
:class:`~invert.poles.model.PoleModel` in rad/s and the mass unit.
"""

from __future__ import annotations

import warnings

import numpy as np
import scipy.linalg as sla

from invert.poles.fractions import combine, flagged_rows, gram_from_sums, sum_bounds
from invert.poles.model import PoleModel, from_laplace, to_laplace

__all__ = ["initial_poles", "vector_fit", "aaa_poles", "linear_residues", "HAVE_AAA",
           "FRACTION_SUMS", "SEMINORMAL_RESIDUES"]

#: ``fast`` vector fitting forms its normal equations from partial-fraction sums in O(m n)
#: (:mod:`invert.poles.fractions`) instead of the O(m n²) product; False: the product.
FRACTION_SUMS = True
#: :func:`linear_residues` by the corrected semi-normal equations (QR when ill-conditioned);
#: False: QR always.
SEMINORMAL_RESIDUES = True

try:  # scipy >= 1.15
    from scipy.interpolate import AAA as _AAA
    HAVE_AAA = True
except ImportError:  # pragma: no cover - older scipy
    _AAA = None
    HAVE_AAA = False


def initial_poles(omega: np.ndarray, n_pairs: int, *, damping: float = 0.01) -> np.ndarray:
    """Trial poles for vector fitting: pairs spread evenly over the band.

    Parameters
    ----------
    omega : array of float
        The measured angular frequencies in rad/s.
    n_pairs : int
        Number of underdamped pairs (≥ 1).
    damping : float
        −Im ω_p / Re ω_p of the trial poles (dimensionless).

    Returns
    -------
    ndarray of complex, shape (n_pairs,)
        ω_p in rad/s, 4th quadrant.
    """
    lo, hi = float(np.min(omega)), float(np.max(omega))
    lo = max(lo, hi / (10.0 * max(omega.size, 1)))
    re = np.linspace(lo, hi, int(n_pairs) + 2)[1:-1] if n_pairs > 1 else np.array(
        [0.5 * (lo + hi)])
    return re - 1j * damping * re


def _basis(s: np.ndarray, q_real: np.ndarray, q_pair: np.ndarray) -> np.ndarray:
    """Complex basis of the real-coefficient form, shape (k, n_real + 2 n_pair)."""
    cols = []
    if q_real.size:
        cols.append(1.0 / (s[:, None] - q_real[None, :]))
    if q_pair.size:
        d1 = 1.0 / (s[:, None] - q_pair[None, :])
        d2 = 1.0 / (s[:, None] - np.conj(q_pair)[None, :])
        both = np.empty((s.size, 2 * q_pair.size), dtype=complex)
        both[:, 0::2] = d1 + d2
        both[:, 1::2] = 1j * (d1 - d2)
        cols.append(both)
    if not cols:
        return np.zeros((s.size, 0), dtype=complex)
    return np.concatenate(cols, axis=1)


def _real_stack(a: np.ndarray) -> np.ndarray:
    return np.concatenate([a.real, a.imag], axis=0)


def _lstsq(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Least squares with column scaling (QR with pivoting)."""
    norm = np.linalg.norm(a, axis=0)
    norm[norm == 0] = 1.0
    x = sla.lstsq(a / norm, b, lapack_driver="gelsy", check_finite=False)[0]
    return x / norm


def _normal_lstsq(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Least squares by the normal equations with column scaling (Cholesky; 4x cheaper
    than QR); falls back to QR when the Gram matrix is not numerically positive definite."""
    norm = np.linalg.norm(a, axis=0)
    norm[norm == 0] = 1.0
    an = a / norm
    g = an.T @ an
    try:
        c = sla.cho_factor(g, check_finite=False)
        x = sla.cho_solve(c, an.T @ b, check_finite=False)
    except np.linalg.LinAlgError:
        return _lstsq(a, b)
    if not np.all(np.isfinite(x)):
        return _lstsq(a, b)
    return x / norm


def _fraction_basis(x: np.ndarray, q_real: np.ndarray, q_pair: np.ndarray):
    """:func:`_basis` at s = −ix written through the fractions 1/(x − f), f = iq over the real
    poles, the pair poles and their conjugates (1/(s − q) = i/(x − iq)): the basis, the
    fractions' poles and values, and each column as (fraction, coefficient) × 2."""
    nr, npr = q_real.size, q_pair.size
    f = 1j * np.concatenate([q_real, q_pair, np.conj(q_pair)])
    d = 1.0 / (x[:, None] - f[None, :])
    nb = nr + 2 * npr
    rows = np.zeros((2, nb), int)
    coef = np.zeros((2, nb), complex)
    rows[:, :nr] = np.arange(nr)
    coef[0, :nr] = 1j
    j = np.arange(npr)
    rows[0, nr::2] = rows[0, nr + 1::2] = nr + j
    rows[1, nr::2] = rows[1, nr + 1::2] = nr + npr + j
    coef[0, nr::2] = coef[1, nr::2] = 1j                      # d1 + d2
    coef[0, nr + 1::2], coef[1, nr + 1::2] = -1.0, 1.0        # i (d1 − d2)
    phi = np.empty((x.size, nb), complex)
    phi[:, :nr] = 1j * d[:, :nr]
    d1, d2 = d[:, nr:nr + npr], d[:, nr + npr:]
    phi[:, nr::2] = 1j * (d1 + d2)
    phi[:, nr + 1::2] = d2 - d1
    return phi, f, d, rows, coef


def _relaxed_normal_solve(x: np.ndarray, wt: np.ndarray, h: np.ndarray, phi: np.ndarray,
                          f: np.ndarray, d: np.ndarray, rows: np.ndarray, coef: np.ndarray,
                          row: np.ndarray, rhs: float) -> np.ndarray | None:
    """The relaxed pole-relocation problem of :func:`vector_fit` by its normal equations, the
    Gram matrix from partial-fraction sums (:mod:`invert.poles.fractions`), O(m n).

    The columns are [w φ, w, −w h φ, −w h] (real rows [Re; Im]) and the relaxation ``row``;
    in x (s = −ix) each basis column is a combination of fractions 1/(x − f)
    (:func:`_fraction_basis`: ``phi``, ``f``, ``d``, ``rows``, ``coef``), so with the
    weights c₁ = w², c₂ = w² h*, c₃ = w² |h|² every block of the Gram matrix is
    Re Σ c φ_i φ_j* or Re Σ c φ_i. The diagonal (the column norms) is summed directly;
    rows whose entries lose more than 4 digits are recomputed from the explicit columns.
    The right-hand side is 0 but for the relaxation row (``rhs``). Returns None when the
    Gram matrix is not numerically positive definite (the caller then solves the
    explicit problem).
    """
    nb = phi.shape[1]
    w2 = wt * wt
    c2 = w2 * np.conj(h)
    ac2 = np.abs(c2)
    c3 = w2 * (h.real * h.real + h.imag * h.imag)
    # the five weighted sums Σ c/(x − f) in one product over the fractions
    m, nf = d.shape
    wts = np.stack([w2, c3, c2.real, c2.imag, ac2])
    sums = (wts @ d.view(float).reshape(m, 2 * nf)).view(complex)
    s1, s3 = sums[0:1], sums[1:2]
    s2 = (sums[2] + 1j * sums[3])[None, :]
    s2c = (sums[2] - 1j * sums[3])[None, :]               # S of c₂* (c₂ at f* is its conj)
    t1 = np.stack(sum_bounds(sums[0], float(np.sum(w2)), f, d, w2))
    t3 = np.stack(sum_bounds(sums[1], float(np.sum(c3)), f, d, c3))
    t2 = np.stack(sum_bounds(sums[4], float(np.sum(ac2)), f, d, ac2))
    fc = np.conj(f)

    def block(sa, ta, sb, tb):
        g, e = gram_from_sums(f, sa, ta, fc, sb, tb, 1, 1)
        return combine(g, e, rows, coef, rows, coef)

    def col(sv):
        return np.einsum("lj,lj->j", coef, sv[0][rows])

    n = 2 * nb + 2
    P, one, HP, hc = slice(0, nb), nb, slice(nb + 1, 2 * nb + 1), 2 * nb + 1
    g = np.zeros((n, n))
    err = np.zeros((n, n))
    gpp, epp = block(s1, t1, np.conj(s1), t1)
    ghh, ehh = block(s3, t3, np.conj(s3), t3)
    gph, eph = block(s2, t2, np.conj(s2c), t2)
    g[P, P], err[P, P] = gpp.real, epp
    g[HP, HP], err[HP, HP] = ghh.real, ehh
    g[P, HP], err[P, HP] = -gph.real, eph
    g[P, one] = col(s1).real
    g[P, hc] = -col(s2).real
    g[one, HP] = -col(s2c).real
    g[HP, hc] = col(s3).real
    g[one, one] = np.sum(w2)
    g[one, hc] = -np.sum(c2).real
    g[hc, hc] = np.sum(c3)
    iu = np.triu_indices(n, 1)
    g.T[iu] = g[iu]
    err.T[iu] = err[iu]
    ap = phi.real * phi.real + phi.imag * phi.imag
    diag = np.empty(n)
    diag[P], diag[HP] = w2 @ ap, c3 @ ap
    diag[one], diag[hc] = g[one, one], g[hc, hc]
    g += np.outer(row, row)
    diag += row * row
    norm = np.sqrt(diag)
    norm[norm == 0] = 1.0
    bad = flagged_rows(err, norm, norm)
    if bad.size:
        lhs = np.concatenate([wt[:, None] * phi, wt[:, None],
                              -(wt * h)[:, None] * phi, -(wt * h)[:, None]], axis=1)
        g[bad, :] = (lhs[:, bad].T @ np.conj(lhs)).real + np.outer(row[bad], row)
        g[:, bad] = g[bad, :].T
    np.fill_diagonal(g, diag)
    g /= np.outer(norm, norm)
    try:
        c = sla.cho_factor(g, check_finite=False)
        sol = sla.cho_solve(c, row / norm * rhs, check_finite=False)
    except np.linalg.LinAlgError:
        return None
    if not np.all(np.isfinite(sol)):
        return None
    return sol / norm


def _seminormal_lstsq(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Least squares by the corrected semi-normal equations (Björck 1987): a Cholesky factor
    of the Gram matrix of the unit columns, the solution corrected by one step of
    iterative refinement on the residual — close to QR's accuracy at a fraction of its
    cost while the Gram matrix's condition stays below ~10¹³ (its factor's diagonal
    spanning more than 3 × 10⁻⁷, the criterion of the refinement's projector); else QR."""
    norm = np.linalg.norm(a, axis=0)
    norm[norm == 0] = 1.0
    an = a / norm
    try:
        c = sla.cho_factor(an.T @ an, check_finite=False)
        dg = np.abs(np.diag(c[0]))
        if not np.all(np.isfinite(dg)) or dg.min() < 3e-7 * dg.max():
            raise np.linalg.LinAlgError("ill-conditioned")
        x = sla.cho_solve(c, an.T @ b, check_finite=False)
        x = x + sla.cho_solve(c, an.T @ (b - an @ x), check_finite=False)
    except np.linalg.LinAlgError:
        return _lstsq(a, b)
    if not np.all(np.isfinite(x)):
        return _lstsq(a, b)
    return x / norm


def _coefficients_to_residues(x: np.ndarray, n_real: int, n_pair: int):
    r_real = x[:n_real]
    c = x[n_real:n_real + 2 * n_pair]
    return r_real, c[0::2] + 1j * c[1::2]


def _relocate(q_real, q_pair, c_sigma, d_sigma):
    """Zeros of σ(s) = d̃ + Σ c̃ φ: eigenvalues of A − b c̃ᵀ/d̃ (real block form)."""
    n_real, n_pair = q_real.size, q_pair.size
    n = n_real + 2 * n_pair
    A = np.zeros((n, n))
    b = np.zeros(n)
    A[np.arange(n_real), np.arange(n_real)] = q_real
    b[:n_real] = 1.0
    for j, a in enumerate(q_pair):
        i = n_real + 2 * j
        A[i, i] = A[i + 1, i + 1] = a.real
        A[i, i + 1] = a.imag
        A[i + 1, i] = -a.imag
        b[i] = 2.0
    lam = np.linalg.eigvals(A - np.outer(b, c_sigma) / d_sigma)
    lam = np.where(lam.real > 0, -np.conj(lam), lam)          # flip unstable poles
    # eigenvalues of a real matrix: exactly real or exact conjugate pairs
    q_real = np.sort(lam[lam.imag == 0].real)
    q_pair = lam[lam.imag > 0]
    q_pair = q_pair[np.argsort(q_pair.imag)]
    return q_real, q_pair


def linear_residues(omega: np.ndarray, data: np.ndarray, weight: np.ndarray,
                    poles: np.ndarray, *, constant: bool = True) -> tuple[PoleModel, float]:
    """Residues and M_∞ for fixed poles by weighted linear least squares (the corrected
    semi-normal equations, QR when they are ill-conditioned: ``SEMINORMAL_RESIDUES``).

    Parameters
    ----------
    omega : array of float
        Angular frequency in rad/s.
    data : array of complex
        M̃(ω) (mass unit), e^{-iωt}.
    weight : array of float
        Weight of each point (1/σ, or 1).
    poles : array of complex
        ω_p in rad/s (4th quadrant or on the negative imaginary axis; axis
        poles must have Re exactly 0).
    constant : bool
        Fit M_∞ (else M_∞ = 0).

    Returns
    -------
    model : PoleModel
    rss : float
        Σ weight²|model − data|².
    """
    tmp = PoleModel(poles, np.zeros(len(poles)), 0.0)
    q_real, _, q_pair, _ = to_laplace(tmp)
    s = -1j * np.asarray(omega, dtype=float)
    w = np.asarray(weight, dtype=float)
    phi = _basis(s, q_real, q_pair)
    if constant:
        phi = np.concatenate([phi, np.ones((s.size, 1))], axis=1)
    a = _real_stack(w[:, None] * phi)
    b = _real_stack(w * data)
    x = _seminormal_lstsq(a, b) if SEMINORMAL_RESIDUES else _lstsq(a, b)
    r_real, r_pair = _coefficients_to_residues(x, q_real.size, q_pair.size)
    model = from_laplace(q_real, r_real, q_pair, r_pair, x[-1] if constant else 0.0)
    rss = float(np.sum((a @ x - b) ** 2))
    return model, rss


def vector_fit(omega: np.ndarray, data: np.ndarray, *, weight: np.ndarray | None = None,
               poles: np.ndarray | None = None, n_pairs: int = 10, n_iter: int = 30,
               tol: float = 1e-12, fast: bool = False) -> PoleModel:
    """Relaxed vector fitting of M̃(ω) with the conjugate-symmetric pole–residue model.

    Parameters
    ----------
    omega : array of float
        Angular frequency in rad/s (≥ 0).
    data : array of complex
        M̃(ω) in the mass unit, e^{-iωt}.
    weight : array of float, optional
        Weight of each point (1/σ); default 1.
    poles : array of complex, optional
        Starting ω_p in rad/s (default: :func:`initial_poles` with ``n_pairs``).
    n_pairs : int
        Number of starting pairs when ``poles`` is not given.
    n_iter : int
        Most pole relocations.
    tol : float
        Stop when the poles move by less than ``tol`` (relative to ω_ref).
    fast : bool
        Solve the pole-relocation problems by the normal equations (about 4x
        faster, condition number squared; for the order scan, whose poles the
        refinement polishes), with the Gram matrix from partial-fraction sums
        (``FRACTION_SUMS``); the final residues by :func:`linear_residues`.

    Returns
    -------
    PoleModel
        Poles in rad/s, residues in (mass unit)·rad/s; ``info`` holds the
        iterations done and the final weighted RSS.
    """
    w_ref = float(np.max(omega))
    m_ref = float(np.max(np.abs(data))) or 1.0
    x = np.asarray(omega, dtype=float) / w_ref
    h = np.asarray(data, dtype=complex) / m_ref
    wt = np.ones(x.size) if weight is None else np.asarray(weight, dtype=float) * m_ref
    p0 = initial_poles(np.asarray(omega), n_pairs) if poles is None else np.asarray(poles)
    start = PoleModel(np.asarray(p0, dtype=complex) / w_ref, np.zeros(len(p0)), 0.0)
    q_real, _, q_pair, _ = to_laplace(start)
    s = -1j * x
    k = s.size
    it = 0
    for it in range(1, int(n_iter) + 1):  # noqa: B007 - reported below
        sums = fast and FRACTION_SUMS
        if sums:
            phi, fr, dfr, rows, coef = _fraction_basis(x, q_real, q_pair)
        else:
            phi = _basis(s, q_real, q_pair)
        nb = phi.shape[1]
        ones = np.ones((k, 1))
        # relaxation: Re Σ_k σ(s_k) = k, weighted like the data
        scale = np.linalg.norm(wt * h) / k
        row = np.zeros(2 * nb + 2)
        row[nb + 1:2 * nb + 1] = np.sum(phi, axis=0).real
        row[-1] = k
        sol = None
        if sums:
            sol = _relaxed_normal_solve(x, wt, h, phi, fr, dfr, rows, coef, scale * row,
                                        scale * k)
        if sol is None:
            lhs = np.concatenate([wt[:, None] * phi, wt[:, None] * ones,
                                  -(wt * h)[:, None] * phi, -(wt * h)[:, None]], axis=1)
            a = np.vstack([_real_stack(lhs), scale * row])
            b = np.zeros(a.shape[0])
            b[-1] = scale * k
            sol = _normal_lstsq(a, b) if fast else _lstsq(a, b)
        c_sigma, d_sigma = sol[nb + 1:2 * nb + 1], sol[-1]
        if abs(d_sigma) < 1e-8:
            d_sigma = 1e-8 if d_sigma >= 0 else -1e-8
        new_real, new_pair = _relocate(q_real, q_pair, c_sigma, d_sigma)
        moved = np.inf
        if new_real.size == q_real.size and new_pair.size == q_pair.size:
            moved = max(np.max(np.abs(new_real - q_real), initial=0.0),
                        np.max(np.abs(new_pair - q_pair), initial=0.0))
        q_real, q_pair = new_real, new_pair
        if moved < tol:
            break
    poles_s = from_laplace(q_real, np.zeros(q_real.size), q_pair,
                           np.zeros(q_pair.size), 0.0).poles
    model, rss = linear_residues(x, h, wt, poles_s)
    out = PoleModel(model.poles * w_ref, model.residues * w_ref * m_ref,
                    model.constant * m_ref,
                    {"method": "vector fitting", "iterations": it, "rss": rss})
    return out


def aaa_poles(omega: np.ndarray, data: np.ndarray, *, rtol: float = 1e-13,
              max_terms: int = 200) -> tuple[PoleModel, np.ndarray]:
    """Poles, residues and zeros of the AAA approximant of M̃ on ±ω.

    Parameters
    ----------
    omega : array of float
        Angular frequency in rad/s (≥ 0).
    data : array of complex
        M̃(ω), e^{-iωt}.
    rtol : float
        AAA's relative tolerance (set it near the noise level of the data).
    max_terms : int
        Most support points.

    Returns
    -------
    model : PoleModel
        The 4th-quadrant and imaginary-axis poles of the approximant (rad/s) with
        its residues; the constant is M̃ at the largest ω minus the poles' terms.
        Poles in the wrong half-plane (Im ω > 0) are left out here and counted in
        ``info["wrong_half_plane"]``.
    zeros : ndarray of complex
        Zeros of the approximant (rad/s), for the Froissart test.

    Raises
    ------
    RuntimeError
        When scipy has no ``scipy.interpolate.AAA`` (scipy < 1.15).
    """
    if not HAVE_AAA:  # pragma: no cover
        raise RuntimeError("AAA needs scipy >= 1.15 (scipy.interpolate.AAA)")
    w_ref = float(np.max(omega))
    m_ref = float(np.max(np.abs(data))) or 1.0
    x = np.asarray(omega, dtype=float) / w_ref
    h = np.asarray(data, dtype=complex) / m_ref
    pos = x > 0
    z = np.concatenate([-x[pos][::-1], x])
    f = np.concatenate([np.conj(h[pos][::-1]), h])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        r = _AAA(z, f, rtol=rtol, max_terms=int(max_terms))
        pol, res, zer = r.poles(), r.residues(), r.roots()
    axis_tol = 1e-9
    on_axis = np.abs(pol.real) <= axis_tol * np.abs(pol)
    lower = pol.imag < 0
    keep = lower & ((pol.real > 0) | on_axis)
    wrong = int(np.count_nonzero(~lower & ((pol.real > 0) | on_axis)))
    p, a = pol[keep], res[keep]
    ax = on_axis[keep]
    p = np.where(ax, 1j * p.imag, p)
    a = np.where(ax, 1j * a.imag, a)
    model = PoleModel(p * w_ref, a * w_ref * m_ref, 0.0,
                      {"method": "AAA", "support_points": int(np.size(r.support_points)),
                       "wrong_half_plane": wrong})
    model.constant = float((data[-1] - model(np.array([omega[-1]]))[0]).real)
    return model, zer * w_ref
