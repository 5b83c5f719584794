"""Settled packings against independent truth: a plain-Python force loop, Hertz depths, weights."""

import json
import math
from decimal import Decimal, getcontext

import numpy as np
import pytest

from simulate.model.container import Container
from simulate.model.material import get_material
from simulate.packing.params import PackingParams
from simulate.packing.settle import NotConvergedError, settle

GLASS = get_material("glass")
R = 1e-3


def small_params(**kw):
    base = dict(n_spheres=40, radius=R, container=Container(0.006, 0.0065), seed=3)
    base.update(kw)
    return PackingParams(**base)


@pytest.fixture(scope="module")
def packing():
    return settle(small_params(), progress=False)


def independent_net_forces(pos_hi, pos_lo, radii, width, length, g_acc, mat):
    """Net force on every sphere by a plain O(N²) loop in 40-digit decimal arithmetic.

    Works from the exact configuration positions + positions_lo, the radii and
    the material constants only (Hertz: F = 4/3 E* sqrt(R*) delta^1.5).
    """
    getcontext().prec = 40
    dec = Decimal
    e = dec(2) * dec(mat.shear_modulus) * (dec(1) + dec(mat.poisson))
    plane = e / (dec(1) - dec(mat.poisson) ** 2)
    e_pair, e_wall = plane / 2, plane
    n = len(radii)
    p = [[dec(float(pos_hi[i, k])) + dec(float(pos_lo[i, k])) for k in range(3)]
         for i in range(n)]
    rad = [dec(float(r)) for r in radii]
    ly, lx = dec(float(length)), dec(float(width))
    forces = [[dec(0), dec(0), dec(0)] for _ in range(n)]
    for i in range(n):
        for j in range(i + 1, n):
            d = [p[j][k] - p[i][k] for k in range(3)]
            d[1] -= ly * (d[1] / ly).to_integral_value()  # nearest image (round half even)
            r = (d[0] ** 2 + d[1] ** 2 + d[2] ** 2).sqrt()
            delta = rad[i] + rad[j] - r
            if delta <= 0:
                continue
            rs = rad[i] * rad[j] / (rad[i] + rad[j])
            f = dec(4) / 3 * e_pair * rs.sqrt() * delta * delta.sqrt()
            for k in range(3):
                forces[i][k] -= f * d[k] / r
                forces[j][k] += f * d[k] / r
    out = np.zeros((n, 3))
    for i in range(n):
        ri = rad[i]
        for delta, axis, sign in ((ri - p[i][2], 2, 1), (ri - p[i][0], 0, 1),
                                  (ri - (lx - p[i][0]), 0, -1)):
            if delta > 0:
                forces[i][axis] += sign * dec(4) / 3 * e_wall * ri.sqrt() * delta * delta.sqrt()
        m = dec(mat.density) * dec(4) / 3 * dec(math.pi) * ri ** 3
        forces[i][2] -= m * dec(g_acc)
        out[i] = [float(v) for v in forces[i]]
    return out


def test_every_sphere_in_balance_by_independent_loop(packing):
    pk = packing
    assert pk.converged
    c = pk.params.container
    net = independent_net_forces(pk.positions, pk.positions_lo, pk.radii, c.width, c.length,
                                 pk.params.gravity, GLASS)
    weight = GLASS.density * 4 / 3 * math.pi * pk.radii ** 3 * pk.params.gravity
    res = np.linalg.norm(net, axis=1) / weight
    assert res.max() <= pk.params.tol
    # the reported residual is the true one (to the precision of the check)
    assert res.max() == pytest.approx(pk.residual, rel=1e-3, abs=1e-14)
    # every sphere, rattlers included, is in balance
    assert pk.residual <= pk.params.tol
    assert pk.residual_nonrattler <= pk.residual * (1 + 1e-3)


