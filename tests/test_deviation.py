"""Deviation from proportional damping (Eq. 17, Fig. 5, Fig. 6) against independent truth."""

from __future__ import annotations

import numpy as np
import pytest
from networks import (
    damped_roots,
    measured_modes,
    psd_perturbation,
    random_masses,
    spring_network,
    undamped_truth,
)

from invert.deviation import (
    DOUBT_THRESHOLD,
    critical_angle,
    delta_b,
    delta_b_bounds,
    delta_theta,
    deviation,
)


def eq9(omega0, xi):
    """4th-quadrant root of Eq. 9 (proportional damping)."""
    u = xi * omega0 / 2
    return omega0 * np.sqrt(1 - u**2) - 1j * xi * omega0**2 / 2


def one_dof(omega0, b, xi):
    """Exact 4th-quadrant root of −ω² − iωξb + ω0² = 0 (one mode, B̃_nn = b)."""
    return np.sqrt(omega0**2 - (xi * b / 2) ** 2) - 1j * xi * b / 2


def test_proportional_modes_have_zero_deviation():
    omega0 = np.geomspace(0.1, 1.9, 40)
    xi = 1.0
    w = eq9(omega0, xi)
    np.testing.assert_allclose(critical_angle(omega0, xi), np.angle(w), atol=1e-14)
    np.testing.assert_allclose(delta_theta(w, xi), 0.0, atol=1e-13)
    assert np.all(np.abs(delta_b(w, xi)) <= 1e-12 * omega0**2)


def test_sign_and_first_order_accuracy_against_eq6():
    # One mode with B̃_nn = ω0² + δ: Eq. 6 says −Im ω = ξ B̃_nn/2, so δ > 0 is deeper
    # (Δθ < 0) and must give ΔB̃ > 0; Eq. 17 is first order: its error is O(δ²).
    omega0, xi = 2.0, 0.3
    errs = []
    for delta in (0.04, 0.02, 0.01):
        for sign in (+1, -1):
            w = one_dof(omega0, omega0**2 + sign * delta, xi)
            assert np.sign(delta_theta(w, xi)) == -sign
            db = delta_b(w, xi)
            assert np.sign(db) == sign
            errs.append(abs(db - sign * delta))
    errs = np.array(errs).reshape(3, 2).max(axis=1)
    assert np.all(errs / np.array([0.04, 0.02, 0.01]) < 0.05)
    np.testing.assert_allclose(errs[:-1] / errs[1:], 4.0, rtol=0.1)


def test_fig6_bounds_analytic():
    # ξω0 = 1: u = 1/2, asin u = π/6, g = 2ω0 (√3/2)/ξ = √3 ω0²
    omega0 = np.array([1.0, 3.0])
    xi = 1.0 / omega0
    for w0, x in zip(omega0, xi, strict=True):
        lo, hi = delta_b_bounds([w0], x)
        np.testing.assert_allclose(lo, -np.pi / 6 * np.sqrt(3) * w0**2, rtol=1e-14)
        np.testing.assert_allclose(hi, np.pi / 3 * np.sqrt(3) * w0**2, rtol=1e-14)
    # a mode at the edges of the underdamped quadrant has exactly the bound's ΔB̃
    w0, x = 2.0, 0.4
    lo, hi = delta_b_bounds([w0], x)
    np.testing.assert_allclose(delta_b([w0 + 0j], x), lo, rtol=1e-14)
    np.testing.assert_allclose(delta_b([w0 * np.exp(-0.5j * np.pi)], x), hi, rtol=1e-14)
    # bounds shrink to 0 at critical damping (dashed curves of Fig. 6 meet at ω0 = 2/ξ)
    lo, hi = delta_b_bounds([2.0 / x * (1 - 1e-12)], x)
    assert abs(lo[0]) < 1e-4 and abs(hi[0]) < 1e-4


def test_no_intersection_and_doubt_flags():
    xi = 1.0
    w = np.array([0.5 - 0.1j, 1.5 - 1.0j, 3.0 - 0.5j, -1.2 - 0.6j])  # |ω|=3.04 > 2/ξ
    dev = deviation(w, xi)
    np.testing.assert_array_equal(dev.no_intersection, [False, False, True, False])
    assert np.isnan(dev.dB[2]) and np.isnan(dev.delta_theta[2]) and np.isnan(dev.dB_lo[2])
    u = xi * np.abs(w) / 2
    np.testing.assert_array_equal(dev.first_order_doubt, (u > DOUBT_THRESHOLD) & (u <= 1))
    # 3rd-quadrant entry is folded: same result as its 4th-quadrant mirror
    np.testing.assert_allclose(dev.dB[3], delta_b([1.2 - 0.6j], xi)[0], rtol=1e-14)
    with pytest.raises(ValueError, match="doubt_threshold"):
        deviation(w, xi, doubt_threshold=0.0)
    with pytest.raises(ValueError, match="xi"):
        deviation(w, -1.0)


