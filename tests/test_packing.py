"""Packing result: files, rattler rule, coordination, stresses and depth profiles."""

import json
import math

import numpy as np
import pytest

from simulate.model.contacts import Contacts
from simulate.model.container import Container
from simulate.packing.params import PackingParams
from simulate.packing.result import Packing, find_rattlers, slab_volumes
from simulate.packing.settle import settle


@pytest.fixture(scope="module")
def packing():
    p = PackingParams(30, radius=1e-3, container=Container(0.006, 0.0065), seed=11,
                      polydispersity=0.1)
    return settle(p, progress=False)


def _contacts(pairs):
    """Contacts from (i, j) pairs, unit forces, normals along z."""
    i = np.array([a for a, _ in pairs])
    j = np.array([b for _, b in pairs])
    k = len(pairs)
    one = np.ones(k)
    return Contacts(i=i, j=j, normal=np.tile([0.0, 0.0, 1.0], (k, 1)), overlap=one * 1e-9,
                    force=one, stiffness=one, distance=one)


def test_rattler_rule_is_iterative():
    # 3 touches only 1 -> rattler; 1 (touching 0, 2, 3) is then left with 2 -> rattler;
    # 0 and 2 keep the floor and both walls (3 contacts) -> held
    c = _contacts([(0, -1), (0, -2), (0, -3), (0, 1), (1, 2), (1, 3), (2, -1), (2, -2),
                   (2, -3)])
    assert find_rattlers(4, c).tolist() == [False, True, False, True]
    # force-free contacts do not count: without the wall x=Lx the whole chain collapses
    c2 = Contacts(*(getattr(c, f) for f in ("i", "j", "normal", "overlap")),
                  force=np.where(c.j == -3, 0.0, 1.0), stiffness=c.stiffness,
                  distance=c.distance)
    assert find_rattlers(4, c2).tolist() == [True, True, True, True]


def test_save_load_bit_identical(packing, tmp_path):
    out = packing.save(tmp_path / "pk")
    back = Packing.load(out)
    for name in ("positions", "positions_lo", "radii", "masses"):
        a, b = getattr(packing, name), getattr(back, name)
        assert a.dtype == b.dtype and a.shape == b.shape and np.all(a == b)
    for f in ("i", "j", "normal", "overlap", "force", "stiffness", "distance"):
        assert np.all(getattr(packing.contacts, f) == getattr(back.contacts, f))
    assert np.all(back.rattlers == packing.rattlers)
    assert back.params == packing.params
    assert back.to_json_dict() == json.loads((out / "packing.json").read_text())
    assert back.to_json_dict() == packing.to_json_dict()
    again = back.save(tmp_path / "pk2")
    for name in ("packing.npz", "packing.json"):
        assert (again / name).read_bytes() == (out / name).read_bytes()
    # docs/outputs.md contract: the three arrays with their shapes
    with np.load(out / "packing.npz") as z:
        assert z["positions"].shape == (30, 3) and z["radii"].shape == (30,)
        assert z["masses"].shape == (30,)
    meta = json.loads((out / "packing.json").read_text())
    for key in ("container", "periodic_length", "gravity", "material", "hertz", "seed",
                "residual", "contacts"):
        assert key in meta
    assert meta["residual"]["max_all"] <= 1e-10


def test_save_replaces_folder_atomically(packing, tmp_path):
    out = tmp_path / "pk"
    out.mkdir()
    (out / "stale.txt").write_text("old")
    packing.save(out)
    assert sorted(p.name for p in out.iterdir()) == [".granular-dos", "packing.json",
                                                     "packing.npz"]
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_load_errors(tmp_path):
    with pytest.raises(ValueError, match="missing"):
        Packing.load(tmp_path)


def test_isostatic_count_and_coordination(packing):
    counts = packing.contact_counts()
    c = packing.contacts
    n = packing.n
    n_pair = int(np.sum(c.j >= 0))
    assert counts["pairs"] == n_pair
    assert counts["total"] == len(c)
    assert counts["z_mean"] == pytest.approx((2 * n_pair + np.sum(c.j < 0)) / n)
    # frictionless spheres under gravity: at least 3 N_nr - 1 contacts hold the non-rattlers
    # (-1: the free slide along the periodic y); close to isostatic
    nr = n - counts["rattlers"]
    assert counts["isostatic_count"] == 3 * nr
    assert 3 * nr - 1 <= counts["contacts_nonrattler"] <= 3 * nr + 0.1 * nr


def test_virial_of_vertical_stress_equals_weight_moment(packing):
    # In static equilibrium Σ_i V_i σ_zz,i = Σ_c ℓ F n_z² = Σ_i m_i g z_i (virial theorem)
    from simulate.packing.result import sphere_stress_zz_and_pressure

    szz, _ = sphere_stress_zz_and_pressure(packing.positions, packing.radii, packing.contacts)
    vol = 4 / 3 * np.pi * packing.radii ** 3
    lhs = math.fsum(szz * vol)
    rhs = math.fsum(packing.masses * packing.params.gravity * packing.positions[:, 2])
    assert lhs == pytest.approx(rhs, rel=1e-9)


def test_slab_volumes_exact():
    r = np.array([1.0, 2.0])
    z = np.array([0.0, 5.0])
    edges = np.array([-10.0, 0.0, 4.0, 20.0])
    v = slab_volumes(z, r, edges)
    np.testing.assert_allclose(v.sum(axis=1), 4 / 3 * np.pi * r ** 3, rtol=1e-14)
    np.testing.assert_allclose(v[0, :2], [2 / 3 * np.pi, 2 / 3 * np.pi], rtol=1e-14)
    cap = np.pi * 1.0 ** 2 * (3 * 2.0 - 1.0) / 3  # cap of height 1 below z=4 of the R=2 sphere
    assert v[1, 1] == pytest.approx(cap, rel=1e-14)


def test_profiles(packing):
    prof = packing.profiles()
    area = packing.params.container.area
    vol = 4 / 3 * np.pi * packing.radii ** 3
    # φ integrates to the spheres' volume
    assert math.fsum(prof.packing_fraction * np.diff(prof.edges)) * area == pytest.approx(
        vol.sum(), rel=1e-12)
    assert prof.phi_bulk == pytest.approx(vol.sum() / (area * prof.surface), rel=1e-12)
    assert np.all(np.diff(prof.depth) > 0)
    # overburden at the bottom edge is the full weight per area
    rho, g = packing.params.material.density, packing.params.gravity
    full = rho * g * vol.sum() / area
    assert prof.overburden[-1] < full
    assert prof.hydrostatic[-1] == pytest.approx(rho * prof.phi_bulk * g * prof.depth[-1])
    # frictionless walls: the vertical stress grows with depth as the overburden does
    # (coarse-grained per slab, so only roughly)
    assert prof.sigma_zz[-1] > prof.sigma_zz[0]
    assert 0.3 < prof.sigma_zz[-1] / prof.overburden[-1] < 3


def test_sphere_pressure_positive_and_deeper_is_larger(packing):
    p = packing.sphere_pressure()
    assert np.all(p >= 0)
    z = packing.positions[:, 2]
    low, high = z < np.median(z), z >= np.median(z)
    assert p[low].mean() > p[high].mean()
