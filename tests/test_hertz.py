"""Hertz law (docs/conventions.md) against the paper's Eqs. 19-20, and the material presets."""

import math

import numpy as np
import pytest

from simulate.model.hertz import (
    contact_duration,
    effective_modulus,
    effective_radius,
    hertz_energy,
    hertz_force,
    hertz_overlap,
    hertz_stiffness,
    paper_eq19_force,
    paper_eq20_stiffness,
)
from simulate.model.material import PRESETS, Material, get_material


@pytest.mark.parametrize("name", ["glass", "steel"])
def test_standard_form_equals_paper_eq19_with_x_half_overlap(name):
    mat = get_material(name)
    g, nu, radius = mat.shear_modulus, mat.poisson, 1e-3
    kn = 4 * g / (1 - nu)  # the paper's k_n, from G and nu directly
    e = 2 * g * (1 + nu)
    e_star = 1 / (2 * (1 - nu ** 2) / e)  # two identical spheres
    delta = np.array([1e-10, 3e-9, 2e-7, 5e-6])
    f_std = hertz_force(delta, e_star, radius / 2)
    f_paper = paper_eq19_force(delta / 2, kn, radius)
    np.testing.assert_allclose(f_std, f_paper, rtol=1e-14)
    # Eq. 20 is dF/dx with x = delta/2, so dF/d(delta) is half of it
    np.testing.assert_allclose(hertz_stiffness(delta, e_star, radius / 2),
                               paper_eq20_stiffness(delta / 2, kn, radius) / 2, rtol=1e-14)
    # and the factor is not off by the usual suspects (2, sqrt 2)
    assert not np.allclose(f_std, paper_eq19_force(delta, kn, radius), rtol=0.1)


def test_glass_numbers_by_hand():
    # soda-lime glass E = 70 GPa, nu = 0.22; two R = 1 mm spheres overlapping by 1 um
    e_star = 70e9 / (2 * (1 - 0.22 ** 2))
    r_star = 0.5e-3
    expected = 4 / 3 * e_star * math.sqrt(r_star) * (1e-6) ** 1.5
    mat = get_material("glass")
    got = hertz_force(1e-6, effective_modulus(mat.youngs_modulus, mat.poisson,
                                              mat.youngs_modulus, mat.poisson),
                      effective_radius(1e-3, 1e-3))
    assert got == pytest.approx(expected, rel=1e-13)
    assert expected == pytest.approx(1.0966, rel=1e-4)  # N: 4/3 * 3.678e10 * 0.02236 * 1e-9


def test_wall_is_rigid_flat():
    mat = get_material("glass")
    assert effective_modulus(mat.youngs_modulus, mat.poisson) == pytest.approx(
        70e9 / (1 - 0.22 ** 2), rel=1e-14)
    assert mat.plane_strain_modulus == pytest.approx(70e9 / (1 - 0.22 ** 2), rel=1e-14)
    assert effective_radius(2e-3) == 2e-3


def test_stiffness_and_energy_are_derivatives():
    e_star, r_star = 3e10, 7e-4
    for d in (1e-9, 1e-7, 1e-5):
        h = d * 1e-5
        df = (hertz_force(d + h, e_star, r_star) - hertz_force(d - h, e_star, r_star)) / (2 * h)
        assert hertz_stiffness(d, e_star, r_star) == pytest.approx(df, rel=1e-8)
        du = (hertz_energy(d + h, e_star, r_star) - hertz_energy(d - h, e_star, r_star)) / (2 * h)
        assert hertz_force(d, e_star, r_star) == pytest.approx(du, rel=1e-8)


def test_no_force_without_overlap_and_inverse_law():
    assert hertz_force(-1e-6, 1e10, 1e-3) == 0.0
    assert hertz_stiffness(0.0, 1e10, 1e-3) == 0.0
    d = np.array([1e-9, 1e-6])
    np.testing.assert_allclose(hertz_overlap(hertz_force(d, 5e10, 1e-3), 5e10, 1e-3), d,
                               rtol=1e-13)


def test_contact_duration_scaling():
    # t_c ∝ v^(-1/5) and ∝ E*^(-2/5)
    t1 = contact_duration(1e-5, 4e10, 5e-4, 1.0)
    assert contact_duration(1e-5, 4e10, 5e-4, 32.0) == pytest.approx(t1 / 2, rel=1e-12)
    assert contact_duration(1e-5, 4e10 * 2 ** 2.5, 5e-4, 1.0) == pytest.approx(t1 / 2, rel=1e-12)


def test_presets_and_bad_materials():
    glass = PRESETS["glass"]
    assert glass.youngs_modulus == pytest.approx(70e9, rel=1e-12)
    assert glass.density == 2500.0
    assert PRESETS["steel"].youngs_modulus == pytest.approx(210e9, rel=1e-12)
    assert get_material("Glass") is glass
    with pytest.raises(ValueError, match="unknown material"):
        get_material("cheese")
    with pytest.raises(ValueError, match="shear_modulus"):
        Material("x", 2500.0, -1e9, 0.2)
    with pytest.raises(ValueError, match="density"):
        Material("x", 0.0, 1e9, 0.2)
    with pytest.raises(ValueError, match="poisson"):
        Material("x", 2500.0, 1e9, 0.5)
