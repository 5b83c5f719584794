"""Tests of invert/xi: ξ from the circle of Eq. 11 and the diagnostics.

Truth is built here, independently of the code under test: Eq. 9 for
proportional damping, the roots of λ² + (α + βω0²)λ + ω0² = 0 (numpy.roots)
for classical damping C = αM + βK, points on a given circle, and seeded
Gaussian noise with known σ.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from invert import xi as circle
from invert.xi.diagnostics import _circle_problem

EST = ("wls", "robust", "bootstrap")


def fit(name, omega, sre=None, sim=None, **kw):
    if name == "bootstrap":
        kw.setdefault("n_boot", 200)
    return circle.ESTIMATORS[name](omega, sre, sim, **kw)


def eq9(w0, xi):
    """ω⁺ of Eq. 9 (B = K): −iξω0²/2 + ω0 √(1 − (ξω0/2)²), rad/s."""
    w0 = np.asarray(w0, dtype=float)
    return -0.5j * xi * w0**2 + w0 * np.sqrt(1.0 - (0.5 * xi * w0) ** 2)


def rayleigh_modes(w0, alpha, beta):
    """4th-quadrant ω = iλ from the roots of λ² + (α + βω0²) λ + ω0² = 0."""
    out = []
    for w in w0:
        lam = np.roots([1.0, alpha + beta * w * w, w * w])
        om = 1j * lam
        assert np.all(np.abs(om.real) > 0), "choose parameters that keep every mode underdamped"
        out.append(om[om.real > 0][0])
    return np.array(out)


def noisy(rng, w0, xi, rel_lo=0.002, rel_hi=0.02):
    """Eq. 9 modes with Gaussian noise of known, mode-dependent σ (same on Re and Im)."""
    om = eq9(w0, xi)
    s = rng.uniform(rel_lo, rel_hi, om.size) * np.abs(om)
    return om + s * (rng.standard_normal(om.size) + 1j * rng.standard_normal(om.size)), s


def chi2_circle_free(omega, sx, sy, a, b, g):
    """Geometric circle χ² written out independently of invert.xi."""
    du, dv = omega.real - a, omega.imag - b
    D = np.sqrt(du**2 + dv**2)
    sd = np.sqrt((du * sx) ** 2 + (dv * sy) ** 2) / D
    return float(np.sum(((np.hypot(a, b) - g - D) / sd) ** 2))


# ----------------------------------------------------------------------------- exact data


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("frac", [1e-4, 0.3, 0.999])
def test_exact_circle_every_estimator_recovers_xi(seed, frac):
    rng = np.random.default_rng(seed)
    w0 = rng.uniform(1.0, 1.0e4, 60) * 10.0 ** rng.uniform(-2, 2)
    xi = frac * 2.0 / w0.max()                       # all modes underdamped
    om = eq9(w0, xi)
    np.testing.assert_allclose(circle.xi_per_mode(om), xi, rtol=1e-12)
    for name in EST:
        for sig in (None, 1e-3 * np.abs(om)):
            e = fit(name, om, sig, sig)
            assert abs(e.value / xi - 1) < 1e-8, (name, sig is None, e.value, xi)
            tol = 1e-12 * xi                          # percentiles of rounding-level scatter
            assert e.ci68[0] - tol <= e.value <= e.ci68[1] + tol
            assert e.ci95[0] <= e.ci68[0] and e.ci68[1] <= e.ci95[1] and e.n_modes == 60
            if sig is None:                           # no σ: errors from the (zero) scatter
                assert e.stderr < 1e-8 * xi


def test_exact_circle_third_quadrant_mirror_gives_same_xi():
    w0 = np.linspace(10, 90, 30)
    om = eq9(w0, 0.01)
    mixed = np.where(np.arange(30) % 2 == 0, om, -np.conj(om))     # ω⁻ = −(ω⁺)*
    for name in EST:
        assert fit(name, mixed).value == pytest.approx(0.01, rel=1e-10)


def test_undamped_modes_give_xi_zero():
    om = np.linspace(1.0, 50.0, 20) + 0j
    for name in EST:
        assert fit(name, om).value == 0.0
        e = fit(name, om, 0.01, 0.01)
        assert abs(e.value) < 1e-12 and e.ci95[0] >= 0.0


# ----------------------------------------------------------------------------- Rayleigh


@pytest.mark.parametrize("seed", [3, 4])
def test_rayleigh_damping_recovered_and_flagged(seed):
    rng = np.random.default_rng(seed)
    w0 = rng.uniform(20.0, 100.0, 80)
    alpha, beta = 5.0, 0.004                         # α + βω0² < 2ω0 for every mode
    om = rayleigh_modes(w0, alpha, beta)
    np.testing.assert_allclose(np.abs(om), w0, rtol=1e-12)          # |ω| = ω0 exactly
    r = circle.fit_rayleigh(om)
    assert r.alpha == pytest.approx(alpha, rel=1e-6)
    assert r.beta == pytest.approx(beta, rel=1e-6)
    assert r.significance > 1e3
    fc = circle.fit_free_circle(om)
    # −2 Im ω = α + β|ω|²: centre (0, −1/β), r² = 1/β² − α/β, so the origin is outside
    assert fc.centre_re == pytest.approx(0.0, abs=1e-8 / beta)
    assert fc.centre_im == pytest.approx(-1.0 / beta, rel=1e-8)
    assert fc.radius == pytest.approx(math.sqrt(1 / beta**2 - alpha / beta), rel=1e-8)
    assert fc.origin_offset_sigma > 1e3 and fc.centre_offaxis_sigma < 3
    tr = circle.xi_trend(om)
    assert tr.slope < 0 and tr.significance > 3         # ξ_n = β + α/|ω|² falls with |ω|
    v = circle.proportional_verdict(r, fc, tr)
    assert not v.consistent
    assert "Rayleigh α" in v.reason and "origin" in v.reason
    assert v.tests["rayleigh_alpha"] > 3 and v.tests["circle_centre_offaxis"] < 3
    # with σ given the same data are just as inconsistent
    s = 1e-6 * np.abs(om)
    assert not circle.proportional_verdict(circle.fit_rayleigh(om, s, s),
                                           circle.fit_free_circle(om, s, s),
                                           circle.xi_trend(om, s, s)).consistent


@pytest.mark.parametrize("frac", [1e-4, 0.5, 0.999])
def test_exact_proportional_damping_is_consistent(frac):
    w0 = np.random.default_rng(5).uniform(1.0, 300.0, 100)
    xi = frac * 2.0 / w0.max()
    om = eq9(w0, xi)
    for sig in (None, 1e-4 * np.abs(om)):
        r = circle.fit_rayleigh(om, sig, sig)
        assert r.beta == pytest.approx(xi, rel=1e-8)
        assert abs(r.alpha) < 1e-8 * xi * w0.max() ** 2
        fc = circle.fit_free_circle(om, sig, sig)
        tr = circle.xi_trend(om, sig, sig)
        v = circle.proportional_verdict(r, fc, tr)
        assert v.consistent, v.reason
        assert all(s < 1.0 for s in v.tests.values())


def test_noisy_proportional_damping_is_consistent_and_rayleigh_unbiased():
    rng = np.random.default_rng(6)
    w0 = rng.uniform(30.0, 100.0, 400)
    om, s = noisy(rng, w0, 0.012)
    r = circle.fit_rayleigh(om, s, s)
    assert abs(r.alpha) < 4 * r.alpha_err and abs(r.beta - 0.012) < 4 * r.beta_err
    v = circle.proportional_verdict(r, circle.fit_free_circle(om, s, s), circle.xi_trend(om, s, s))
    assert v.consistent, v.reason


# ----------------------------------------------------------------------------- free circle


def test_free_circle_exact_data():
    w0 = np.random.default_rng(7).uniform(5.0, 50.0, 40)
    xi = 0.03
    fc = circle.fit_free_circle(eq9(w0, xi))
    assert fc.centre_re == pytest.approx(0.0, abs=1e-8 / xi)
    assert fc.centre_im == pytest.approx(-1.0 / xi, rel=1e-8)
    assert fc.radius == pytest.approx(1.0 / xi, rel=1e-8)
    assert fc.details["xi_from_radius"] == pytest.approx(xi, rel=1e-8)
    assert fc.centre_offaxis_sigma == 0.0 and fc.origin_offset_sigma == 0.0


@pytest.mark.parametrize("aniso", [False, True])
def test_free_circle_detects_shifted_centre(aniso):
    rng = np.random.default_rng(8)
    a0, b0, r0 = 6.0, -40.0, 41.0                  # off axis; origin 0.44 inside
    phi = rng.uniform(-0.2, 1.3, 150)
    om = a0 + 1j * b0 + r0 * np.exp(1j * phi)
    om = om[om.imag < 0]
    sx = np.full(om.size, 0.05)
    sy = sx * (3.0 if aniso else 1.0)
    om = om + sx * rng.standard_normal(om.size) + 1j * sy * rng.standard_normal(om.size)
    fc = circle.fit_free_circle(om, sx, sy)
    assert abs(fc.centre_re - a0) < 4 * fc.centre_re_err
    assert abs(fc.centre_im - b0) < 4 * fc.centre_im_err
    assert abs(fc.radius - r0) < 4 * fc.radius_err
    g0 = math.hypot(a0, b0) - r0
    assert abs(fc.origin_offset - g0) < 4 * fc.origin_offset_err
    assert fc.centre_offaxis_sigma > 10
    v = circle.proportional_verdict(None, fc, None)
    assert not v.consistent and "off the imaginary axis" in v.reason
    # the fit sits at the minimum of the χ² written out independently here
    best = chi2_circle_free(om, sx, sy, fc.centre_re, fc.centre_im, fc.origin_offset)
    assert best == pytest.approx(fc.result.chisqr, rel=1e-9)
    for i, h in enumerate((fc.centre_re_err, fc.centre_im_err, fc.origin_offset_err)):
        for sgn in (-1, 1):
            p = [fc.centre_re, fc.centre_im, fc.origin_offset]
            p[i] += sgn * 0.1 * h
            assert chi2_circle_free(om, sx, sy, *p) > best


@pytest.mark.parametrize("aniso", [False, True])
def test_free_circle_on_many_modes_equals_a_full_lmfit_fit(aniso):
    """Above 40000 modes lmfit fits the R factor of the Jacobian at the Gauss-Newton optimum:
    parameters, errors and χ² equal those of a plain lmfit fit of every mode (numerical
    Jacobian, tight tolerances) of the χ² written out here."""
    import lmfit

    rng = np.random.default_rng(22)
    n, a0, b0, r0 = 45000, 3.0, -400.0, 401.0
    om = a0 + 1j * b0 + r0 * np.exp(1j * rng.uniform(-0.4, 1.2, n))
    sx = rng.uniform(0.05, 0.2, n)
    sy = sx * (2.5 if aniso else 1.0)
    om = om + sx * rng.standard_normal(n) + 1j * sy * rng.standard_normal(n)
    fc = circle.fit_free_circle(om, sx, sy)
    assert "linearised" in fc.details["fit_on"] and fc.result.ndata == n
    x, y = om.real, om.imag

    def resid(p):
        a, b, g = p["a"].value, p["b"].value, p["g"].value
        du, dv = x - a, y - b
        D = np.sqrt(du**2 + dv**2)
        return (np.hypot(a, b) - g - D) * D / np.sqrt((du * sx) ** 2 + (dv * sy) ** 2)

    p = lmfit.Parameters()
    for k, v in (("a", 2.0), ("b", -390.0), ("g", 0.0)):
        p.add(k, value=v)
    ref = lmfit.minimize(resid, p, scale_covar=False, xtol=1e-13, ftol=1e-13)
    assert fc.result.chisqr == pytest.approx(ref.chisqr, rel=1e-10)
    assert fc.result.chisqr == pytest.approx(
        chi2_circle_free(om, sx, sy, fc.centre_re, fc.centre_im, fc.origin_offset), rel=1e-10)
    S = max(1.0, math.sqrt(ref.redchi))           # the Birge factor
    for k, v, e in (("a", fc.centre_re, fc.centre_re_err), ("b", fc.centre_im, fc.centre_im_err),
                    ("g", fc.origin_offset, fc.origin_offset_err)):
        assert abs(v - ref.params[k].value) < 1e-4 * ref.params[k].stderr, k
        assert e == pytest.approx(ref.params[k].stderr * S, rel=1e-4), k
    assert f"# data points      = {n}" in fc.fit_report


def test_free_circle_jacobian_matches_finite_differences():
    rng = np.random.default_rng(9)
    om = eq9(rng.uniform(5, 50, 30), 0.03)
    sx, sy = rng.uniform(0.01, 0.1, 30), rng.uniform(0.01, 0.1, 30)
    fcn, jac = _circle_problem(np.abs(om.real), om.imag, sx, sy, iso=False)[:2]
    import lmfit

    p = lmfit.Parameters()
    for k, v in (("a", 0.7), ("b", -30.0), ("g", 0.4)):
        p.add(k, value=v)
    J = jac(p).copy()
    for i, k in enumerate("abg"):
        h = 1e-6 * max(1.0, abs(p[k].value))
        v0 = p[k].value
        p[k].value = v0 + h
        fp = fcn(p).copy()
        p[k].value = v0 - h
        fm = fcn(p).copy()
        p[k].value = v0
        np.testing.assert_allclose(J[i], (fp - fm) / (2 * h), rtol=1e-5, atol=1e-7)


# ----------------------------------------------------------------------------- outliers


@pytest.mark.parametrize("with_sigma", [True, False])
def test_robust_keeps_value_with_20_percent_gross_outliers(with_sigma):
    rng = np.random.default_rng(10)
    w0 = rng.uniform(30.0, 100.0, 200)
    xi = 0.012
    om = eq9(w0, xi)
    s = 0.003 * np.abs(om)
    om = om + s * (rng.standard_normal(om.size) + 1j * rng.standard_normal(om.size))
    bad = rng.choice(om.size, 40, replace=False)             # 20 % gross outliers
    om[bad] = om[bad].real + 3.0j * om[bad].imag
    sig = s if with_sigma else None
    rob = circle.fit_xi_robust(om, sig, sig)
    wls = circle.fit_xi_wls(om, sig, sig)
    assert abs(rob.value - xi) < 3 * rob.stderr
    assert abs(wls.value - xi) > 10 * rob.stderr
    assert rob.details["n_rejected"] >= 40 and not rob.inliers[bad].any()
    boot = circle.fit_xi_bootstrap(om, sig, sig, n_boot=100)
    assert circle.recommend({"wls": wls, "robust": rob, "bootstrap": boot}) == "robust"


# ----------------------------------------------------------------------------- coverage


@pytest.mark.parametrize("with_sigma", [True, False])
def test_coverage_of_68_percent_intervals(with_sigma):
    rng = np.random.default_rng(11)
    xi, n_draws, n = 0.012, 500, 40
    hits = {name: 0 for name in EST}
    for _ in range(n_draws):
        w0 = rng.uniform(30.0, 100.0, n)
        if with_sigma:
            om, s = noisy(rng, w0, xi)
        else:                                      # equal isotropic σ, not told to the fit
            s = np.full(n, 0.4)
            om = eq9(w0, xi) + s * (rng.standard_normal(n) + 1j * rng.standard_normal(n))
        sig = s if with_sigma else None
        for name in EST:
            e = fit(name, om, sig, sig, **({"seed": int(rng.integers(2**31))}
                                           if name == "bootstrap" else {}))
            hits[name] += e.ci68[0] <= xi <= e.ci68[1]
    for name, h in hits.items():
        assert 0.60 <= h / n_draws <= 0.76, (name, h / n_draws)


def test_birge_factor_protects_against_understated_sigma():
    rng = np.random.default_rng(12)
    w0 = rng.uniform(30.0, 100.0, 300)
    om, s = noisy(rng, w0, 0.012)
    good = circle.fit_xi_wls(om, s, s)
    low = circle.fit_xi_wls(om, s / 5, s / 5)              # σ understated 5-fold
    assert low.details["birge_factor"] == pytest.approx(5.0, rel=0.2)
    assert low.stderr == pytest.approx(good.stderr, rel=0.2)
    assert good.details["birge_factor"] < 1.2 and good.details["p_value"] > 1e-3
    boot = circle.fit_xi_bootstrap(om, s / 5, s / 5, n_boot=100)
    ests = {"wls": low, "robust": circle.fit_xi_robust(om, s / 5, s / 5), "bootstrap": boot}
    assert circle.recommend(ests) == "bootstrap"
    assert circle.recommend({"wls": good, "robust": circle.fit_xi_robust(om, s, s)}) == "wls"


# ----------------------------------------------------------------------------- invariances


def test_scaling_omega_scales_xi_and_permuting_changes_nothing():
    rng = np.random.default_rng(13)
    om, s = noisy(rng, rng.uniform(30.0, 100.0, 50), 0.012)
    perm = rng.permutation(om.size)
    for name in EST:
        base = fit(name, om, s, s)
        for c in (1e-3, 7.0, 1e4):
            e = fit(name, c * om, c * s, c * s)
            assert e.value == pytest.approx(base.value / c, rel=1e-9), (name, c)
            assert e.stderr == pytest.approx(base.stderr / c, rel=1e-6), (name, c)
            np.testing.assert_allclose(e.ci95, np.array(base.ci95) / c, rtol=1e-6)
        e = fit(name, om[perm], s[perm], s[perm])
        assert e.value == pytest.approx(base.value, rel=1e-12)
        assert e.stderr == pytest.approx(base.stderr, rel=1e-9)
        np.testing.assert_allclose(e.ci68, base.ci68, rtol=1e-9)
    r, r7 = circle.fit_rayleigh(om, s, s), circle.fit_rayleigh(7 * om, 7 * s, 7 * s)
    assert r7.alpha == pytest.approx(7 * r.alpha, rel=1e-6)
    assert r7.beta == pytest.approx(r.beta / 7, rel=1e-9)
    assert r7.significance == pytest.approx(r.significance, rel=1e-6)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), c=st.floats(1e-3, 1e3), n=st.integers(3, 60))
def test_wls_and_robust_scale_and_permutation_invariant(seed, c, n):
    rng = np.random.default_rng(seed)
    w0 = rng.uniform(1.0, 10.0, n)
    xi = rng.uniform(0.01, 0.19)
    om = eq9(w0, xi) * (1 + 1e-3 * rng.standard_normal(n))
    om = om.real + 1j * np.minimum(om.imag, 0.0)
    perm = rng.permutation(n)
    for f in (circle.fit_xi_wls, circle.fit_xi_robust):
        base = f(om).value
        assert f(c * om[perm]).value == pytest.approx(base / c, rel=1e-8)


def test_bootstrap_is_seeded():
    rng = np.random.default_rng(14)
    om, s = noisy(rng, rng.uniform(30.0, 100.0, 30), 0.012)
    a = circle.fit_xi_bootstrap(om, s, s, n_boot=300, seed=5)
    b = circle.fit_xi_bootstrap(om, s, s, n_boot=300, seed=5)
    c = circle.fit_xi_bootstrap(om, s, s, n_boot=300, seed=6)
    np.testing.assert_array_equal(a.replicates, b.replicates)
    assert a.ci68 == b.ci68 and a.stderr == b.stderr
    assert not np.array_equal(a.replicates, c.replicates) and a.stderr != c.stderr
    assert a.value == c.value                                   # the full-sample statistic
    m = circle.fit_xi_bootstrap(om, s, s, n_boot=300, statistic="median")
    assert m.value == pytest.approx(np.median(circle.xi_per_mode(om)), rel=1e-15)


def test_bootstrap_large_n_path_matches_definition():
    """The bincount path (large n) resamples like fancy indexing: compare on its own seed."""
    rng = np.random.default_rng(15)
    n = 5000
    om, s = noisy(rng, rng.uniform(30.0, 100.0, n), 0.012)
    e = circle.fit_xi_bootstrap(om, s, s, n_boot=400, seed=1)       # n·n_boot > block size
    wls = circle.fit_xi_wls(om, s, s)
    assert e.value == pytest.approx(wls.value, rel=1e-9)
    assert e.stderr == pytest.approx(wls.stderr, rel=0.15)
    assert e.ci68[0] < e.value < e.ci68[1]
    m = circle.fit_xi_bootstrap(om, s, s, n_boot=50, seed=1, statistic="median")
    xs = np.sort(circle.xi_per_mode(om))
    assert m.value == pytest.approx(np.median(xs), rel=1e-15)
    assert np.all((m.replicates >= xs[0]) & (m.replicates <= xs[-1]))


# ----------------------------------------------------------------------------- per mode


def test_xi_per_mode_err_matches_finite_differences():
    rng = np.random.default_rng(16)
    om, s = noisy(rng, rng.uniform(30.0, 100.0, 20), 0.012)
    sx, sy = s, 2 * s

    def xi_of(x, y):
        return -2 * y / (x * x + y * y)

    h = 1e-6 * np.abs(om)
    dx = (xi_of(om.real + h, om.imag) - xi_of(om.real - h, om.imag)) / (2 * h)
    dy = (xi_of(om.real, om.imag + h) - xi_of(om.real, om.imag - h)) / (2 * h)
    np.testing.assert_allclose(circle.xi_per_mode_err(om, sx, sy),
                               np.hypot(dx * sx, dy * sy), rtol=1e-6)
    assert np.isnan(circle.xi_per_mode_err(om, np.nan, sy)).all()


# ----------------------------------------------------------------------------- trend


def test_trend_recovers_a_known_slope():
    w0 = np.linspace(20.0, 100.0, 50)
    xi_n = 0.01 * (1.0 + 0.3 * (w0 - 60.0) / 80.0)           # ξ_n linear in |ω| = ω0
    om = np.array([eq9(w, x) for w, x in zip(w0, xi_n, strict=True)])
    tr = circle.xi_trend(om)
    assert tr.slope == pytest.approx(0.01 * 0.3 / 80.0, rel=1e-8)
    assert tr.intercept + tr.slope * (60.0 - tr.omega_ref) == pytest.approx(0.01, rel=1e-8)
    assert tr.relative_change == pytest.approx(0.3 / 1.0 * 80 / 80 * 0.01 / tr.intercept,
                                               rel=1e-8)
    assert tr.significance > 1e3
    assert circle.xi_trend(eq9(w0, 0.01)).significance == 0.0


# ----------------------------------------------------------------------------- inputs


def test_too_few_modes_raise_clear_errors():
    om = eq9(np.array([10.0]), 0.01)
    for name in EST:
        with pytest.raises(ValueError, match="at least 2 underdamped modes, got 1"):
            fit(name, om)
    om3 = eq9(np.array([10.0, 20.0, 30.0]), 0.01)
    with pytest.raises(ValueError, match="at least 4"):
        circle.fit_free_circle(om3)
    with pytest.raises(ValueError, match="at least 3"):
        circle.fit_rayleigh(om3[:2])
    with pytest.raises(ValueError, match="at least 3"):
        circle.xi_trend(om3[:2])
    with pytest.raises(ValueError, match="collinear"):
        circle.fit_free_circle(np.array([1 - 1j, 2 - 2j, 3 - 3j, 4 - 4j]))
    with pytest.raises(ValueError, match="same"):
        circle.xi_trend(np.array([3 - 1j, 3 - 1j, 3 - 1j]))


def test_bad_inputs_name_the_index():
    om = eq9(np.linspace(10, 50, 5), 0.01)
    bad = om.copy()
    bad[2] = 1 + 0.5j
    with pytest.raises(ValueError, match=r"omega\[2\].*Im ω > 0"):
        circle.fit_xi_wls(bad)
    bad[2] = np.nan
    with pytest.raises(ValueError, match=r"omega\[2\].*not finite"):
        circle.fit_xi_robust(bad)
    bad[2] = 0
    with pytest.raises(ValueError, match=r"omega\[2\] = 0"):
        circle.xi_per_mode(bad)
    s = np.full(5, 0.1)
    s[3] = -1
    with pytest.raises(ValueError, match=r"sigma_re\[3\]"):
        circle.fit_xi_wls(om, s, 0.1)
    s[3] = np.inf
    with pytest.raises(ValueError, match=r"sigma_im\[3\]"):
        circle.fit_xi_wls(om, 0.1, s)
    with pytest.raises(ValueError, match="infinite weight"):
        circle.fit_xi_wls(om, np.zeros(5), np.zeros(5))
    with pytest.raises(ValueError, match="entries for 5 modes"):
        circle.fit_xi_wls(om, np.ones(4), None)
    with pytest.raises(ValueError, match="n_boot"):
        circle.fit_xi_bootstrap(om, n_boot=3)
    with pytest.raises(ValueError, match="statistic"):
        circle.fit_xi_bootstrap(om, statistic="mean")


def test_missing_sigma_rules():
    rng = np.random.default_rng(17)
    om, s = noisy(rng, rng.uniform(30.0, 100.0, 40), 0.012)
    plain = circle.fit_xi_wls(om)
    assert not plain.details["weighted"]
    nan = circle.fit_xi_wls(om, np.full(40, np.nan), np.full(40, np.nan))
    assert not nan.details["weighted"] and nan.value == plain.value
    part = s.copy()
    part[:10] = np.nan                                    # filled with the median of the rest
    e = circle.fit_xi_wls(om, part, s)
    filled = s.copy()
    filled[:10] = np.median(s[10:])
    ref = circle.fit_xi_wls(om, filled, s)
    assert e.details["n_sigma_filled"] == 10
    assert e.value == pytest.approx(ref.value, rel=1e-13)
    only_im = circle.fit_xi_wls(om, None, s)              # Re σ given nowhere: take Im's
    assert only_im.value == pytest.approx(circle.fit_xi_wls(om, s, s).value, rel=1e-13)
    d = circle.CircleData.from_arrays(om, s, s)
    assert circle.fit_xi_wls(d).value == circle.fit_xi_wls(om, s, s).value
    with pytest.raises(ValueError, match="either inside the CircleData"):
        circle.fit_xi_wls(d, s, s)


def test_results_are_json_ready():
    rng = np.random.default_rng(18)
    om, s = noisy(rng, rng.uniform(30.0, 100.0, 40), 0.012)
    ests = {name: fit(name, om, s, s) for name in EST}
    for e in ests.values():
        d = e.to_dict()
        json.dumps(d, allow_nan=False)
        assert {"value", "stderr", "ci68", "ci95", "estimator", "unit", "n_modes"} <= set(d)
        assert d["unit"] == "s" and len(d["ci68"]) == 2 and "fit_report" not in d
    w = ests["wls"].to_dict()
    assert {"chisqr", "redchi", "aic", "bic"} <= set(w)
    assert "[[Fit Statistics]]" in ests["wls"].fit_report
    r, fc, tr = (circle.fit_rayleigh(om, s, s), circle.fit_free_circle(om, s, s),
                 circle.xi_trend(om, s, s))
    for obj in (r, fc, tr, circle.proportional_verdict(r, fc, tr)):
        json.dumps(obj.to_dict(), allow_nan=False)
    assert {"alpha", "alpha_err", "beta", "beta_err"} <= set(r.to_dict())


# --------------------------------------------------------------------- sufficient statistics


def _full_lmfit(resid, jac, names, starts, scale_covar):
    """Reference: lmfit on every data row of the linear model (its exact Jacobian ``jac``,
    p x n), nothing reduced; checked against numpy's least squares (QR/SVD)."""
    import lmfit

    p = lmfit.Parameters()
    for nm, v in zip(names, starts, strict=True):
        p.add(nm, value=v)
    res = lmfit.minimize(lambda q: resid(*[q[nm].value for nm in names]), p, method="leastsq",
                         scale_covar=scale_covar, Dfun=lambda q: jac, col_deriv=1)
    r0 = resid(*np.zeros(len(names)))
    sol = np.linalg.lstsq(jac.T, -r0, rcond=None)[0]
    np.testing.assert_allclose([res.params[nm].value for nm in names], sol, rtol=1e-10)
    return res


