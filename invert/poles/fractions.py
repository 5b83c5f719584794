"""Gram matrices of partial-fraction columns from O(n) weighted sums (O(m n), not O(m n²)).

The least-squares problems of the pole fit — the variable projection of
:mod:`invert.poles.refine` (the basis A of the residues and M_∞, the derivative columns
D) and the pole relocation of vector fitting in :mod:`invert.poles.rational` — have
columns that are linear combinations of partial fractions 1/(x − a) and 1/(x − a)² of
the real (scaled) frequency x, the poles a complex: the terms of the pole–residue model
of :mod:`invert.poles.model` (Eq. 4 of Johnson, Hu & Makse, PRE 91, 062208 (2015), in
partial fractions) and their derivatives by the poles. Every entry of their Gram
matrices (AᵀA, AᵀD, DᵀD) is a weighted sum over the m frequencies of a product of two
fractions, and partial fractions turn it into differences of sums over single
fractions, S_p(a) = Σ_k c_k/(x_k − a)^p (with t = 1/(a − b)):

    Σ c/((x − a)(x − b))   = t (S₁(a) − S₁(b)),
    Σ c/((x − a)(x − b)²)  = t² (S₁(a) − S₁(b)) − t S₂(b),
    Σ c/((x − a)²(x − b))  = t² (S₁(b) − S₁(a)) + t S₂(a),
    Σ c/((x − a)²(x − b)²) = t² (S₂(a) + S₂(b)) − 2 t³ (S₁(a) − S₁(b)),

(the last two by differentiating the first by b and a). The sums cost O(m n), the
entries O(n²). When a and b are close compared with their distance from the data the
differences cancel: the error of an entry is bounded by ε (T_p sums of |c|/|x − a|^p
times the powers of |t|) (:func:`gram_from_sums` returns that bound), and where it
exceeds 10⁴ ε times the Cauchy–Schwarz scale of the entry (more than four digits lost
against the direct sum) the entry is summed directly, O(m) each
(:func:`fraction_gram`; the callers in the fits instead recompute those rows from their
explicit columns, :func:`flagged_rows`).

A column of the fit is φ_i = Σ_r E_ri/(x − a_r)^p (E: which fractions, with what
coefficients); with real rows [Re φ; Im φ] weighted w_re, w_im,

    Σ_k w_re² Re φ_i Re ψ_j + w_im² Im φ_i Im ψ_j = Re Σ_k (U φ_i ψ_j* + V φ_i ψ_j),

U = (w_re² + w_im²)/2, V = (w_re² − w_im²)/2 (V = 0 for equal weights), so the real
Gram matrix is Re(Eᵀ M E_ψ*) (+ Re(Eᵀ N E_ψ)), M the fraction Gram matrix of the poles
against the conjugates of ψ's poles (:func:`combine`).
"""

from __future__ import annotations

import numpy as np

__all__ = ["LOST_DIGITS", "fraction_sums", "sum_bounds", "gram_from_sums", "direct_gram",
           "fraction_gram", "combine", "flagged_rows"]

_EPS = float(np.finfo(float).eps)
#: Digits an entry may lose against the direct sum before it is summed directly.
LOST_DIGITS = 4.0
#: Safety factor on the rounding-error bound of the sums and the formulas.
_SAFETY = 4.0


