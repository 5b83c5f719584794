"""The speed-ups of the pole refinement against the slower computations they replace.

* The refinement hands MINPACK the problem reduced to n + 1 rows (``_Reduced`` in
  :mod:`invert.poles.refine`): its optimum must be the optimum of the full weighted
  least-squares problem, found here independently by scipy's ``least_squares``
  (trust-region reflective, all parameters — poles, residues, M_∞ — at once, on the
  2 × frequencies residuals of the model itself).
* The R factor (Cholesky QR twice) against LAPACK's Householder QR, on a well- and an
  ill-conditioned matrix.
* The model-order σ from refits stopped at ``REFIT_NFEV`` evaluations against the
  same refits run to convergence, on spectra where weak neighbours make the spread
  non-zero.
"""

from __future__ import annotations

import numpy as np
from pole_cases import weak_neighbour_case
from scipy.optimize import least_squares

from invert.poles import PoleModel, extract_poles, spectrum_from_arrays, systematic
from invert.poles import refine as refine_mod
from invert.poles.extract import _weights
from invert.poles.rational import vector_fit
from invert.poles.refine import _r_factor, _r_from_gram, _VarPro, refine
from invert.poles.systematic import REFIT_NFEV, order_spread


def _neighbours(seed: int):
    truth, w = weak_neighbour_case()
    h0 = truth(w)
    s = 0.01 * np.abs(h0) / np.sqrt(2)
    rng = np.random.default_rng(seed)
    h = h0 + s * (rng.normal(size=w.size) + 1j * rng.normal(size=w.size))
    return truth, w, h, s


def test_reduced_refinement_reaches_the_full_problems_optimum():
    """Six overlapping pairs with 1 % noise: the poles of ``refine`` and of an
    independent full-problem solver agree to 0.02 of their σ, χ² to 0.02."""
    re = np.array([1.0e3, 1.03e3, 1.2e3, 1.26e3, 1.5e3, 1.52e3])
    p = re - 1j * 0.015 * re
    m = np.array([0.3, 0.1, 0.4, 0.2, 0.3, 0.05])
    truth = PoleModel(p, -m * p ** 2 / (2 * re) * (1 + 0.05j), 0.1)
    w = np.linspace(0.85e3, 1.7e3, 800)
    h0 = truth(w)
    s = 0.01 * np.abs(h0) / np.sqrt(2)
    rng = np.random.default_rng(3)
    h = h0 + s * (rng.normal(size=w.size) + 1j * rng.normal(size=w.size))
    start = vector_fit(w, h, weight=1 / s, n_pairs=6, n_iter=8, tol=1e-10)
    fit = refine(start, w, h, sigma_re=s, sigma_im=s)
    assert fit.success and len(fit.model) == 6

    def resid(v):
        mod = PoleModel(v[0:6] + 1j * v[6:12], v[12:18] + 1j * v[18:24], v[24])
        r = (mod(w) - h) / s
        return np.r_[r.real, r.imag]

    m0 = fit.model
    v0 = np.r_[start.poles.real, start.poles.imag, start.residues.real, start.residues.imag,
               start.constant]
    sol = least_squares(resid, v0, method="trf", x_scale="jac", xtol=1e-14, ftol=1e-14,
                        gtol=1e-14, max_nfev=20000)
    q = sol.x[0:6] + 1j * sol.x[6:12]
    o, o2 = np.argsort(m0.poles.real), np.argsort(q.real)
    # refine stops at ftol = 1e-5 (Δχ² ~ 0.02 here): the weakest pole within 0.02 σ
    assert np.all(np.abs(m0.poles[o].real - q[o2].real) < 0.02 * fit.sigma_re[o])
    assert np.all(np.abs(m0.poles[o].imag - q[o2].imag) < 0.02 * fit.sigma_im[o])
    assert 0 <= fit.chi2 - 2 * sol.cost < 0.02


def test_r_factor_against_householder_qr():
    """One Cholesky pass (well conditioned), two (a nearly dependent pair of columns,
    also with columns of scales 1 to 10⁶): R as LAPACK's to 1e-8 of each column."""
    rng = np.random.default_rng(0)
    cases = [rng.normal(size=(3000, 41))]
    for c in (rng.normal(size=(3000, 41)), rng.normal(size=(3000, 41)) * np.logspace(0, 6, 41)):
        c[:, 5] = c[:, 4] + 1e-5 * c[:, 5]               # a nearly dependent pair
        cases.append(c)
    for c in cases:
        r = _r_factor(c)
        r0 = np.linalg.qr(c, mode="r")
        r0 = r0 * np.sign(np.diag(r0))[:, None]
        r = r * np.sign(np.diag(r))[:, None]
        scale = np.abs(r0).max(axis=0)
        assert np.max(np.abs(r - r0) / scale) < 1e-8
    c = np.c_[np.ones(50), np.ones(50)]                  # singular: the Householder path
    r = _r_factor(c)
    np.testing.assert_allclose(r.T @ r, c.T @ c, atol=1e-10)