def test_contact_list_matches_the_configuration(packing):
    pk = packing
    c = pk.contacts
    pair = c.j >= 0
    assert np.all(c.j[pair] > c.i[pair])
    np.testing.assert_allclose(np.linalg.norm(c.normal, axis=1), 1.0, rtol=1e-14)
    assert np.all(c.overlap > 0) and np.all(c.force > 0) and np.all(c.stiffness > 0)
    e_star = np.where(pair, GLASS.plane_strain_modulus / 2, GLASS.plane_strain_modulus)
    ri = pk.radii[c.i]
    rj = pk.radii[np.maximum(c.j, 0)]
    r_star = np.where(pair, ri * rj / (ri + rj), ri)
    np.testing.assert_allclose(c.force, 4 / 3 * e_star * np.sqrt(r_star) * c.overlap ** 1.5,
                               rtol=1e-13)
    np.testing.assert_allclose(c.stiffness, 2 * e_star * np.sqrt(r_star * c.overlap), rtol=1e-13)
    # pair normals point from i to j through the nearest y image
    d = pk.positions[c.j[pair]] - pk.positions[c.i[pair]]
    d[:, 1] -= pk.params.container.length * np.rint(d[:, 1] / pk.params.container.length)
    np.testing.assert_allclose(d / np.linalg.norm(d, axis=1)[:, None], c.normal[pair],
                               atol=1e-9)
    # wall normals point from the centre to the wall
    for code, normal in ((-1, (0, 0, -1)), (-2, (-1, 0, 0)), (-3, (1, 0, 0))):
        assert np.all(c.normal[c.j == code] == normal)


def test_floor_and_walls_carry_the_weight(packing):
    pk = packing
    c = pk.contacts
    total_weight = float(np.sum(pk.masses)) * pk.params.gravity
    floor = math.fsum(c.force[c.j == -1])
    assert floor == pytest.approx(total_weight, rel=1e-10)
    lo, hi = math.fsum(c.force[c.j == -2]), math.fsum(c.force[c.j == -3])
    assert abs(lo - hi) <= 1e-10 * total_weight
    assert lo > 0  # the bed pushes on its walls


def test_one_sphere_sinks_by_the_hertz_depth():
    p = PackingParams(1, radius=R, container=Container(0.0025, 0.0045), seed=0)
    pk = settle(p, progress=False)
    m = GLASS.density * 4 / 3 * math.pi * R ** 3
    e_wall = 2 * GLASS.shear_modulus * (1 + GLASS.poisson) / (1 - GLASS.poisson ** 2)
    depth = (3 * m * p.gravity / (4 * e_wall * math.sqrt(R))) ** (2 / 3)
    sunk = math.fsum([R, -float(pk.positions[0, 2]), -float(pk.positions_lo[0, 2])])
    assert sunk == pytest.approx(depth, rel=1e-9)
    assert len(pk.contacts) == 1 and pk.contacts.j[0] == -1
    assert pk.rattlers[0]  # one contact: floppy sideways (but in balance)
    assert pk.residual <= p.tol


def test_vertical_stack_against_analytic_overlaps():
    n = 6
    width, length = 2.2 * R, 4.5 * R
    start = np.array([[width / 2, length / 2, R * (1.0 + 2.02 * k)] for k in range(n)])
    p = PackingParams(n, radius=R, container=Container(width, length), seed=0)
    pk = settle(p, initial_positions=start, progress=False)
    m = GLASS.density * 4 / 3 * math.pi * R ** 3
    w = m * p.gravity
    plane = GLASS.youngs_modulus / (1 - GLASS.poisson ** 2)
    c = pk.contacts
    z = pk.positions[:, 2] + pk.positions_lo[:, 2]
    order = np.argsort(z)
    for rank, sphere in enumerate(order):
        carried_below = (n - rank) * w  # the sphere and everything above it
        if rank == 0:
            sel = (c.i == sphere) & (c.j == -1)
            expect = (3 * carried_below / (4 * plane * math.sqrt(R))) ** (2 / 3)
        else:
            below = order[rank - 1]
            sel = ((c.i == min(sphere, below)) & (c.j == max(sphere, below)))
            expect = (3 * carried_below / (4 * (plane / 2) * math.sqrt(R / 2))) ** (2 / 3)
        assert sel.sum() == 1
        assert c.overlap[sel][0] == pytest.approx(expect, rel=1e-9)
        assert c.force[sel][0] == pytest.approx(carried_below, rel=1e-9)
    assert np.all(pk.positions[:, :2] == start[:, :2])  # the stack stays a stack
    assert len(c) == n  # n - 1 pairs and the floor, no side walls
    assert pk.residual <= p.tol