def fraction_sums(c: np.ndarray, d: np.ndarray, d2: np.ndarray | None = None,
                  power: int = 2,
                  poles: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Weighted sums over the frequencies of the fractions and their squares.

    Parameters
    ----------
    c : array, shape (m,)
        Weights (real or complex), one per frequency.
    d : array of complex, shape (m, n)
        1/(x_k − a_r) for the n poles a_r (dimensionless, scaled frequency x).
    d2 : array of complex, shape (m, n), optional
        d², when the caller has it (else computed when ``power`` is 2).
    power : {1, 2}
        Highest power summed.
    poles : array of complex, shape (n,), optional
        The a_r; with non-negative real weights they give Σ c|d|² from S₁ (no pass).

    Returns
    -------
    s : ndarray of complex, shape (power, n)
        s[p − 1, r] = Σ_k c_k d_kr^p.
    t : ndarray of float, shape (power, n)
        Bounds of Σ_k |c_k| |d_kr|^p (exact for p = 2; for p = 1 the Cauchy–Schwarz
        bound √(Σ|c| Σ|c||d|²)), the scale of the rounding error of s.
    """
    ca = np.abs(c)
    s1 = _matvec(c, d)
    if poles is not None and np.isrealobj(c) and np.all(c >= 0):
        t1, t2 = sum_bounds(s1, np.sum(ca), poles, d, ca)
    else:
        t2 = ca @ (d.real * d.real + d.imag * d.imag)
        t1 = np.sqrt(np.sum(ca) * t2)
    if power == 1:
        return s1[None, :], t1[None, :]
    if d2 is None:
        d2 = d * d
    return np.stack([s1, _matvec(c, d2)]), np.stack([t1, t2])


def sum_bounds(s_abs: np.ndarray, abs_total: float, poles: np.ndarray, d: np.ndarray,
               c_abs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The bounds t of :func:`fraction_sums` from S₁ of the weights' moduli.

    Im 1/(x − a) = Im a |1/(x − a)|², so Σ |c| |d|² = Im S_|c|/Im a without a pass over d
    (summed directly for the poles within 10⁻⁸ of the real axis), and Σ |c||d| ≤
    √(Σ|c| Σ|c||d|²).

    Parameters
    ----------
    s_abs : array of complex, shape (n,)
        Σ_k |c_k| d_kr.
    abs_total : float
        Σ_k |c_k|.
    poles : array of complex, shape (n,)
        The a_r.
    d : array of complex, shape (m, n)
        1/(x_k − a_r) (read only for poles near the real axis).
    c_abs : array of float, shape (m,)
        |c_k|.

    Returns
    -------
    t1, t2 : ndarray of float, shape (n,)
    """
    t2 = np.empty(s_abs.shape)
    ok = np.abs(poles.imag) > 1e-8 * np.abs(poles)
    t2[ok] = s_abs.imag[ok] / poles.imag[ok]
    if not ok.all():
        dk = d[:, ~ok]
        t2[~ok] = c_abs @ (dk.real * dk.real + dk.imag * dk.imag)
    return np.sqrt(abs_total * t2), t2


def _matvec(c: np.ndarray, d: np.ndarray) -> np.ndarray:
    """c @ d; for real c and a C-contiguous complex d as one real product on d's float view
    (the same numbers, half the work of a complex product)."""
    if np.isrealobj(c) and d.dtype == complex and d.flags.c_contiguous:
        m, n = d.shape
        return (c @ d.view(float).reshape(m, 2 * n)).view(complex)
    return c @ d


def gram_from_sums(a: np.ndarray, sa: np.ndarray, ta: np.ndarray, b: np.ndarray,
                   sb: np.ndarray, tb: np.ndarray, pa: int = 1,
                   pb: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """G_rs = Σ_k c_k (x_k − a_r)^−pa (x_k − b_s)^−pb from the sums of :func:`fraction_sums`.

    Parameters
    ----------
    a, b : array of complex, shape (na,), (nb,)
        The poles of the two sets (scaled units).
    sa, ta, sb, tb : arrays
        :func:`fraction_sums` of each set with the same weights c (at least ``pa`` and
        ``pb`` powers).
    pa, pb : {1, 2}
        The powers.

    Returns
    -------
    g : ndarray of complex, shape (na, nb)
        The entries (0 where a_r = b_s exactly, which partial fractions cannot give).
    err : ndarray of float, shape (na, nb)
        Bound of each entry's rounding error (inf where a_r = b_s).
    """
    diff = a[:, None] - b[None, :]
    same = diff == 0
    with np.errstate(divide="ignore", invalid="ignore"):
        t = 1.0 / np.where(same, 1.0, diff)
    at = np.abs(t)
    ds = sa[0][:, None] - sb[0][None, :]
    e1 = ta[0][:, None] + tb[0][None, :]
    if (pa, pb) == (1, 1):
        g = t * ds
        err = at * e1
    elif (pa, pb) == (1, 2):
        g = t * t * ds - t * sb[1][None, :]
        err = at * at * e1 + at * tb[1][None, :]
    elif (pa, pb) == (2, 1):
        g = -t * t * ds + t * sa[1][:, None]
        err = at * at * e1 + at * ta[1][:, None]
    elif (pa, pb) == (2, 2):
        g = t * t * (sa[1][:, None] + sb[1][None, :]) - 2.0 * t * t * t * ds
        err = at * at * (ta[1][:, None] + tb[1][None, :]) + 2.0 * at * at * at * e1
    else:
        raise ValueError(f"powers (pa, pb) = ({pa}, {pb}): only 1 and 2 are implemented")
    err = _SAFETY * _EPS * err
    g[same] = 0.0
    err[same] = np.inf
    return g, err


def direct_gram(x: np.ndarray, c: np.ndarray, a: np.ndarray, b: np.ndarray, rows: np.ndarray,
                cols: np.ndarray, pa: int = 1, pb: int = 1, chunk: int = 256) -> np.ndarray:
    """The entries (rows[i], cols[i]) of :func:`gram_from_sums`'s G by direct sums, O(m) each.

    Parameters
    ----------
    x : array of float, shape (m,)
        Scaled frequencies.
    c : array, shape (m,)
        Weights.
    a, b : array of complex
        The poles of the two sets.
    rows, cols : array of int
        The entries wanted.
    pa, pb : int
        Powers.
    chunk : int
        Entries summed at a time (memory m × chunk).

    Returns
    -------
    ndarray of complex, shape (len(rows),)
    """
    out = np.empty(len(rows), complex)
    for i in range(0, len(rows), chunk):
        r, s = rows[i:i + chunk], cols[i:i + chunk]
        prod = (x[:, None] - a[None, r]) ** -pa * (x[:, None] - b[None, s]) ** -pb
        out[i:i + chunk] = c @ prod
    return out


def fraction_gram(x: np.ndarray, c: np.ndarray, a: np.ndarray, b: np.ndarray, pa: int = 1,
                  pb: int = 1) -> tuple[np.ndarray, int]:
    """G_rs = Σ_k c_k (x_k − a_r)^−pa (x_k − b_s)^−pb, in O(m (na + nb)) plus O(m) per entry
    where partial fractions would lose more than :data:`LOST_DIGITS` digits.

    Parameters
    ----------
    x : array of float, shape (m,)
        Scaled (dimensionless) frequencies.
    c : array, shape (m,)
        Weights (real or complex).
    a, b : array of complex
        Poles (any place off the data; a_r = b_s allowed: summed directly).
    pa, pb : {1, 2}
        Powers.

    Returns
    -------
    g : ndarray of complex, shape (na, nb)
    n_direct : int
        Entries summed directly.
    """
    x = np.asarray(x, dtype=float)
    c = np.asarray(c)
    a = np.atleast_1d(np.asarray(a, dtype=complex))
    b = np.atleast_1d(np.asarray(b, dtype=complex))
    da = 1.0 / (x[:, None] - a[None, :])
    db = 1.0 / (x[:, None] - b[None, :])
    sa, ta = fraction_sums(c, da, poles=a)
    sb, tb = fraction_sums(c, db, poles=b)
    g, err = gram_from_sums(a, sa, ta, b, sb, tb, pa, pb)
    # Cauchy–Schwarz scale of each entry: √(Σ|c||d_a|^2pa Σ|c||d_b|^2pb)
    ca = np.abs(c)
    qa = ca @ np.abs(da) ** (2 * pa)
    qb = ca @ np.abs(db) ** (2 * pb)
    bad = err > 10.0 ** LOST_DIGITS * _EPS * np.sqrt(np.outer(qa, qb))
    r, s = np.nonzero(bad)
    if r.size:
        g[r, s] = direct_gram(x, c, a, b, r, s, pa, pb)
    return g, int(r.size)


def combine(g: np.ndarray, err: np.ndarray, rows_a: np.ndarray, coef_a: np.ndarray,
            rows_b: np.ndarray, coef_b: np.ndarray,
            conj: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """The Gram matrix of combinations of fractions from that of the fractions.

    Each combination is a sum of a few fractions: φ_i = Σ_l coef_a[l, i] f_{rows_a[l, i]}
    and ψ_j = Σ_l coef_b[l, j] f'_{rows_b[l, j]} (a coefficient 0 for a column with fewer
    terms). Then Σ c φ_i ψ_j* = Σ_l,l' coef_a[l, i] coef_b[l', j]* g[rows_a[l, i],
    rows_b[l', j]] when g is the fraction Gram matrix of the f against the conjugates of
    the f' (``conj=True``), and the same without the conjugate when g is against the f'
    themselves.

    Parameters
    ----------
    g, err : ndarray, shape (na, nb)
        Fraction Gram matrix and its error bound (:func:`gram_from_sums`).
    rows_a, rows_b : ndarray of int, shape (L, ka), (L', kb)
        The fractions of each combination.
    coef_a, coef_b : ndarray of complex, same shapes
        Their coefficients.
    conj : bool
        Conjugate coef_b (see above).

    Returns
    -------
    G : ndarray of complex, shape (ka, kb)
    E : ndarray of float, shape (ka, kb)
        Error bound of each entry (≥ 10³⁰⁰ where an entry without partial fractions takes
        part).
    """
    e = np.where(np.isfinite(err), err, 1e300)
    cb = np.conj(coef_b) if conj else coef_b
    # rows first (ka × nb), then columns (ka × kb)
    h = sum(ca[:, None] * g[ra] for ra, ca in zip(rows_a, coef_a, strict=True))
    he = sum(np.abs(ca)[:, None] * e[ra] for ra, ca in zip(rows_a, coef_a, strict=True))
    G = sum(h[:, rb] * cbb[None, :] for rb, cbb in zip(rows_b, cb, strict=True))
    E = sum(he[:, rb] * np.abs(cbb)[None, :] for rb, cbb in zip(rows_b, cb, strict=True))
    return G, E


def flagged_rows(err: np.ndarray, scale_rows: np.ndarray, scale_cols: np.ndarray) -> np.ndarray:
    """Rows of a combined Gram matrix with an entry whose error bound exceeds
    10^:data:`LOST_DIGITS` ε times the product of its columns' norms (the scale of the
    direct product's own rounding).

    Parameters
    ----------
    err : ndarray, shape (ka, kb)
        Error bound from :func:`combine`.
    scale_rows, scale_cols : ndarray of float
        Norms of the row and column vectors (directly computed).

    Returns
    -------
    ndarray of int
        Row indices to recompute directly.
    """
    bad = err > 10.0 ** LOST_DIGITS * _EPS * np.outer(scale_rows, scale_cols)
    return np.nonzero(bad.any(axis=1))[0]
