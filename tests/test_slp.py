"""The hard-sphere SLP relaxation (simulate.packing.slp) and ``relaxation="slp"`` of settle."""

import dataclasses
import math
from types import SimpleNamespace

import numpy as np
import pytest
from test_settle import GLASS, independent_net_forces, small_params

import simulate.packing.slp as slp
from simulate.model.container import Container
from simulate.packing.params import PackingParams
from simulate.packing.settle import make_grains, settle
from simulate.packing.slp import hertz_start, relax_hard_spheres, unstable_modes

R = 1e-3


def _grains(n, width, length):
    p = PackingParams(n_spheres=n, radius=R, container=Container(width, length))
    return make_grains(p, np.full(n, R))


def _independent_balance(pos, radii, weights, length, pi, pj, pf, wi, wn, wf):
    """Σ forces per sphere (N, 3) by a plain loop over the contacts (normals from positions)."""
    net = np.zeros((len(radii), 3))
    net[:, 2] -= weights
    for a, b, f in zip(pi, pj, pf, strict=True):
        d = pos[b] - pos[a]
        d[1] -= length * round(d[1] / length)
        nhat = d / math.sqrt(d @ d)
        net[a] -= f * nhat
        net[b] += f * nhat
    for a, nvec, f in zip(wi, wn, wf, strict=True):
        net[a] -= f * np.asarray(nvec)
    return net


def test_sphere_in_the_pocket_of_two_rows_has_the_analytic_position_and_force_sums():
    """Width 4.2 R, periodic length 6 R: a row of three touching floor spheres on each wall
    (x = R and 3.2 R, y = R, 3 R, 5 R) and one sphere dropped between them. It rests in a
    pocket of four (y = 2 R k) at x = 2.1 R, z = R + h, h = √(4 − 1.1² − 1) R; the four
    contacts are one more than its statics fixes, so only their sums are unique: vertical
    balance Σ F = 2 m g R/h, horizontal Σ F (left) = Σ F (right) = m g R/h, so each wall
    carries 0.55 m g R/h and the floor 7 m g."""
    rows = [(x, y) for x in (R, 3.2 * R) for y in (R, 3 * R, 5 * R)]
    start = np.array([[x, y, R] for x, y in rows] + [[2.1 * R, 1.7 * R, 4 * R]])
    g = _grains(7, 4.2 * R, 6 * R)
    hs = relax_hard_spheres(start, g)
    assert hs.message.startswith("converged")
    x = hs.positions
    h = math.sqrt(4 - 1.21 - 1) * R
    assert x[:6, [0, 2]] == pytest.approx(start[:6, [0, 2]], abs=1e-12 * R)
    assert x[6, 0] == pytest.approx(2.1 * R, abs=1e-9 * R)
    assert x[6, 2] == pytest.approx(R + h, abs=1e-9 * R)
    assert math.remainder(x[6, 1] - x[0, 1] - R, 2 * R) == pytest.approx(0, abs=1e-9 * R)
    mg = float(g.weights[0])
    on_top = (hs.pair_i == 6) | (hs.pair_j == 6)
    assert np.count_nonzero(on_top) <= 4
    assert hs.pair_force[on_top].sum() / mg == pytest.approx(2 * R / h, rel=1e-7)
    walls = {}
    for nvec, f in zip(hs.wall_normal, hs.wall_force, strict=True):
        walls[tuple(nvec)] = walls.get(tuple(nvec), 0.0) + f / mg
    assert walls[(0.0, 0.0, -1.0)] == pytest.approx(7.0, rel=1e-7)
    assert walls[(-1.0, 0.0, 0.0)] == pytest.approx(0.55 * R / h, rel=1e-7)
    assert walls[(1.0, 0.0, 0.0)] == pytest.approx(0.55 * R / h, rel=1e-7)
    assert not np.any(hs.wall_sphere == 6)


@pytest.fixture(scope="module")
def bed():
    """40 spheres inserted into the test_settle box, relaxed as hard spheres."""
    from simulate.packing.placement import insert_spheres

    p = small_params()
    rng = np.random.default_rng(p.seed)
    radii = np.full(p.n_spheres, R)
    g = make_grains(p, radii)
    start = insert_spheres(radii, p.container, rng, p.insertion_fraction)
    return g, start, relax_hard_spheres(start, g)


