"""Tests of simulate.spectrum.effective_mass against independent truth.

Truth: closed forms for one and two stacked spheres, the modal sum for B = K
(from numpy's eigh), the partial fractions of the resolvent built from the
dense eigenpairs of Eq. 23 (scipy.linalg.eig), and the energy balance.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import scipy.linalg
import scipy.sparse as sp

from simulate.packing.result import Packing
from simulate.spectrum.effective_mass import (
    EffectiveMass,
    effective_mass,
    effective_mass_lanczos,
    frequency_grid,
    vertical_unit,
    write_csv,
)
from simulate.spectrum.matrices import damping_matrix, stiffness_matrix


def spring_network(n_nodes: int = 8, seed: int = 0, sigma: float = 0.3,
                   proportional: bool = False, rattler: bool = False):
    """Random 3D spring network held by floor/wall springs; node 0 a rattler if asked."""
    rng = np.random.default_rng(seed)
    pos = rng.uniform(0.0, 1.0, (n_nodes, 3))
    n = 3 * n_nodes
    K = np.zeros((n, n))
    B = np.zeros((n, n))
    first = 1 if rattler else 0
    pairs = [(i, j) for i in range(first, n_nodes) for j in range(i + 1, n_nodes)
             if np.linalg.norm(pos[i] - pos[j]) < 0.7]
    k = 1e5 * rng.lognormal(0.0, sigma, len(pairs) + n_nodes)
    kbar = k.mean()
    for (i, j), kc in zip(pairs, k, strict=False):
        d = pos[j] - pos[i]
        P = np.outer(d, d) / (d @ d)
        for a, b, s in ((i, i, 1), (j, j, 1), (i, j, -1), (j, i, -1)):
            K[3 * a:3 * a + 3, 3 * b:3 * b + 3] += s * kc * P
            B[3 * a:3 * a + 3, 3 * b:3 * b + 3] += s * kbar * P
    for i in range(first, n_nodes):
        d = rng.normal(size=3)
        P = 0.3 * np.eye(3) + np.outer(d, d) / (d @ d)
        K[3 * i:3 * i + 3, 3 * i:3 * i + 3] += k[len(pairs) + i] * P
        B[3 * i:3 * i + 3, 3 * i:3 * i + 3] += kbar * P
    if proportional:
        B = K.copy()
    m = np.repeat(1e-3 * rng.uniform(0.8, 1.2, n_nodes), 3)
    return sp.csr_matrix(K), sp.csr_matrix(B), m


def lowest_frequency(K, m):
    return np.sqrt(scipy.linalg.eigh(K.toarray(), np.diag(m), eigvals_only=True)[0])


def test_single_sphere_on_the_floor_closed_form():
    k, b, mass, xi = 2e5, 1.5e5, 3e-3, 2e-5
    K = sp.csr_matrix(np.diag([0.0, 0.0, k]))
    B = sp.csr_matrix(np.diag([0.0, 0.0, b]))
    w = np.linspace(0.0, 3.0, 301) * np.sqrt(k / mass)
    res = effective_mass(K, B, np.array([mass]), w, xi)
    z = k - 1j * w * xi * b
    np.testing.assert_allclose(res.mass, mass * z / (z - w * w * mass), rtol=1e-12)
    assert res.mass[0] == mass and res.grain_mass == mass


def test_two_stacked_spheres_series_formula():
    # floor -k1- sphere 1 -k2- sphere 2, vertical normals; horizontal directions free
    k1, k2, b1, b2, m1, m2, xi = 3e5, 1e5, 2e5, 2e5, 2e-3, 1e-3, 1e-5
    K = np.zeros((6, 6))
    B = np.zeros((6, 6))
    K[2, 2], K[5, 5], K[2, 5] = k1 + k2, k2, -k2
    K[5, 2] = -k2
    B[2, 2], B[5, 5], B[2, 5] = b1 + b2, b2, -b2
    B[5, 2] = -b2
    w = np.linspace(1.0, 2.5e4, 500)
    res = effective_mass(sp.csr_matrix(K), sp.csr_matrix(B), np.array([m1, m2]), w, xi)
    z1, z2 = k1 - 1j * w * xi * b1, k2 - 1j * w * xi * b2
    load = m2 * z2 / (z2 - w * w * m2)          # sphere 2 seen through its spring
    total = m1 + load
    np.testing.assert_allclose(res.mass, total * z1 / (z1 - w * w * total), rtol=1e-10)


def test_static_limit_is_the_grain_mass():
    K, B, m = spring_network(8, seed=1)
    w_min = lowest_frequency(K, m)
    res = effective_mass(K, B, m, [0.0, 1e-4 * w_min], 1e-5)
    grain = m[2::3].sum()
    assert res.mass[0] == grain
    assert abs(res.mass[1] - grain) <= 1e-6 * grain


def test_rattler_does_not_follow_the_cup():
    K, B, m = spring_network(8, seed=2, rattler=True)
    assert np.all(K.toarray()[:3] == 0)
    w_min = lowest_frequency(K[3:, 3:], m[3:])
    res = effective_mass(K, B, m, [0.0, 1e-4 * w_min], 1e-5)
    grain = m[2::3].sum()
    assert res.mass[0] == grain                       # static: by definition
    assert abs(res.mass[1] - (grain - m[2])) <= 1e-6 * grain   # dynamic: rattler absent


def test_proportional_damping_modal_sum():
    K, B, m = spring_network(9, seed=3, proportional=True)
    xi = 3e-5
    s = 1.0 / np.sqrt(m)
    w2, vt = np.linalg.eigh(K.toarray() * s[:, None] * s[None, :])
    mn = (vt.T @ (np.sqrt(m) * vertical_unit(m.size))) ** 2
    grain = m[2::3].sum()
    assert mn.sum() == pytest.approx(grain, rel=1e-12)
    w = np.linspace(0.0, 1.2 * np.sqrt(w2.max()), 400)
    z = w2[None, :] * (1 - 1j * w[:, None] * xi)
    modal = (mn[None, :] * z / (z - w[:, None] ** 2)).sum(axis=1)
    res = effective_mass(K, B, m, w, xi)
    np.testing.assert_allclose(res.mass, modal, rtol=1e-9)


def dense_eigenpairs(K, B, m, xi):
    Kd, Bd = K.toarray(), B.toarray()
    n = Kd.shape[0]
    A = np.block([[np.zeros((n, n)), np.eye(n)],
                  [-Kd / m[:, None], -xi * Bd / m[:, None]]])
    lam, V = scipy.linalg.eig(A)
    return 1j * lam, V[:n]


def test_poles_are_the_damped_frequencies():
    K, B, m = spring_network(8, seed=4)
    xi = 4e-5
    roots, E = dense_eigenpairs(K, B, m, xi)
    one = vertical_unit(m.size)
    Bd = B.toarray()
    # residues of M~ at each root from the resolvent Q^-1 = sum e e^T / ((w - w_k) e^T Q' e)
    res_k = np.array([roots[k] ** 2 * (E[:, k] @ (m * one)) ** 2
                      / (E[:, k] @ ((-1j * xi * Bd - 2 * roots[k] * np.diag(m)) @ E[:, k]))
                      for k in range(roots.size)])
    grain = m[2::3].sum()
    w = np.linspace(10.0, 1.3 * np.abs(roots).max(), 300)
    partial = grain + w ** 2 * (res_k[None, :] / roots[None, :] ** 2
                                / (w[:, None] - roots[None, :])).sum(axis=1)
    res = effective_mass(K, B, m, w, xi)
    np.testing.assert_allclose(res.mass, partial, rtol=1e-8)
    # approaching a damped root (complex omega) M~ diverges with that residue
    k = int(np.argmax(np.abs(res_k) * (roots.real > 0)))
    for delta in (1e-6, 1e-8):
        wk = roots[k] * (1 + delta)
        near = effective_mass(K, B, m, [wk], xi).mass[0]
        assert abs(near * (wk - roots[k]) - res_k[k]) <= 1e-4 * abs(res_k[k])


def test_passive_damping_gives_positive_imaginary_part_and_a_resonance():
    K, B, m = spring_network(10, seed=5, sigma=0.5)
    xi = 2e-5
    w_top = np.sqrt(scipy.linalg.eigh(K.toarray(), np.diag(m), eigvals_only=True)[-1])
    w = np.linspace(1.0, 1.5 * w_top, 600)
    res = effective_mass(K, B, m, w, xi)
    assert np.all(res.mass.imag > 0)
    assert res.mass.real.min() < 0 < res.mass.real.max()      # passes through resonances
    # energy balance Im M~ = xi w^H B w / omega with w solved densely in the test
    Kd, Bd = K.toarray(), B.toarray()
    one = vertical_unit(m.size)
    for wk, mk in list(zip(w, res.mass, strict=True))[::50]:
        disp = np.linalg.solve(Kd - 1j * wk * xi * Bd - wk * wk * np.diag(m), wk * wk * m * one)
        assert mk.imag == pytest.approx(xi * np.vdot(disp, Bd @ disp).real / wk, rel=1e-8)


def test_csv_round_trip_and_grid(tmp_path):
    K, B, m = spring_network(6, seed=6)
    w = frequency_grid(0.0, 4.0, 41, unit="kHz")
    assert w[-1] == pytest.approx(2 * np.pi * 4e3)
    runs = [effective_mass(K, B, m, w, xi) for xi in (1e-5, 4e-5)]
    path = write_csv(runs, tmp_path / "out" / "effective_mass.csv",
                     extra_header={"packing": "somewhere"})
    text = path.read_text()
    assert "# convention: exp(-iwt)" in text and "# packing: somewhere" in text
    df = pd.read_csv(path, comment="#")
    assert list(df.columns) == ["xi_s", "frequency_hz", "omega_rad_s", "re_kg", "im_kg",
                                "abs_kg", "re_norm", "im_norm"]
    assert len(df) == 82
    sel = df[df.xi_s == 4e-5]
    np.testing.assert_allclose(sel.re_kg + 1j * sel.im_kg, runs[1].mass, rtol=1e-15)
    np.testing.assert_allclose(sel.frequency_hz, w / (2 * np.pi), rtol=1e-15)
    np.testing.assert_allclose(sel.re_norm, runs[1].mass.real / runs[1].grain_mass)
    assert sorted(p.name for p in path.parent.iterdir()) == ["effective_mass.csv"]


def test_bad_input_is_refused():
    K, B, m = spring_network(4, seed=7)
    with pytest.raises(ValueError, match="xi"):
        effective_mass(K, B, m, [1.0], -1.0)
    with pytest.raises(ValueError, match=">= 0 rad/s"):
        effective_mass(K, B, m, [-1.0], 1e-5)
    with pytest.raises(ValueError, match="masses"):
        effective_mass(K, B, m[:5], [1.0], 1e-5)
    with pytest.raises(ValueError, match="square"):
        effective_mass(K, B[:6, :6], m, [1.0], 1e-5)
    with pytest.raises(ValueError, match="start < stop"):
        frequency_grid(5.0, 1.0, 10)
    with pytest.raises(ValueError, match="unit"):
        frequency_grid(0.0, 1.0, 10, unit="MHz")
    # undamped and exactly on a resonance: singular, named
    w0 = lowest_frequency(sp.csr_matrix(np.diag([1e5, 1e5, 1e5])), np.full(3, 1e-3))
    with pytest.raises(ValueError, match="singular"):
        effective_mass(sp.csr_matrix(np.diag([1e5, 1e5, 1e5])), sp.csr_matrix((3, 3)),
                       np.array([1e-3]), [w0], 0.0)
    assert isinstance(effective_mass(K, B, m, [0.0], 0.0), EffectiveMass)


@pytest.mark.parametrize("proportional, sigma", [(False, 0.5), (True, 0.3)])
def test_lanczos_recursion_agrees_with_the_direct_solves(proportional, sigma):
    K, B, m = spring_network(12, seed=8, sigma=sigma, proportional=proportional)
    w_top = np.sqrt(scipy.linalg.eigh(K.toarray(), np.diag(m), eigvals_only=True)[-1])
    w = np.linspace(0.0, 1.3 * w_top, 400)
    for xi in (0.05 / w_top, 0.5 / w_top):
        direct = effective_mass(K, B, m, w, xi)
        lz = effective_mass_lanczos(K, B, m, w, xi)
        assert lz.info["converged"] and not lz.info["breakdown"]
        assert lz.mass[0] == direct.grain_mass
        err = np.abs(lz.mass - direct.mass).max() / np.abs(direct.mass).max()
        assert err < 1e-6


def test_lanczos_exact_on_one_sphere_and_high_frequency_limit():
    k, b, mass, xi = 2e5, 1.5e5, 3e-3, 2e-5
    K = sp.csr_matrix(np.diag([0.0, 0.0, k]))
    B = sp.csr_matrix(np.diag([0.0, 0.0, b]))
    w = np.linspace(0.0, 3.0, 101) * np.sqrt(k / mass)
    res = effective_mass_lanczos(K, B, np.array([mass]), w, xi)
    z = k - 1j * w * xi * b
    np.testing.assert_allclose(res.mass, mass * z / (z - w * w * mass), rtol=1e-12)
    assert res.info["steps"] == 2  # the Krylov space of [0; M1] is 2-dimensional
    # far above every resonance the grains stand still: M~ -> i xi 1^T B 1 / omega
    K, B, m = spring_network(8, seed=9)
    w_top = np.sqrt(scipy.linalg.eigh(K.toarray(), np.diag(m), eigvals_only=True)[-1])
    one = vertical_unit(m.size)
    w_hi = np.array([1e4, 1e5]) * w_top
    xi = 1e-5
    hi = effective_mass_lanczos(K, B, m, w_hi, xi).mass
    limit = 1j * xi * (one @ (B @ one)) / w_hi
    np.testing.assert_allclose(hi, limit, rtol=1e-3)
    with pytest.raises(ValueError, match="xi > 0"):
        effective_mass_lanczos(K, B, m, w_hi, 0.0)


def test_lanczos_that_breaks_down_between_checkpoints_is_judged_against_the_last_one():
    # a 10-sphere bed (tests/fixtures/lanczos_breakdown: seed 2 of test_cli_effective_mass's
    # packing as a settle with another FIRE summation order made it) on which the indefinite
    # process breaks down (ν = 0) at step 337, 137 steps after its first checkpoint: M~ has
    # converged, and the result must say so (it said converged = False, change = inf)
    pk = Packing.load(Path(__file__).parent / "fixtures" / "lanczos_breakdown")
    n = pk.radii.size
    K, B = stiffness_matrix(pk.contacts, n), damping_matrix(pk.contacts, n, "proportional")
    w = 2 * np.pi * np.linspace(100.0, 5000.0, 5)
    direct = effective_mass(K, B, pk.masses, w, 1e-5)
    lz = effective_mass_lanczos(K, B, pk.masses, w, 1e-5)
    assert lz.info["breakdown"]
    err = np.abs(lz.mass - direct.mass).max() / np.abs(direct.mass).max()
    assert err < 1e-6
    assert lz.info["converged"] and lz.info["change"] <= lz.info["tol"]