def test_capped_model_order_sigma_agrees_with_the_refits_run_to_convergence(monkeypatch):
    """Two strong pairs with weak neighbours (1 % noise, 4 seeds): σ_model of the strong
    poles from the refits stopped at REFIT_NFEV evaluations (the default) against the
    same refits run to convergence (the cold path of before). The cap must bind in some
    refits; the total σ √(σ_fit² + σ_model²) of each strong pole agrees to 10 %."""
    calls = []
    orig = systematic.refine

    def counted(*a, **k):
        fit = orig(*a, **k)
        calls.append((k.get("max_nfev"), fit.info["nfev"]))
        return fit

    monkeypatch.setattr(systematic, "refine", counted)
    worst = 0.0
    for seed in range(4):
        truth, w, h, s = _neighbours(seed)
        spec = spectrum_from_arrays(w, h, sigma=s)
        res = extract_poles(spec, model_sigma=False)
        wt, given = _weights(spec)
        kw = dict(sigma_given=given, band=spec.band, sigma_re=s, sigma_im=s)
        capped = order_spread(res.model, res.chosen_order, w, h, wt, **kw)
        full = order_spread(res.model, res.chosen_order, w, h, wt, max_nfev=None, **kw)
        f = res.fit
        for j in (0, 1):
            i = int(np.argmin(np.abs(res.model.poles - truth.poles[j])))
            for sc, sf_, sfit in ((capped.sigma_re[i], full.sigma_re[i], f.sigma_re[i]),
                                  (capped.sigma_im[i], full.sigma_im[i], f.sigma_im[i])):
                tot = np.hypot(sfit, sf_)
                worst = max(worst, abs(np.hypot(sfit, sc) - tot) / tot)
    assert any(cap == REFIT_NFEV and n >= REFIT_NFEV for cap, n in calls)   # it binds
    assert any(cap is None and n > REFIT_NFEV for cap, n in calls)
    assert worst < 0.10, worst


def test_gram_of_the_projected_jacobian_against_the_explicit_projection():
    """Three well separated pairs (the Schur-complement path is taken): CᵀC of
    C = [f, (I − P)D] from ``_VarPro.gram`` against C formed explicitly, to 1e-9 of
    √(G_ii G_jj); and R from it reproduces CᵀC."""
    x = np.linspace(0.5, 1.0, 600)
    p = np.array([0.6 - 0.01j, 0.75 - 0.012j, 0.9 - 0.015j])
    rng = np.random.default_rng(2)
    h = rng.normal(size=x.size) + 1j * rng.normal(size=x.size)
    vp = _VarPro(np.zeros(3, bool), x, h, np.full(x.size, 2.0), np.full(x.size, 3.0))
    theta = np.c_[p.real, p.imag].ravel()
    g = vp.gram(theta)
    assert g is not None
    c = np.column_stack([vp.residual(theta), vp.jacobian(theta)])
    g0 = c.T @ c
    scale = np.sqrt(np.outer(np.diag(g0), np.diag(g0)))
    assert np.max(np.abs(g - g0) / scale) < 1e-9
    r = _r_from_gram(g)
    assert np.max(np.abs(r.T @ r - g0) / scale) < 1e-9


def test_projected_jacobian_after_the_failed_gram_test_against_householder_qr():
    """Background poles far outside the band make the basis ill-conditioned, so
    ``_VarPro.gram`` refuses the Schur complement (None) and ``jacobian`` reuses its
    (AᵀA)⁻¹AᵀD: J = (I − P)D against P = QQᵀ from LAPACK's Householder QR of the weighted
    basis (formed here independently), to 1e-9 of each column's norm; and the same
    Jacobian when no Gram test ran before it."""
    x = np.linspace(0.5, 1.0, 600)
    p = np.array([0.6 - 0.01j, 0.75 - 0.012j, 0.9 - 0.015j, 3.0 - 0.3j, 4.0 - 0.3j])
    rng = np.random.default_rng(2)
    h = rng.normal(size=x.size) + 1j * rng.normal(size=x.size)
    wr, wi = np.full(x.size, 2.0), np.full(x.size, 3.0)
    theta = np.c_[p.real, p.imag].ravel()
    vp = _VarPro(np.zeros(p.size, bool), x, h, wr, wi)
    assert vp.gram(theta) is None                       # the fall-back path is taken
    j_cached = vp.jacobian(theta)
    # independent: the weighted real basis and derivative columns from the model itself
    wgt = np.r_[wr, wi]
    cols = []
    for q in p:
        d1, d2 = 1.0 / (x - q), 1.0 / (x + np.conj(q))
        cols += [d1 - d2, 1j * (d1 + d2)]
    cols.append(np.ones_like(x, dtype=complex))
    a = np.vstack([np.c_[[c.real for c in cols]].T, np.c_[[c.imag for c in cols]].T])
    a *= wgt[:, None]
    qm, _ = np.linalg.qr(a)
    c = np.linalg.lstsq(a, np.r_[h.real, h.imag] * wgt, rcond=None)[0]
    res = c[0:-1:2] + 1j * c[1:-1:2]
    dcols = []
    for q, r in zip(p, res, strict=True):
        d1, d2 = 1.0 / (x - q), 1.0 / (x + np.conj(q))
        s, t = r * d1 ** 2 + np.conj(r) * d2 ** 2, r * d1 ** 2 - np.conj(r) * d2 ** 2
        dcols += [s, 1j * t]
    d = np.vstack([np.c_[[c.real for c in dcols]].T, np.c_[[c.imag for c in dcols]].T])
    d *= wgt[:, None]
    j_ref = d - qm @ (qm.T @ d)
    scale = np.linalg.norm(d, axis=0)
    assert np.max(np.abs(j_cached - j_ref) / scale) < 1e-9
    fresh = _VarPro(np.zeros(p.size, bool), x, h, wr, wi).jacobian(theta)
    assert np.max(np.abs(j_cached - fresh) / scale) < 1e-12