def test_same_seed_same_files(tmp_path):
    p = small_params(n_spheres=12, seed=7)
    a = settle(p, progress=False).save(tmp_path / "a")
    b = settle(p, progress=False).save(tmp_path / "b")
    assert (a / "packing.npz").read_bytes() == (b / "packing.npz").read_bytes()
    ja = json.loads((a / "packing.json").read_text())
    jb = json.loads((b / "packing.json").read_text())
    ja.pop("timing")
    jb.pop("timing")
    assert ja == jb
    c = settle(small_params(n_spheres=12, seed=8), progress=False).save(tmp_path / "c")
    assert (c / "packing.npz").read_bytes() != (a / "packing.npz").read_bytes()


def test_limits_reached_raise_with_the_unconverged_packing():
    p = small_params(n_spheres=12, max_newton_steps=1)
    with pytest.raises(NotConvergedError, match="did not converge") as info:
        settle(p, progress=False)
    pk = info.value.packing
    assert not pk.converged and pk.residual > p.tol
    with pytest.raises(ValueError, match="not converged"):
        pk.require_converged()
    pk2 = settle(p, progress=False, raise_on_failure=False)
    assert not pk2.converged


def test_callback_sees_the_residual_fall():
    seen = []
    pk = settle(small_params(n_spheres=12), progress=False,
                callback=lambda stage, step, res: seen.append((stage, res)))
    stages = [s for s, _ in seen]
    assert stages[0] == "deposition" and stages[-1] == "Newton"
    assert {"deposition", "FIRE", "Newton"} <= set(stages)
    assert seen[-1][1] == pytest.approx(pk.residual, rel=1e-12)
    assert set(pk.timing["seconds"]) >= {"placement", "deposition", "FIRE", "Newton", "total"}


def test_stage_times_include_the_fire_runs_between_newton_attempts(monkeypatch):
    import simulate.packing.settle as settle_mod

    monkeypatch.setattr(settle_mod, "NEWTON_CHUNK", 1)  # one Newton step per attempt
    pk = settle(small_params(n_spheres=12), progress=False, raise_on_failure=False)
    newton = next(s for s in pk.stages if s["name"] == "Newton")
    fire = next(s for s in pk.stages if s["name"] == "FIRE")
    assert newton["attempts"] > 1 and any(lv.get("after_newton") for lv in fire["levels"])
    assert pk.timing["stages_seconds"] == {k: pk.timing["seconds"][k]
                                           for k in ("deposition", "FIRE", "Newton")}
    t = pk.timing["seconds"]
    assert t["placement"] + t["deposition"] + t["FIRE"] + t["Newton"] <= t["total"]


@pytest.mark.parametrize("kw, match", [
    (dict(n_spheres=0), "n_spheres must be > 0"),
    (dict(n_spheres=-5), "n_spheres must be > 0"),
    (dict(n_spheres=2.5), "integer"),
    (dict(container=Container(0.0015, 0.01)), "narrower than a sphere"),
    (dict(container=Container(0.01, 0.003)), "periodic length"),
    (dict(n_spheres=10_000, container=Container(0.01, 0.01, height=0.01)), "cannot fit"),
    (dict(radius=-1e-3), "radius"),
    (dict(gravity=0.0), "gravity"),
    (dict(tol=-1.0), "tol"),
    (dict(polydispersity=0.7), "polydispersity"),
    (dict(size_distribution="bimodal"), "size_distribution"),
    (dict(max_fire_steps=-1), "max_fire_steps"),
    (dict(max_fire_steps=2.5), "max_fire_steps"),
])
def test_bad_parameters_fail_before_any_work(kw, match):
    with pytest.raises(ValueError, match=match):
        small_params(**kw)


def test_fire_step_limit_grows_with_n_unless_given():
    """Automatic: 4 × 10⁶ up to N = 10⁴, then 400 per sphere; an explicit limit is kept."""
    assert small_params().fire_step_limit == 4_000_000
    big = PackingParams(n_spheres=10_000, container=Container(0.05, 0.05))
    assert big.fire_step_limit == 4_000_000
    bigger = PackingParams(n_spheres=20_000, container=Container(0.07, 0.07))
    assert bigger.fire_step_limit == 8_000_000
    assert small_params(max_fire_steps=1234).fire_step_limit == 1234


def test_capacity_uses_kepler_bound_for_equal_spheres():
    # 0.70 of the cup is fillable in principle (< pi/sqrt(18) = 0.7405); 0.76 is not
    vol = 4 / 3 * math.pi * R ** 3
    cup = Container(0.01, 0.01, height=0.01)
    n_ok = int(0.70 * 1e-6 / vol)
    n_bad = int(0.76 * 1e-6 / vol)
    small_params(n_spheres=n_ok, container=cup)
    with pytest.raises(ValueError, match="cannot fit"):
        small_params(n_spheres=n_bad, container=cup)


