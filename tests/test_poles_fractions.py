"""Gram matrices from partial-fraction sums (invert/poles/fractions.py) against direct sums.

The truth is the direct sum over the frequencies in extended precision (numpy's long
double, 64-bit mantissa on x86-64), independent of the partial-fraction identities. The
cases include what makes partial fractions cancel: near-coincident poles (1e-9 apart),
poles on the imaginary axis, poles far outside the band with tiny damping, equal poles
(no partial fractions at all), conjugate sets, real and complex weights. Agreement is
measured against the Cauchy–Schwarz scale of each entry (the scale of a direct sum's own
rounding), ≤ 1e-10.
"""

from __future__ import annotations

import numpy as np
import pytest

from invert.poles import rational
from invert.poles import refine as refine_mod
from invert.poles.fractions import combine, fraction_gram, fraction_sums, gram_from_sums
from invert.poles.model import PoleModel, to_laplace
from invert.poles.refine import _residues_from_linear, _VarPro

X = np.linspace(0.6, 1.0, 800)


def _poles(rng):
    re = rng.uniform(0.3, 1.5, 24)
    a = re - 1j * rng.uniform(1e-4, 1e-2, 24) * re
    # a near-coincident pair, two axis poles, a far pole with tiny damping
    return np.r_[a, a[3] + 1e-9, a[7] + 1e-6j * 0, -0.05j, -1e-3j, 2.5 - 1e-6j, 0.2 - 1e-7j]


def _long_gram(c, a, b, pa, pb):
    x = X.astype(np.longdouble)[:, None, None]
    A = a.astype(np.clongdouble)[None, :, None]
    B = b.astype(np.clongdouble)[None, None, :]
    cc = c.astype(np.clongdouble)[:, None, None]
    return (cc / ((x - A) ** pa * (x - B) ** pb)).sum(axis=0)


def _scale(c, a, b, pa, pb):
    qa = np.abs(c) @ np.abs(1.0 / (X[:, None] - a[None, :])) ** (2 * pa)
    qb = np.abs(c) @ np.abs(1.0 / (X[:, None] - b[None, :])) ** (2 * pb)
    return np.sqrt(np.outer(qa, qb))


@pytest.mark.parametrize("pa,pb", [(1, 1), (1, 2), (2, 1), (2, 2)])
@pytest.mark.parametrize("weights", ["real", "complex"])
@pytest.mark.parametrize("other", ["conjugates", "same half-plane"])
def test_fraction_gram_matches_extended_precision_direct_sums(pa, pb, weights, other):
    rng = np.random.default_rng(11)
    a = _poles(rng)
    c = rng.uniform(0.5, 2.0, X.size)
    if weights == "complex":
        c = c * np.exp(1j * rng.uniform(0, 2 * np.pi, X.size))
    # against the conjugates (the products φ ψ* of the fits) or the partners −a* and a
    # itself (same half-plane: equal poles, no partial fractions)
    b = np.conj(np.r_[a, -np.conj(a)]) if other == "conjugates" else np.r_[a, -np.conj(a)]
    g, n_direct = fraction_gram(X, c, a, b, pa, pb)
    truth = _long_gram(c, a, b, pa, pb)
    err = np.abs(g - truth.astype(complex)) / _scale(c, a, b, pa, pb)
    assert err.max() <= 1e-10
    # most entries by partial fractions, the cancelling ones directly
    assert 0 < n_direct < 0.1 * g.size


def test_well_separated_poles_need_no_direct_sum_and_the_bound_holds():
    """In-band poles against the conjugates: no entry summed directly, and the error bound
    of every entry covers its actual error."""
    rng = np.random.default_rng(3)
    re = rng.uniform(0.62, 0.98, 30)
    a = re - 1j * rng.uniform(2e-3, 1e-2, 30) * re
    c = rng.uniform(0.5, 2.0, X.size)
    for pa, pb in [(1, 1), (1, 2), (2, 2)]:
        g, n_direct = fraction_gram(X, c, a, np.conj(a), pa, pb)
        assert n_direct == 0
        d = 1.0 / (X[:, None] - a[None, :])
        s, t = fraction_sums(c, d, poles=a)
        g2, bound = gram_from_sums(a, s, t, np.conj(a), np.conj(s), t, pa, pb)
        truth = _long_gram(c, a, np.conj(a), pa, pb).astype(complex)
        assert np.all(np.abs(g2 - truth) <= bound)