def test_model_order_spread_reusing_the_scans_vector_fits_is_the_same():
    """``order_spread`` given the order scan's vector fits (as ``extract_poles`` does)
    against fitting every neighbouring order afresh: the same σ_model and orders."""
    truth, w, h, s = _neighbours(3)
    spec = spectrum_from_arrays(w, h, sigma=s)
    weight, given = _weights(spec)
    n0 = 2
    fitted = {n: vector_fit(w, h, weight=weight, n_pairs=n, n_iter=8, tol=1e-10, fast=True)
              for n in (3, 5)}
    fit = refine(fitted[3], w, h, sigma_re=spec.sigma_re, sigma_im=spec.sigma_im)
    kw = dict(sigma_given=given, band=spec.band, sigma_re=spec.sigma_re,
              sigma_im=spec.sigma_im)
    a = order_spread(fit.model, n0, w, h, weight, **kw)
    b = order_spread(fit.model, n0, w, h, weight, fitted=fitted, **kw)
    assert a.orders == b.orders == [4, 5, 6]
    np.testing.assert_allclose(b.sigma_re, a.sigma_re, rtol=1e-9, atol=0)
    np.testing.assert_allclose(b.sigma_im, a.sigma_im, rtol=1e-9, atol=0)
    assert np.any(a.sigma_re > 0)



def test_basis_and_derivatives_with_axis_poles_against_the_index_array_constructions():
    """With overdamped (axis) poles first, last and in a row, the real basis and the
    derivative columns written by runs of slices (``_fill_columns``) against the
    constructions by index arrays they replace: the complex basis of ``_linear_basis``
    stacked [Re; Im] (bit for bit), and the pole columns of the full model's Jacobian
    (``_model_and_jac``, weighted), to 1e-13 of each column's norm."""
    x = np.linspace(0.5, 1.0, 300)
    p = np.array([-0.3j, 0.6 - 0.01j, 0.7 - 0.012j, -0.5j, -0.6j, 0.9 - 0.015j, -0.8j])
    axis = p.real == 0
    a, _, _ = refine_mod._real_basis(p, axis, x)
    phi, _, _ = refine_mod._linear_basis(p, axis, x)
    np.testing.assert_array_equal(a, np.vstack([phi.real, phi.imag]))
    rng = np.random.default_rng(4)
    h = rng.normal(size=x.size) + 1j * rng.normal(size=x.size)
    wr, wi = rng.uniform(1, 2, x.size), rng.uniform(1, 2, x.size)
    vp = refine_mod._VarPro(axis, x, h, wr, wi)
    theta = np.concatenate([[-q.imag] if ax else [q.real, q.imag]
                            for q, ax in zip(p, axis, strict=True)])
    d = vp._derivatives(theta)
    c = vp._solve(theta)[4]
    res, minf = refine_mod._residues_from_linear(c, axis)
    model = PoleModel(p, res, minf)
    lay = refine_mod._Layout(model)
    v, cols, i = [], [], 0
    for q, r, ax in zip(p, res, axis, strict=True):
        if ax:
            v += [-q.imag, r.imag]
            cols.append(i)
            i += 2
        else:
            v += [q.real, q.imag, r.real, r.imag]
            cols += [i, i + 1]
            i += 4
    _, jac = refine_mod._model_and_jac(np.array(v + [minf]), lay, x, True)
    ref = np.vstack([jac.real * wr[:, None], jac.imag * wi[:, None]])[:, cols]
    assert d.shape == ref.shape
    assert np.max(np.abs(d - ref) / np.linalg.norm(ref, axis=0)) < 1e-13

