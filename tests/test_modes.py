"""Tests of the mode set and the classification of modes (invert.modes)."""

import numpy as np
import pytest

from invert.modes import OVERDAMPED, UNDERDAMPED, ZERO, ModeSet, classify, overdamped_branch


def _roots_proportional(omega0: np.ndarray, xi: float) -> np.ndarray:
    """Both roots of ω² + iξω0²ω − ω0² = 0 (Eq. 9), from the quadratic formula."""
    disc = np.sqrt((1 - (xi * omega0 / 2) ** 2).astype(complex))
    return np.concatenate([-0.5j * xi * omega0**2 + omega0 * disc,
                           -0.5j * xi * omega0**2 - omega0 * disc])


def test_classes_and_branches_of_proportional_roots():
    omega0 = np.array([1.0, 2.0, 5.0, 10.0, 40.0])
    xi = 0.25  # 2/ξ = 8: modes with ω0 > 8 are overdamped
    roots = _roots_proportional(omega0, xi)
    modes = ModeSet.from_omega(np.append(roots, 0.0))
    c = classify(modes)
    expected = np.where(np.concatenate([omega0, omega0]) > 8, OVERDAMPED, UNDERDAMPED)
    np.testing.assert_array_equal(c.cls[:-1], expected)
    assert c.cls[-1] == ZERO
    assert c.counts() == {UNDERDAMPED: 6, OVERDAMPED: 4, ZERO: 1}
    over = c.mask(OVERDAMPED)
    absw = np.abs(modes.omega[over])
    branch = overdamped_branch(absw, xi)
    # |ω+| |ω−| = ω0² and the − branch lies above 2/ξ (Eq. 24)
    assert sorted(branch) == ["+", "+", "-", "-"]
    np.testing.assert_array_less(absw[branch == "+"], 2 / xi)
    np.testing.assert_array_less(2 / xi, absw[branch == "-"])


def test_axis_tolerance_uses_sigma():
    w = np.array([1e-3 - 1.0j, 1.0 - 0.5j])
    assert classify(ModeSet.from_omega(w)).cls[0] == UNDERDAMPED
    # a real part within 3σ of zero puts the root on the axis
    c = classify(ModeSet.from_omega(w, sigma_re=[1e-3, 1e-3]))
    assert list(c.cls) == [OVERDAMPED, UNDERDAMPED]


def test_zero_threshold_is_per_dataset():
    w = np.array([1e-9 - 0j, 1.0 - 0.1j, 1e-4 - 0j, 1e4 - 1j])
    modes = ModeSet.from_omega(w, dataset=["a", "a", "b", "b"])
    c = classify(modes)
    assert list(c.cls) == [ZERO, UNDERDAMPED, ZERO, UNDERDAMPED]


def test_take_renumbers_partners_and_folds():
    w = np.array([3 - 1j, -3 - 1j, 2 - 0.5j])
    modes = ModeSet.from_omega(w, partner=np.array([-1, 0, -1]))
    sub = modes.take(np.array([1, 0]))
    np.testing.assert_array_equal(sub.partner, [1, -1])
    assert modes.take(np.array([1, 2])).partner.tolist() == [-1, -1]
    np.testing.assert_array_equal(modes.omega4, [3 - 1j, 3 - 1j, 2 - 0.5j])


def test_split_keeps_order_of_first_appearance():
    modes = ModeSet.from_omega(np.ones(4) - 0.1j, dataset=["x", "b", "x", "a"])
    parts = modes.split()
    assert list(parts) == ["x", "b", "a"]
    np.testing.assert_array_equal(parts["x"].row, [1, 3])


@pytest.mark.parametrize("kw", [{"axis_rtol": -1.0}, {"zero_rtol": np.nan}])
def test_bad_tolerance_is_rejected(kw):
    with pytest.raises(ValueError, match=next(iter(kw))):
        classify(ModeSet.from_omega([1 - 1j]), **kw)


def test_integer_codes_match_labels():
    from dataclasses import replace

    from invert.modes import CLASSES, Classification

    w = np.array([1e-9 - 0j, 1.0 - 0.1j, -1e-8 - 2.0j, 5.0 - 1.0j])
    modes = ModeSet.from_omega(w, dataset=["b", "a", "b", "a"])
    codes, names = modes.dataset_codes()
    assert names == ["b", "a"] and codes.tolist() == [0, 1, 0, 1]
    assert modes.select("a").omega.tolist() == [w[1], w[3]]
    assert len(modes.select("missing")) == 0
    # a replaced mode set recomputes its codes (no stale cache)
    relabelled = replace(modes, dataset=np.array(["x", "x", "y", "x"], dtype=object))
    assert relabelled.names == ["x", "y"]
    c = classify(modes)
    np.testing.assert_array_equal(np.asarray(CLASSES, dtype=object)[c.code], c.cls)
    assert list(c.cls) == [ZERO, UNDERDAMPED, OVERDAMPED, UNDERDAMPED]
    # a Classification built from labels alone derives the same codes
    c2 = Classification(cls=c.cls, axis_rtol=0, axis_nsigma=0, zero_rtol=0, zero_atol=0)
    np.testing.assert_array_equal(c2.code, c.code)
    assert c2.counts() == {UNDERDAMPED: 2, OVERDAMPED: 1, ZERO: 1}
    assert c2.mask(OVERDAMPED).tolist() == [False, False, True, False]