def test_lp_bed_has_no_overlap_and_its_duals_balance_gravity(bed):
    g, start, hs = bed
    assert hs.message.startswith("converged")
    x = hs.positions
    # overlaps by a plain loop over all pairs, the walls and the floor
    worst = -math.inf
    for a in range(g.n):
        for b in range(a + 1, g.n):
            d = x[b] - x[a]
            d[1] -= g.length * round(d[1] / g.length)
            worst = max(worst, 2 * R - math.sqrt(d @ d))
    worst = max(worst, float((R - x[:, 2]).max()), float((R - x[:, 0]).max()),
                float((x[:, 0] - (g.width - R)).max()))
    assert worst <= 1e-9 * R
    assert np.all(hs.pair_force >= 0) and np.all(hs.wall_force >= 0)
    net = _independent_balance(x, g.radii, g.weights, g.length, hs.pair_i, hs.pair_j,
                               hs.pair_force, hs.wall_sphere, hs.wall_normal, hs.wall_force)
    assert (np.linalg.norm(net, axis=1) / g.weights).max() < 1e-8
    # every force-bearing contact is closed (a dual > 0 only on an active constraint)
    d = x[hs.pair_j] - x[hs.pair_i]
    d[:, 1] -= g.length * np.rint(d[:, 1] / g.length)
    assert np.abs(np.linalg.norm(d, axis=1) - 2 * R).max() < 1e-9 * R
    # the weight's energy fell (the bed sank) and the history's drops add up to it
    assert hs.energy_drop > 0
    drops = sum(h["energy_drop_J"] for h in hs.history)
    assert drops == pytest.approx(float(np.sum(g.weights * (start[:, 2] - x[:, 2]))), rel=1e-9)
    assert hs.energy_drop == pytest.approx(drops, rel=1e-9)


def test_hertz_start_overlaps_are_those_of_the_lp_forces(bed):
    g, _, hs = bed
    xh, info = hertz_start(hs, g)
    d = xh[hs.pair_j] - xh[hs.pair_i]
    d[:, 1] -= g.length * np.rint(d[:, 1] / g.length)
    delta = 2 * R - np.linalg.norm(d, axis=1)
    e_pair = GLASS.plane_strain_modulus / 2
    force = 4 / 3 * e_pair * math.sqrt(R / 2) * np.maximum(delta, 0) ** 1.5
    big = hs.pair_force > 1e-3 * float(g.weights[0])
    assert force[big] == pytest.approx(hs.pair_force[big], rel=1e-3)
    assert info["max_overlap_m"] < 1e-5 * R


def test_a_sphere_balanced_on_another_is_found_unstable():
    """One sphere exactly on top of another on the floor, at their Hertz overlaps: a saddle
    of the energy. Sideways, the pre-stress term −(F/r)(I − n̂n̂) of the pair is the only
    stiffness (the floor has none sideways), so the pair's opposite sideways motion has the
    curvature −2F/r = −m g/(R − δ/2) along x and along y; the joint slide has zero."""
    g = _grains(2, 8 * R, 8 * R)
    mg = float(g.weights[0])
    e_pair = GLASS.plane_strain_modulus / 2
    e_wall = GLASS.plane_strain_modulus
    d_pair = (0.75 * mg / (e_pair * math.sqrt(R / 2))) ** (2 / 3)
    d_floor = (0.75 * 2 * mg / (e_wall * math.sqrt(R))) ** (2 / 3)
    pos = np.array([[4 * R, 4 * R, R - d_floor], [4 * R, 4 * R, 3 * R - d_floor - d_pair]])
    vals, vecs = unstable_modes(pos, g, k=5)
    assert vals.size == 2
    assert vals == pytest.approx([-2 * mg / (2 * R - d_pair)] * 2, rel=1e-6)
    v = vecs.reshape(2, 3, -1)
    assert np.abs(v[:, 2]).max() < 1e-6                       # sideways only
    assert v[0] == pytest.approx(-v[1], abs=1e-6)             # opposite motions


def test_settle_with_slp_balances_every_sphere_by_the_independent_loop():
    p = small_params(n_spheres=40, seed=3, relaxation="slp")
    pk = settle(p, progress=False)
    assert pk.converged
    stage = pk.stages[0]
    assert stage["name"] == "SLP" and stage["stable"] is True and stage["steps"] > 0
    # Newton first (no FIRE step), from a Hertz start within FIRE's hand-over tolerance
    assert pk.stages[1]["name"] == "FIRE" and pk.stages[1]["steps"] == 0
    assert pk.stages[2]["name"] == "Newton" and pk.stages[2]["residual_start"] < p.fire_tol
    c = p.container
    net = independent_net_forces(pk.positions, pk.positions_lo, pk.radii, c.width, c.length,
                                 p.gravity, GLASS)
    weight = GLASS.density * 4 / 3 * math.pi * pk.radii ** 3 * p.gravity
    assert (np.linalg.norm(net, axis=1) / weight).max() <= p.tol
    again = settle(p, progress=False)
    assert np.array_equal(again.positions, pk.positions)     # reproducible with the seed
    other = settle(dataclasses.replace(p, seed=4), progress=False)
    assert not np.array_equal(other.positions, pk.positions)


