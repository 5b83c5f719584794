"""ξ at heavy damping (invert.xi.heavy) against exact roots of damped networks."""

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

from invert.analysis import analyze
from invert.dos import ks_distance
from invert.modes import ModeSet
from invert.xi.heavy import (
    fit_xi_median,
    fit_xi_overdamped,
    fit_xi_whole,
    split_axis,
)


def _proportional(rng, n, xi):
    """Eq. 9 / Eq. 24 roots of n modes with ω0 spread over both sides of 2/ξ."""
    w0 = np.sort(rng.uniform(0.1, 6.0, n)) * 2 / xi
    u = xi * w0 / 2
    ud = u < 1
    under = w0[ud] * np.sqrt(1 - u[ud] ** 2) - 0.5j * xi * w0[ud] ** 2
    r = w0[~ud] * np.sqrt(u[~ud] ** 2 - 1)
    plus, minus = xi * w0[~ud] ** 2 / 2 - r, xi * w0[~ud] ** 2 / 2 + r
    return w0, under, plus, minus


def test_proportional_damping_gives_xi_exactly_from_the_roots():
    rng = np.random.default_rng(11)
    xi = 3e-4
    w0, under, plus, minus = _proportional(rng, 200, xi)
    s = rng.permutation(np.concatenate([plus, minus]))
    for split in ("count", "threshold", "auto"):
        od = fit_xi_overdamped(s, xi_start=0.5 * xi, split=split, n_boot=50, seed=1)
        assert od.value == pytest.approx(xi, rel=1e-12), split
        assert od.ci95[0] <= xi <= od.ci95[1]
    m, _ = split_axis(s, xi, "count")
    np.testing.assert_array_equal(m, s * xi >= 2)          # both rules agree under B = K
    whole = fit_xi_whole(under, s, xi_od=xi, minus=m, n_boot=0)
    assert whole.value == pytest.approx(xi, rel=1e-12)
    med = fit_xi_median(-2 * under.imag / np.abs(under) ** 2)
    assert med.value == pytest.approx(xi, rel=1e-12)


def test_whole_estimator_is_the_trace_of_eq23_over_tr_k():
    # light, non-proportional damping (every mode underdamped): Σ over all 2n roots of
    # −Im ω equals ξ tr B̃ exactly (the trace of Eq. 23's A), and the estimator is that
    # sum over Σ |ω|²; check it against tr B̃ from the matrices, not from the roots
    rng = np.random.default_rng(5)
    n = 40
    m = random_masses(rng, n)
    K = spring_network(rng, n)
    B = K + 0.4 * psd_perturbation(rng, n)
    xi = 0.02 / undamped_truth(K, m).omega0.max()
    meas = measured_modes(damped_roots(K, m, xi * B))
    assert np.all(meas.kind == "underdamped")
    w = meas.omega
    est = fit_xi_whole(w, n_boot=0)
    tr_b = np.sum(np.diag(B) / m)                           # tr M^-1/2 B M^-1/2
    assert est.value * np.sum(np.abs(w) ** 2) == pytest.approx(xi * tr_b, rel=1e-10)


def test_median_interval_covers_the_population_median():
    # the order-statistic interval is distribution-free: ≥ 95 % coverage on a skewed law
    rng = np.random.default_rng(3)
    hits68 = hits95 = 0
    trials = 400
    for _ in range(trials):
        x = rng.lognormal(0.0, 0.8, 31)                     # population median 1
        e = fit_xi_median(x)
        hits68 += e.ci68[0] <= 1.0 <= e.ci68[1]
        hits95 += e.ci95[0] <= 1.0 <= e.ci95[1]
    assert hits95 / trials >= 0.93
    assert 0.62 <= hits68 / trials <= 0.85


def test_split_rules_and_their_refusals():
    rng = np.random.default_rng(2)
    xi = 1e-3
    _, _, plus, minus = _proportional(rng, 101, xi)
    s = np.concatenate([plus, minus])
    # only the fast roots listed: auto must not split them in halves by count
    m, used = split_axis(minus, xi, "auto")
    assert used == "threshold" and m.all()
    m, used = split_axis(s, xi, "auto")
    assert used == "count" and m.sum() == minus.size
    # an odd list: the middle root goes by the threshold
    m, used = split_axis(s[:-1], xi, "count")
    assert m.sum() in (minus.size - 1, minus.size)
    with pytest.raises(ValueError, match="one branch"):
        fit_xi_overdamped(minus, xi_start=xi, split="threshold", n_boot=0)
    with pytest.raises(ValueError, match="at least 4"):
        fit_xi_overdamped(s[:3], n_boot=0)
    with pytest.raises(ValueError, match="finite"):
        fit_xi_overdamped(np.r_[s, np.nan], n_boot=0)


def test_bootstrap_interval_is_seeded():
    rng = np.random.default_rng(8)
    _, _, plus, minus = _proportional(rng, 80, 2e-3)
    s = np.concatenate([plus, minus]) * (1 + 0.05 * rng.standard_normal(2 * plus.size))
    a = fit_xi_overdamped(s, n_boot=200, seed=4)
    b = fit_xi_overdamped(s, n_boot=200, seed=4)
    assert a.ci68 == b.ci68 and a.ci95 == b.ci95
    assert a.ci95[0] < a.ci68[0] < a.value < a.ci68[1] < a.ci95[1]


def test_heavy_nonproportional_damping_recommended_not_worse_than_median_baseline():
    # B = K + ΔB at a damping where most modes are overdamped: the DOS of the recommended
    # ξ (overdamped roots for Eq. 25) against the exact undamped spectrum (eigh) is not
    # worse than the plain reading (median ξ_n of the underdamped modes, then Eq. 25)
    rng = np.random.default_rng(21)
    n = 120
    m = random_masses(rng, n)
    K = spring_network(rng, n, p=0.3)
    B = K + 0.5 * psd_perturbation(rng, n, scale=np.trace(K) / n)
    truth = undamped_truth(K, m).omega0
    for f in (0.6, 1.0):                      # 77 and 20 of 120 modes underdamped
        xi = f * 2.0 / np.median(truth)
        meas = measured_modes(damped_roots(K, m, xi * B))
        modes = ModeSet.from_omega(meas.omega)
        auto = analyze(modes, n_boot=0).datasets["0"]
        assert auto.xi_dos.estimator == "overdamped"
        ud = meas.kind == "underdamped"
        xi_n = -2 * meas.omega[ud].imag / np.abs(meas.omega[ud]) ** 2
        base = analyze(modes, xi=float(np.median(xi_n)), n_boot=0).datasets["0"]
        ks_auto = ks_distance(auto.omega0(), truth)[0]
        ks_base = ks_distance(base.omega0(), truth)[0]
        assert auto.omega0().size == truth.size             # every mode counted once
        assert ks_auto <= ks_base + 1e-12, (f, ks_auto, ks_base)
