"""The DOS's 68 % band (invert.dos_band) against the normal law of ξ it propagates."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from invert.analysis import analyze
from invert.modes import ModeSet


def _w0(s, xi):
    return s / np.sqrt(xi * s - 1.0)            # Eq. 25


def test_band_of_one_overdamped_mode_follows_the_law_of_xi():
    # one overdamped pair (B = K, ξ0 s⁻ = 5) and ξ ~ N(ξ0, σ): its ω0 (Eq. 25, decreasing
    # in ξ) falls in [ω0(ξ0 + 1.5σ), ω0(ξ0 − 1.5σ)) with probability 0.866 > 0.8413, so
    # that bin's band is [1, 1]; the two outer bins hold it with probability 0.067 < 0.1587,
    # so theirs is [0, 0] — while the histogram at ξ0 itself is [0, 1, 0]
    xi0, sd = 1e-3, 5e-5
    w = 5.0 / xi0 / np.sqrt(5.0 - 1.0)           # ω0 with ξ0 s⁻ = 5
    r = w * np.sqrt((xi0 * w / 2) ** 2 - 1)
    s_minus, s_plus = xi0 * w**2 / 2 + r, xi0 * w**2 / 2 - r
    edges = _w0(s_minus, xi0 + np.array([4.0, 1.5, -1.5, -4.0]) * sd)
    modes = ModeSet.from_omega(np.array([-1j * s_plus, -1j * s_minus]))
    res = analyze(modes, xi=xi0, xi_err=sd, bins=edges, n_boot=0, n_band=2000, seed=3)
    od = res.dos[res.dos.part == "overdamped"]
    np.testing.assert_array_equal(od["count"], [0, 1, 0])
    np.testing.assert_array_equal(od["density_lo"], [0, 1, 0])
    np.testing.assert_array_equal(od["density_hi"], [0, 1, 0])
    p_mid = stats.norm.cdf(1.5) - stats.norm.cdf(-1.5)
    assert p_mid > 0.8413                        # the premise of the assertion above
    # a wider ξ law moves the mode out of the middle bin often: band [0, 1] there
    res = analyze(modes, xi=xi0, xi_err=3 * sd, bins=edges, n_boot=0, n_band=2000, seed=3)
    od = res.dos[res.dos.part == "overdamped"]
    assert od["density_lo"].iloc[1] == 0 and od["density_hi"].iloc[1] == 1


def test_band_without_uncertainty_is_the_histogram_and_draws_are_seeded():
    rng = np.random.default_rng(1)
    xi = 2e-3
    w0 = rng.uniform(0.2, 3.0, 60) * 2 / xi
    u = xi * w0 / 2
    ud = u < 1
    under = w0[ud] * np.sqrt(1 - u[ud] ** 2) - 0.5j * xi * w0[ud] ** 2
    r = w0[~ud] * np.sqrt(u[~ud] ** 2 - 1)
    over = -1j * np.concatenate([xi * w0[~ud] ** 2 / 2 - r, xi * w0[~ud] ** 2 / 2 + r])
    modes = ModeSet.from_omega(np.concatenate([under, over]))
    exact = analyze(modes, xi=xi, n_boot=0, n_band=50).dos
    np.testing.assert_array_equal(exact["density_lo"], exact["density"])
    np.testing.assert_array_equal(exact["density_hi"], exact["density"])
    a = analyze(modes, n_boot=100, n_band=100, seed=7).dos
    b = analyze(modes, n_boot=100, n_band=100, seed=7).dos
    np.testing.assert_array_equal(a["density_lo"], b["density_lo"])
    assert np.all(a["density_lo"] <= a["density_hi"])
    none = analyze(modes, n_boot=0, n_band=0).dos
    assert none["density_lo"].isna().all()
    with pytest.raises(ValueError, match="n_band"):
        analyze(modes, n_band=-1)