def _var_e(omega, sx, sy, k):
    """Effective variance of ξ|ω|² + 2 Im ω at ξ = k (module docstring), written out here."""
    x, y = np.abs(omega.real), omega.imag
    return 4.0 * ((k * x * sx) ** 2 + ((1.0 + k * y) * sy) ** 2)


def _assert_same_fit(res, ref, names):
    for nm in names:
        assert res.params[nm].value == pytest.approx(ref.params[nm].value, rel=1e-10), nm
        assert res.params[nm].stderr == pytest.approx(ref.params[nm].stderr, rel=1e-10), nm
    for key in ("chisqr", "redchi"):
        assert getattr(res, key) == pytest.approx(getattr(ref, key), rel=1e-10), key
    for key in ("aic", "bic"):  # n log(χ²/n) + ...: a relative 1e-10 in χ² is n·1e-10 here
        assert getattr(res, key) == pytest.approx(getattr(ref, key), abs=1e-10 * ref.ndata), key
    assert (res.ndata, res.nfree) == (ref.ndata, ref.nfree)
    if len(names) == 2:
        a, b = names
        assert res.params[a].correl[b] == pytest.approx(ref.params[a].correl[b], rel=1e-10)


@pytest.mark.parametrize("with_sigma", [True, False])
def test_linear_fits_on_sufficient_statistics_equal_full_fits(with_sigma):
    """WLS ξ, Rayleigh and trend are fitted by lmfit on the R factor of the weighted design
    matrix: parameters, errors and χ² statistics equal a plain lmfit fit of every mode."""
    rng = np.random.default_rng(21)
    n, xi = 3000, 1e-3
    w0 = rng.uniform(0.05, 0.95, n) * 2 / xi
    om, s = noisy(rng, w0, xi)
    om = om.real + 1j * np.minimum(om.imag, 0.0)
    sx = sy = s if with_sigma else np.ones(n)
    sre = sim = s if with_sigma else None
    a, b = np.abs(om) ** 2, 2 * om.imag
    d = circle.CircleData.from_arrays(om, sre, sim)

    est = circle.fit_xi_wls(d)
    k = est.value
    sw = 1 / np.sqrt(_var_e(om, sx, sy, k))   # weights frozen at the self-consistent ξ
    ref = _full_lmfit(lambda q: (q * a + b) * sw, np.array([a * sw]), ["xi"], [0.9 * k],
                      not with_sigma)
    _assert_same_fit(est.result, ref, ["xi"])
    assert est.result.ndata == n and "sufficient statistics" in est.details["fit_on"]

    ray = circle.fit_rayleigh(d)
    sw = 1 / np.sqrt(_var_e(om, sx, sy, ray.beta))
    ref = _full_lmfit(lambda al, be: (al + be * a + b) * sw, np.array([sw, a * sw]),
                      ["alpha", "beta"], [0.0, 0.9 * ray.beta], not with_sigma)
    _assert_same_fit(ray.result, ref, ["alpha", "beta"])

    tr = circle.xi_trend(d)
    kk = tr.details["xi_weights_at"]
    sw = a / np.sqrt(_var_e(om, sx, sy, kk))  # 1/σ(ξ_n)
    xn, t = -b / a, np.abs(om) - tr.omega_ref
    ref = _full_lmfit(lambda c0, c1: (xn - c0 - c1 * t) * sw, np.array([-sw, -t * sw]),
                      ["intercept", "slope"], [0.9 * kk, 0.0], not with_sigma)
    _assert_same_fit(tr.result, ref, ["intercept", "slope"])
    # the fit report is lmfit's, with the full data's statistics
    assert f"# data points      = {n}" in est.fit_report


def test_verdict_says_plainly_when_nothing_could_be_tested():
    v = circle.proportional_verdict(None, None, None,
                                    skipped={"rayleigh": "fit_rayleigh needs at least 3 "
                                                         "underdamped modes, got 2"})
    assert v.tested is False and v.consistent is True
    assert "could not be tested" in v.reason and "needs at least 3" in v.reason
    d = v.to_dict()
    assert d["tested"] is False and isinstance(d["consistent"], bool)
    rng = np.random.default_rng(0)
    om, s = noisy(rng, rng.uniform(10, 900, 50), 1e-3)
    om = om.real + 1j * np.minimum(om.imag, 0.0)
    v = circle.proportional_verdict(circle.fit_rayleigh(om, s, s), None, None,
                                    skipped={"free_circle": "not run"})
    assert v.tested is True and "not run" in v.reason