def test_bad_initial_arrays():
    p = small_params(n_spheres=3)
    with pytest.raises(ValueError, match="initial positions"):
        settle(p, initial_positions=np.zeros((2, 3)), progress=False)
    with pytest.raises(ValueError, match="inside the container"):
        settle(p, initial_positions=np.full((3, 3), -1.0), progress=False)
    with pytest.raises(ValueError, match="radii"):
        settle(p, radii=np.array([1e-3, -1e-3, 1e-3]), progress=False)


def _jammed_random(n=25, seed=0, squeeze=0.97):
    """Random overlapping spheres in a small box (not in equilibrium)."""
    from simulate.packing.settle import make_grains

    rng = np.random.default_rng(seed)
    p = small_params(n_spheres=n, polydispersity=0.1, seed=seed)
    radii = 1e-3 * (1 + 0.17 * (rng.random(n) - 0.5))
    pos = np.column_stack([rng.uniform(0.8e-3, 5.2e-3, n), rng.uniform(0, 6.5e-3, n),
                           rng.uniform(0.9e-3, 4e-3, n)]) * [1, 1, squeeze]
    return p, make_grains(p, radii), pos


def test_force_kernels_agree_with_the_independent_loop():
    from simulate.packing.forces import (
        DynamicsKernel,
        NeighbourList,
        fast_contacts,
        precise_contacts,
    )

    p, grains, pos = _jammed_random()
    nl = NeighbourList(grains, skin=1e-4)
    nl.build(pos)
    ref = independent_net_forces(pos, np.zeros_like(pos), grains.radii, grains.width,
                                 grains.length, grains.gravity, GLASS)
    scale = np.abs(ref).max()
    fast = fast_contacts(pos, grains, nl).net
    kern, _ = DynamicsKernel(grains, skin=1e-4).forces(pos)
    prec = precise_contacts(pos, np.zeros_like(pos), grains, nl).net
    for got in (fast, kern, prec):
        assert np.abs(got - ref).max() <= 1e-9 * scale
    assert np.abs(prec - ref).max() <= 1e-12 * scale  # error-free overlaps
    # the split reference + displacement gives the same forces as the sum
    disp = np.random.default_rng(5).normal(scale=1e-7, size=pos.shape)
    moved = independent_net_forces(pos, disp, grains.radii, grains.width, grains.length,
                                   grains.gravity, GLASS)
    nl.build(pos + disp)
    assert np.abs(precise_contacts(pos, disp, grains, nl).net - moved).max() <= 1e-12 * scale


def test_hessian_is_the_derivative_of_the_forces():
    from simulate.packing.forces import NeighbourList, hessian, precise_contacts

    p, grains, pos = _jammed_random(n=12, seed=2)
    nl = NeighbourList(grains, skin=1e-4)
    nl.build(pos)
    zero = np.zeros_like(pos)
    st = precise_contacts(pos, zero, grains, nl)
    h = hessian(st, grains.n).toarray()
    k = hessian(st, grains.n, prestress=False).toarray()
    assert np.allclose(h, h.T, rtol=0, atol=1e-12 * np.abs(h).max())
    # K of Eq. 21 is positive semi-definite; the pre-stress term only lowers eigenvalues
    assert np.linalg.eigvalsh(k).min() > -1e-9 * np.abs(k).max()
    eps = 1e-13  # m: far below every overlap, far above the precise path's resolution
    fd = np.zeros_like(h)
    for col in range(3 * grains.n):
        d = zero.copy()
        d.flat[col] = eps
        fp = precise_contacts(pos, d, grains, nl).net.ravel()
        d.flat[col] = -eps
        fm = precise_contacts(pos, d, grains, nl).net.ravel()
        fd[:, col] = -(fp - fm) / (2 * eps)
    np.testing.assert_allclose(h, fd, rtol=0, atol=1e-6 * np.abs(h).max())
    assert not np.allclose(k, fd, rtol=0, atol=1e-9 * np.abs(h).max())  # pre-stress matters