def test_combinations_of_fractions():
    """u = d1 − d2, v = i(d1 + d2) of pairs and i d1 of an axis pole: their Gram matrix by
    :func:`combine` against the direct sum of the combined columns."""
    rng = np.random.default_rng(5)
    p = np.r_[rng.uniform(0.6, 1.0, 6) * (1 - 0.005j), -0.02j]
    f = np.r_[p, -np.conj(p[:-1])]
    c = rng.uniform(0.5, 2.0, X.size)
    d = 1.0 / (X[:, None] - f[None, :])
    rows = np.array([[0, 0, 1, 1, 2, 2, 3, 3, 4, 4, 5, 5, 6],
                     [7, 7, 8, 8, 9, 9, 10, 10, 11, 11, 12, 12, 6]])
    coef = np.zeros(rows.shape, complex)
    coef[0, :12:2], coef[1, :12:2] = 1.0, -1.0
    coef[0, 1:12:2] = coef[1, 1:12:2] = 1j
    coef[0, 12] = 1j
    cols = (d[:, rows[0]] * coef[0] + d[:, rows[1]] * coef[1]).astype(np.clongdouble)
    truth = (c[:, None, None] * cols[:, :, None] * np.conj(cols[:, None, :])).sum(axis=0)
    s, t = fraction_sums(c, d, poles=f)
    g, e = gram_from_sums(f, s, t, np.conj(f), np.conj(s), t, 1, 1)
    G, E = combine(g, e, rows, coef, rows, coef)
    diag = np.sqrt(np.abs(np.diag(truth)).astype(float))
    assert np.max(np.abs(G - truth.astype(complex)) / np.outer(diag, diag)) <= 1e-12
    assert np.all(np.abs(G - truth.astype(complex)) <= E)


def _varpro_case(sums: bool, hard: bool = True):
    """A refinement problem with pairs and axis poles, and (``hard``) far background poles
    and a near-coincident pair; the same θ for both."""
    rng = np.random.default_rng(2)
    x = np.linspace(0.6, 1.0, 2000)
    extra = [0.8 + 1e-7, 0.8, 1.7, 2.4] if hard else [0.8]
    re = np.r_[rng.uniform(0.62, 0.98, 12), extra, 0.0, 0.0]
    im = -rng.uniform(1e-3, 1e-2, re.size) * np.maximum(re, 0.5)
    axis = re == 0
    im[axis] = [-0.04, -0.7]
    theta = []
    for r, i, ax in zip(re, im, axis, strict=True):
        theta += [-i] if ax else [r, i]
    h = rng.normal(size=x.size) + 1j * rng.normal(size=x.size)
    w = rng.uniform(0.5, 2.0, x.size)
    return _VarPro(axis, x, h, w, w, sums=sums), np.array(theta)


def test_refinement_gram_matrices_from_sums_match_the_products():
    """AᵀA (normalised), AᵀD and DᵀD of the variable projection: the partial-fraction path
    against the explicit products of the real columns, ≤ 1e-10 of each entry's scale."""
    vp, theta = _varpro_case(True)
    _, _, _, proj, _, _ = vp._solve(theta)
    an = proj.a
    g_direct = an.T @ an
    g_sums, _ = vp._gram_basis(vp._sums, an * vp._norm, vp._norm)
    assert np.max(np.abs(g_sums - g_direct)) <= 1e-10
    D = vp._derivatives(theta)
    dn = np.sqrt(np.einsum("ij,ij->j", D, D))
    fr, s, t = vp._sums[:3]
    ed = vp._derivative_coefficients(_residues_from_linear(vp._solve(theta)[4], vp.axis)[0])
    g12, e12 = gram_from_sums(fr, s, t, np.conj(fr), np.conj(s), t, 1, 2)
    b, _ = combine(g12, e12, vp._rows, vp._ea, vp._rows, ed)
    b_direct = (an.T @ D)[:-1] * vp._norm[:-1, None]
    assert np.max(np.abs(b.real - b_direct) / np.outer(vp._norm[:-1], dn)) <= 1e-10
    g22, e22 = gram_from_sums(fr, s, t, np.conj(fr), np.conj(s), t, 2, 2)
    dd, err = combine(g22, e22, vp._rows, ed, vp._rows, ed)
    ok = err <= 1e4 * 2.2e-16 * np.outer(dn, dn)          # the rows the fit keeps
    assert np.max((np.abs(dd.real - D.T @ D) / np.outer(dn, dn))[ok]) <= 1e-10
    assert not ok.all()       # the near-coincident pair is summed directly in the fit


