"""Undamped frequencies (Eqs. 18, 25) against independent spring-network truth."""

from __future__ import annotations

import numpy as np
import pytest
from networks import (
    critical_margin,
    damped_roots,
    measured_modes,
    random_masses,
    spring_network,
    undamped_truth,
)

from invert.modes import overdamped_branch
from invert.undamped import abs_omega_err, omega0_overdamped, omega0_underdamped


@pytest.fixture(scope="module")
def network():
    rng = np.random.default_rng(11)
    n = 80
    m = random_masses(rng, n)
    K = spring_network(rng, n, p=0.5)
    return m, K, undamped_truth(K, m)


# ξ in units of 2/ω_max: all underdamped, and two with many overdamped modes;
# chosen so that no mode is within 1e-3 (relative) of critical damping.
@pytest.mark.parametrize("factor", [1e-4, 0.3, 1.6, 3.0])
def test_omega0_recovers_every_undamped_mode_once(network, factor):
    m, K, truth = network
    xi = factor * 2.0 / truth.omega0.max()
    assert critical_margin(truth.omega0, xi) > 1e-3
    meas = measured_modes(damped_roots(K, m, xi * K))
    under = meas.omega[meas.kind == "underdamped"]
    over = meas.omega[meas.kind == "overdamped"]
    w_under, _ = omega0_underdamped(under)
    branch = overdamped_branch(np.abs(over), xi)
    w_over, _ = omega0_overdamped(np.abs(over), None, xi)
    assert np.all(np.isnan(w_over[branch == "+"]))
    assert np.all(np.isfinite(w_over[branch == "-"]))
    # one − root per overdamped mode: every undamped mode counted exactly once
    assert np.count_nonzero(branch == "-") == np.count_nonzero(branch == "+") == over.size // 2
    counted = np.sort(np.concatenate([w_under, w_over[branch == "-"]]))
    assert counted.size == truth.omega0.size
    np.testing.assert_allclose(counted, truth.omega0, rtol=1e-8, atol=0)
    # the partial sets are where the truth says: underdamped below 2/ξ, overdamped above
    assert np.all(w_under < 2.0 / xi)
    assert np.all(w_over[branch == "-"] > 2.0 / xi)


def test_plus_branch_roots_are_the_partners_of_minus_roots():
    # a proportional overdamped pair: |ω±| = ξω0²/2 ∓ ω0 sqrt((ξω0/2)² − 1)  (Eq. 24)
    omega0 = np.array([3.0, 5.0, 40.0])
    xi = 1.0
    u = xi * omega0 / 2
    plus = xi * omega0**2 / 2 - omega0 * np.sqrt(u**2 - 1)
    minus = xi * omega0**2 / 2 + omega0 * np.sqrt(u**2 - 1)
    assert np.all(overdamped_branch(plus, xi) == "+")
    assert np.all(overdamped_branch(minus, xi) == "-")
    w, err = omega0_overdamped(np.concatenate([plus, minus]), 0.0, xi)
    assert np.all(np.isnan(w[:3])) and np.all(np.isnan(err[:3]))
    np.testing.assert_allclose(w[3:], omega0, rtol=1e-13)
    # critical point: |ω| = 2/ξ maps to ω0 = 2/ξ
    np.testing.assert_allclose(omega0_overdamped([2.0 / xi], 0.0, xi)[0], [2.0 / xi])


def test_underdamped_error_matches_monte_carlo():
    rng = np.random.default_rng(3)
    omega = np.array([3.0 - 0.5j, 1.0 - 2.0j, 0.2 - 0.01j])
    sre = np.array([0.02, 0.01, 0.003])
    sim = np.array([0.01, 0.03, 0.001])
    w0, err = omega0_underdamped(omega, sre, sim)
    np.testing.assert_allclose(w0, np.abs(omega))
    draws = omega[None, :] + rng.standard_normal((200_000, 3)) * sre + 1j * (
        rng.standard_normal((200_000, 3)) * sim)
    np.testing.assert_allclose(err, np.abs(draws).std(axis=0), rtol=0.02)


def test_overdamped_error_matches_monte_carlo():
    rng = np.random.default_rng(4)
    xi, xi_err = 0.5, 0.01
    a = np.array([5.0, 8.0, 30.0])  # all > 2/ξ = 4
    sa = np.array([0.05, 0.1, 0.2])
    w0, err = omega0_overdamped(a, sa, xi, xi_err)
    n = 400_000
    ad = a + rng.standard_normal((n, 3)) * sa
    xd = xi + rng.standard_normal((n, 1)) * xi_err
    mc = (ad / np.sqrt(xd * ad - 1)).std(axis=0)
    np.testing.assert_allclose(err, mc, rtol=0.03)
    # ξ's part alone and the measurement part alone
    _, e_xi = omega0_overdamped(a, 0.0, xi, xi_err)
    _, e_a = omega0_overdamped(a, sa, xi, 0.0)
    np.testing.assert_allclose(err, np.hypot(e_xi, e_a), rtol=1e-12)
    assert np.all(e_xi > 0) and np.all(e_a > 0)


def test_missing_sigma_semantics():
    omega = np.array([1.0 - 0.1j, 2.0 - 0.2j])
    assert np.all(np.isnan(omega0_underdamped(omega)[1]))
    assert np.all(np.isnan(abs_omega_err(omega, np.nan, np.nan)))
    # one σ given: the other contributes nothing
    np.testing.assert_allclose(abs_omega_err(omega, 0.1, np.nan), 0.1 * omega.real / np.abs(omega))
    # overdamped: without σ(|ω|) the error is ξ's part, NaN when ξ is exact
    _, e = omega0_overdamped([10.0], None, 1.0, 0.01)
    assert np.isfinite(e[0]) and e[0] > 0
    assert np.isnan(omega0_overdamped([10.0], None, 1.0, 0.0)[1][0])


@pytest.mark.parametrize("xi,xi_err", [(0.0, 0.0), (-1.0, 0.0), (np.nan, 0.0), (1.0, -0.1)])
def test_bad_xi_is_rejected(xi, xi_err):
    with pytest.raises(ValueError, match="xi"):
        omega0_overdamped([1.0], 0.0, xi, xi_err)