def test_relaxation_must_be_known():
    with pytest.raises(ValueError, match="relaxation must be one of"):
        PackingParams(n_spheres=10, relaxation="cg")


def test_slp_settle_that_runs_out_of_newton_steps_raises_not_converged():
    from simulate.packing.settle import NotConvergedError

    p = small_params(n_spheres=40, seed=3, relaxation="slp", max_newton_steps=1,
                     max_fire_steps=10)
    with pytest.raises(NotConvergedError, match="did not converge") as info:
        settle(p, progress=False)
    pk = info.value.packing
    assert pk is not None and not pk.converged and pk.residual > p.tol
    assert pk.stages[0]["name"] == "SLP"


def test_free_motion_penalty_keeps_spheres_that_gain_nothing_in_place():
    """A sphere falling onto the floor gains nothing by moving sideways: with the cost
    ε Σ|Δx| it lands straight below its start; its floor force is its weight."""
    g = _grains(2, 8 * R, 8 * R)
    start = np.array([[2.5 * R, 3.3 * R, 1.7 * R], [6.1 * R, 1.9 * R, R]])
    hs = relax_hard_spheres(start, g, penalty=1e-7)
    assert hs.message.startswith("converged")
    assert hs.positions[:, :2] == pytest.approx(start[:, :2], abs=1e-12 * R)
    assert hs.positions[:, 2] == pytest.approx([R, R], abs=1e-12 * R)
    assert sorted(hs.wall_force / g.weights[0]) == pytest.approx([1.0, 1.0], rel=1e-6)
    assert hs.pair_force.size == 0


def test_lp_bed_with_the_penalty_has_no_overlap_and_balanced_duals(bed):
    g, start, _ = bed
    hs = relax_hard_spheres(start, g, penalty=1e-7)
    assert hs.message.startswith("converged") and hs.max_overlap <= 1e-9 * R
    assert np.all(hs.pair_force >= 0) and np.all(hs.wall_force >= 0)
    net = _independent_balance(hs.positions, g.radii, g.weights, g.length, hs.pair_i,
                               hs.pair_j, hs.pair_force, hs.wall_sphere, hs.wall_normal,
                               hs.wall_force)
    assert (np.linalg.norm(net, axis=1) / g.weights).max() < 1e-6


def test_a_failed_lp_after_a_kick_hands_the_last_hertz_start_on(monkeypatch):
    # an LP that fails in a later cycle (HiGHS once returned "model_status Unknown" on a
    # kicked near-rest bed) must not end the settle: the first cycle's Hertz start goes on
    real_modes, real_linprog = slp.unstable_modes, slp.linprog
    calls = {"modes": 0, "lp_after_kick": 0}

    def modes_once_unstable(pos, grains, k=6):
        calls["modes"] += 1
        vals, vecs = real_modes(pos, grains, k)
        if calls["modes"] == 1:      # report the first Hertz start as a saddle
            e = np.zeros((3 * grains.n, 1))
            e[2, 0] = 1.0
            return np.array([-1.0]), e
        return vals, vecs

    def failing_after_kick(*args, **kwargs):
        if calls["modes"] >= 1:
            calls["lp_after_kick"] += 1
            return SimpleNamespace(status=4, message="numerical difficulties (forced)")
        return real_linprog(*args, **kwargs)

    monkeypatch.setattr(slp, "unstable_modes", modes_once_unstable)
    monkeypatch.setattr(slp, "linprog", failing_after_kick)
    p = small_params(n_spheres=40, seed=3, relaxation="slp")
    pk = settle(p, progress=False)
    assert calls["lp_after_kick"] == 1
    stage = pk.stages[0]
    assert stage["name"] == "SLP" and stage["stable"] is False
    assert len(stage["cycles"]) == 2 and stage["cycles"][1]["lps"] is None
    assert "HiGHS failed" in stage["cycles"][1]["message"]
    assert "the last Hertz start handed on" in stage["message"]
    assert pk.converged
    c = p.container
    net = independent_net_forces(pk.positions, pk.positions_lo, pk.radii, c.width, c.length,
                                 p.gravity, GLASS)
    weight = GLASS.density * 4 / 3 * math.pi * pk.radii ** 3 * p.gravity
    assert (np.linalg.norm(net, axis=1) / weight).max() <= p.tol


def test_a_failed_lp_in_the_first_cycle_is_an_error(monkeypatch):
    monkeypatch.setattr(slp, "linprog",
                        lambda *a, **k: SimpleNamespace(status=4, message="forced"))
    with pytest.raises(RuntimeError, match="HiGHS failed at iteration 1: forced"):
        settle(small_params(n_spheres=40, seed=3, relaxation="slp"), progress=False)