def test_refinement_gram_path_agrees_with_the_explicit_jacobian():
    """CᵀC of [f, J] from the Gram path (sums and the sharper test) against the explicit
    Kaufman Jacobian: the diagonal to 1e-4 (the test's promise), fᵀJ to 1e-10; with the
    near-coincident pair and the far poles the test refuses (None: the caller forms J)."""
    for sums in (True, False):
        vp, theta = _varpro_case(sums, hard=True)
        assert vp.gram(theta) is None
        vp, theta = _varpro_case(sums, hard=False)
        g = vp.gram(theta)
        f = vp.residual(theta)
        J = vp.jacobian(theta)
        assert g is not None
        c = np.column_stack([f, J])
        gd = c.T @ c
        assert np.max(np.abs(np.diag(g) - np.diag(gd)) / np.diag(gd)) <= 1e-4
        dn = np.sqrt(np.diag(gd))
        assert np.max(np.abs(g[0, 1:] - gd[0, 1:]) / (dn[0] * dn[1:])) <= 1e-10


def test_vector_fitting_normal_equations_from_sums():
    """The relaxed relocation problem: the solution from partial-fraction sums against the
    normal equations of the explicit real system and against its QR solution."""
    rng = np.random.default_rng(4)
    x = np.linspace(0.6, 1.0, 1500)
    p0 = np.r_[rational.initial_poles(x, 10), -0.3j, 1.8 - 1e-4j]
    q_real, _, q_pair, _ = to_laplace(PoleModel(p0, np.zeros(p0.size), 0.0))
    truth = PoleModel(np.r_[0.7, 0.8, 0.95] * (1 - 0.004j), [0.01, -0.02j, 0.015], 0.3)
    h = truth(x) + 1e-3 * (rng.normal(size=x.size) + 1j * rng.normal(size=x.size))
    wt = rng.uniform(0.5, 2.0, x.size)
    phi, f, d, rows, coef = rational._fraction_basis(x, q_real, q_pair)
    s = -1j * x
    phi_s = rational._basis(s, q_real, q_pair)
    assert np.max(np.abs(phi - phi_s)) <= 1e-12 * np.max(np.abs(phi_s))
    nb = phi.shape[1]
    k = x.size
    scale = np.linalg.norm(wt * h) / k
    row = np.zeros(2 * nb + 2)
    row[nb + 1:2 * nb + 1] = np.sum(phi_s, axis=0).real
    row[-1] = k
    lhs = np.concatenate([wt[:, None] * phi_s, wt[:, None], -(wt * h)[:, None] * phi_s,
                          -(wt * h)[:, None]], axis=1)
    a = np.vstack([rational._real_stack(lhs), scale * row])
    b = np.zeros(a.shape[0])
    b[-1] = scale * k
    ref = rational._lstsq(a, b)
    normal = rational._normal_lstsq(a, b)
    sol = rational._relaxed_normal_solve(x, wt, h, phi, f, d, rows, coef, scale * row,
                                         scale * k)
    assert sol is not None
    # as close to the explicit normal equations as those are to the QR solution (both
    # square the condition number)
    gap = np.max(np.abs(normal - ref)) / np.max(np.abs(ref))
    assert np.max(np.abs(sol - normal)) / np.max(np.abs(ref)) <= max(10 * gap, 1e-10)


def test_vector_fitting_and_refinement_with_and_without_sums_on_exact_data(monkeypatch):
    """Exact rational data (no noise): fast vector fitting and the refinement give the true
    poles to 1e-8 with the partial-fraction sums and with the direct products."""
    re = np.array([0.7e3, 0.74e3, 0.9e3, 1.05e3])
    p = np.r_[re - 1j * 0.006 * re, -40j]
    truth = PoleModel(p, np.r_[-0.1 * re * (1 + 0.1j), 8j], 0.2)
    w = np.linspace(0.6e3, 1.2e3, 1200)
    h = truth(w)
    out = {}
    for flag in (True, False):
        monkeypatch.setattr(rational, "FRACTION_SUMS", flag)
        monkeypatch.setattr(refine_mod, "FRACTION_SUMS", flag)
        start = np.r_[rational.initial_poles(w, 4), -30j]
        vf = rational.vector_fit(w, h, poles=start, n_iter=30, fast=True)
        fit = refine_mod.refine(vf, w, h)
        out[flag] = np.sort_complex(fit.model.poles)
    want = np.sort_complex(truth.poles)
    for got in out.values():
        assert got.size == want.size
        assert np.max(np.abs(got - want) / np.abs(want)) <= 1e-8