def test_error_propagation_matches_monte_carlo():
    rng = np.random.default_rng(8)
    xi, xi_err = 0.4, 0.004
    w = np.array([1.0 - 0.25j, 2.5 - 1.5j, 4.0 - 2.0j])
    sre = np.array([0.002, 0.004, 0.003])
    sim = np.array([0.001, 0.004, 0.006])
    dev = deviation(w, xi, sigma_re=sre, sigma_im=sim, xi_err=xi_err)
    n = 200_000
    wd = w + rng.standard_normal((n, 3)) * sre + 1j * rng.standard_normal((n, 3)) * sim
    meas = np.array([delta_b(wd[:, k], xi).std() for k in range(3)])
    xs = xi + rng.standard_normal(n) * xi_err

    def eq17(w, x):  # Eq. 17 solved for ΔB̃, vectorised over ξ samples
        u = x * np.abs(w) / 2
        return -(np.angle(w) + np.arcsin(u)) * 2 * np.abs(w) * np.sqrt(1 - u**2) / x

    np.testing.assert_allclose(eq17(w, xi), delta_b(w, xi), rtol=1e-12)
    xpart = np.array([eq17(w[k], xs).std() for k in range(3)])
    np.testing.assert_allclose(dev.dB_err_meas, meas, rtol=0.03)
    np.testing.assert_allclose(dev.dB_err_xi, xpart, rtol=0.05)
    np.testing.assert_allclose(dev.dB_err, np.hypot(dev.dB_err_meas, dev.dB_err_xi), rtol=1e-12)
    # no σ given, ξ exact: unknown error
    assert np.all(np.isnan(deviation(w, xi).dB_err))


def test_measurement_error_with_some_sigma_missing_per_mode():
    """σ given per mode for Re, Im, both or neither: the error propagates the given ones
    (central differences of Eq. 17 here), NaN where neither is given."""
    rng = np.random.default_rng(12)
    n, xi = 40, 2e-3
    w = eq9(rng.uniform(50.0, 900.0, n), xi)
    sre, sim = rng.uniform(0.1, 1.0, n), rng.uniform(0.1, 1.0, n)
    sre[0::4] = np.nan                       # Re missing
    sim[1::4] = np.nan                       # Im missing
    sre[2::4] = sim[2::4] = np.nan           # neither
    got = deviation(w, xi, sigma_re=sre, sigma_im=sim).dB_err_meas

    def f(z):
        u = xi * np.abs(z) / 2
        return -(np.angle(z) + np.arcsin(u)) * 2 * np.abs(z) * np.sqrt(1 - u**2) / xi

    h = 1e-6 * np.abs(w)
    fx = (f(w + h) - f(w - h)) / (2 * h)
    fy = (f(w + 1j * h) - f(w - 1j * h)) / (2 * h)
    want = np.hypot(fx * np.nan_to_num(sre), fy * np.nan_to_num(sim))
    want[2::4] = np.nan
    np.testing.assert_allclose(got, want, rtol=1e-6)
    assert np.isnan(got[2::4]).all() and np.isfinite(np.delete(got, np.s_[2::4])).all()


def test_network_deviation_is_second_order_accurate():
    """B = K + εD: Eq. 17 inverted with the true ξ recovers ẽᵀΔB̃ẽ/ẽᵀẽ, error ∝ ε²."""
    rng = np.random.default_rng(5)
    n = 60
    m = random_masses(rng, n)
    K = spring_network(rng, n)
    D = psd_perturbation(rng, n)
    truth = undamped_truth(K, m)
    # e is M-orthonormal, so ẽ = M^{1/2}e has ẽᵀẽ = 1 and ẽᵀ M^{-1/2}DM^{-1/2} ẽ = eᵀDe
    d_nn = np.einsum("in,ij,jn->n", truth.e, D, truth.e)
    xi = 0.5 * 2.0 / truth.omega0.max()
    rms = []
    for eps in (1e-2, 5e-3):
        meas = measured_modes(damped_roots(K, m, xi * (K + eps * D)))
        assert np.all(meas.kind == "underdamped")
        w = meas.omega[np.argsort(np.abs(meas.omega))]
        # matched to the truth mode by mode (ω0 = |ω| to O(ε²), Eq. 18)
        np.testing.assert_allclose(np.abs(w), truth.omega0, rtol=1e-5)
        dev = deviation(w, xi)
        err = dev.dB - eps * d_nn
        assert np.sqrt(np.mean(err**2)) < 1e-3 * np.sqrt(np.mean((eps * d_nn) ** 2))
        assert np.all(dev.dB > 0)  # D is PSD: more damping than proportional
        assert np.all((dev.dB > dev.dB_lo) & (dev.dB < dev.dB_hi))
        rms.append(np.sqrt(np.mean(err**2)))
    assert 3.5 < rms[0] / rms[1] < 4.5