def test_dynamics_kernel_between_rebuilds_across_the_periodic_boundary():
    """Forces after sub-skin moves (no list rebuild) against the independent loop.

    Pair images are fixed at the rebuild and wall forces are evaluated only for
    spheres that were near a wall: moves that carry spheres across y = 0 / y = L_y
    and into the walls must still give the exact forces.
    """
    from simulate.packing.forces import DynamicsKernel

    p, grains, pos = _jammed_random(n=25, seed=4)
    skin = 2e-4
    length = grains.length
    pos[:6, 1] = np.array([0.2, -0.3, 0.4, -0.1, 0.3, -0.4]) * 0.5 * skin  # at y = 0
    pos[6:9, 1] = length - np.array([0.2, 0.35, 0.1]) * 0.5 * skin  # at y = L_y
    pos[9, 0] = grains.radii[9] + 0.3 * skin  # just clear of the wall x = 0
    pos[10, 0] = grains.width - grains.radii[10] - 0.3 * skin  # and of x = L_x
    pos[11, 2] = grains.radii[11] + 0.3 * skin  # and of the floor
    kernel = DynamicsKernel(grains, skin=skin)
    kernel.forces(pos)
    builds = kernel.nl.builds
    rng = np.random.default_rng(9)
    step = rng.normal(size=pos.shape)
    step *= 0.15 * skin / np.abs(step).max()  # |step| <= 0.45 skin < skin/2: no rebuild
    step[:6, 1] = -np.sign(pos[:6, 1]) * 0.4 * skin  # cross y = 0 (both ways)
    step[6:9, 1] = 0.4 * skin  # cross y = L_y
    step[9, 0], step[10, 0], step[11, 2] = -0.4 * skin, 0.4 * skin, -0.4 * skin  # touch
    for frac in (0.5, 1.0):
        moved = pos + frac * step
        got, rebuilt = kernel.forces(moved)
        assert not rebuilt and kernel.nl.builds == builds
        ref = independent_net_forces(moved, np.zeros_like(moved), grains.radii, grains.width,
                                     length, grains.gravity, GLASS)
        assert np.abs(got - ref).max() <= 1e-9 * np.abs(ref).max()
    # the moves did bring the spheres onto the walls and across the periodic boundary
    assert moved[9, 0] < grains.radii[9] and moved[10, 0] > grains.width - grains.radii[10]
    assert moved[11, 2] < grains.radii[11]
    assert np.any(moved[:9, 1] < 0) and np.any(moved[:9, 1] > length)


def _newton_from(packing, x, **kw):
    """Run settle.newton from centres x (m); its result and the residuals it recorded."""
    import time

    import simulate.packing.settle as settle_mod

    grains = settle_mod.make_grains(packing.params, packing.radii)
    seen = []
    mon = settle_mod._Monitor(False, lambda stage, step, res: seen.append(res),
                              time.perf_counter())
    nr = settle_mod.newton(x, grains, packing.params.tol, 40, mon,
                           settle_mod.StageLog("Newton"), **kw)
    return nr, seen


def test_newton_stops_when_diverging_and_keeps_its_best_configuration(packing):
    # outside the quadratic basin: every sphere displaced by ~1e-5 R (overlaps are ~1e-6 R);
    # on this draw the unrestricted run converges through a residual twice its start
    pk = packing
    x = pk.positions + np.random.default_rng(3).normal(0.0, 1e-5 * R, pk.positions.shape)
    free, hist = _newton_from(pk, x, divergence=math.inf)
    rises = [k for k, h in enumerate(hist) if h > 1.5 * hist[0]]
    assert free.converged and rises, "precondition: converges after rising 1.5x above its start"
    k = rises[0]
    nr, seen = _newton_from(pk, x, divergence=1.5)
    assert "diverging" in nr.message and not nr.converged
    assert seen[:k + 1] == hist[:k + 1]  # the same iterates up to the rise, then it stopped
    best = min(hist[:k + 1])
    assert nr.residual == best < hist[k] and seen[-1] == best
    # the configuration returned is the one with that residual (independent force loop)
    hi, lo = nr.ref, nr.disp
    c = pk.params.container
    net = independent_net_forces(hi, lo, pk.radii, c.width, c.length, pk.params.gravity, GLASS)
    weight = GLASS.density * 4 / 3 * math.pi * pk.radii ** 3 * pk.params.gravity
    assert np.max(np.linalg.norm(net, axis=1) / weight) == pytest.approx(best, rel=1e-6)
    with pytest.raises(ValueError, match="divergence must be > 1"):
        _newton_from(pk, x, divergence=1.0)
