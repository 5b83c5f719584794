"""FIRE 2.0 (simulate/packing/fire.py) against an energy whose minimum is known exactly.

A harmonic energy U = ½ Σ k_i |x_i − a_i|² with per-particle stiffnesses and masses
(a diagonal M⁻¹K with known largest frequency max √(k_i/m_i)) has its minimum at the
anchors a_i; coupled springs (a chain) test the mixing of the velocity with the force.
"""

import numpy as np
import pytest

from simulate.packing.fire import FIRE2, fire2


def _chain(n, rng):
    """Springs k between neighbours of a chain, plus weak anchors: F = −K (x − a)."""
    k = rng.uniform(1.0, 3.0, n - 1)
    anchor = rng.uniform(0.1, 0.3, n)
    K = np.diag(anchor.copy())
    for e, kk in enumerate(k):
        K[e, e] += kk
        K[e + 1, e + 1] += kk
        K[e, e + 1] -= kk
        K[e + 1, e] -= kk
    return K


def test_fire_finds_the_minimum_of_a_coupled_harmonic_energy():
    rng = np.random.default_rng(4)
    n = 30
    K = _chain(n, rng)
    masses = rng.uniform(0.5, 2.0, n)
    a = rng.normal(size=(n, 3))
    w_max = float(np.sqrt(np.linalg.eigvalsh(K / np.sqrt(np.outer(masses, masses))).max()))
    records = []

    def forces(x):
        f = -K @ (x - a)
        return f, float(np.abs(f).max()), False

    run = fire2(a + rng.normal(size=(n, 3)), forces, lambda x: w_max, (1.0 / masses)[:, None],
                1e-10, 100_000, record=lambda s, r: records.append((s, r)), record_every=10)
    assert run.stopped_by == "tolerance" and run.residual <= 1e-10
    # |x − a| ≤ |K⁻¹| |F|: the exact minimum to the tolerance's reach
    bound = 1e-10 * np.sqrt(3 * n) / np.linalg.eigvalsh(K).min()
    assert np.abs(run.positions - a).max() <= bound
    assert run.dt_md == pytest.approx(0.2 / w_max)
    assert records[0][0] == 0 and all(s % 10 == 0 for s, _ in records)
    # both rounding orders of the kick reach the same minimum
    run2 = fire2(a + rng.normal(size=(n, 3)), forces, lambda x: w_max,
                 (1.0 / masses)[:, None], 1e-10, 100_000, dt_first=True)
    assert np.abs(run2.positions - a).max() <= bound


def test_fire_stops_at_its_step_limit_and_never_changes_its_start():
    rng = np.random.default_rng(5)
    n = 10
    K = _chain(n, rng)
    a = np.zeros((n, 3))
    x0 = rng.normal(size=(n, 3))
    start = x0.copy()

    def forces(x):
        f = -K @ (x - a)
        return f, float(np.abs(f).max()), False

    run = fire2(x0, forces, lambda x: 3.0, 1.0, 1e-12, 5)
    assert run.stopped_by == "step limit" and run.steps == 5
    np.testing.assert_array_equal(x0, start)
    assert FIRE2["n_delay"] == 20 and FIRE2["dt_min_factor"] == 0.02
