"""Tests of simulate.spectrum.solvers and simulate.spectrum.truth against independent results.

Truth used here: Eq. 9 (exact under B = K), the first-order Eq. 6, a quartic
det(K − iωξB − ω²M) = 0 solved with numpy for a two-sphere stack, a dense
eigensolver applied to matrices built in the test, and the undeflated solve.
"""

from __future__ import annotations

import numpy as np
import pytest
from numpy.polynomial import polynomial as P
from scipy.optimize import linear_sum_assignment

from invert.modes import OVERDAMPED, UNDERDAMPED, ZERO
from simulate.model.contacts import FLOOR, Contacts
from simulate.spectrum.matrices import (
    damping_matrix,
    mass_diagonal,
    mass_normalise,
    random_network,
    stiffness_matrix,
)
from simulate.spectrum.solvers import (
    DampedSolver,
    damped,
    prestress_effect,
    undamped,
    xi_to_seconds,
)
from simulate.spectrum.truth import match_roots, modal_damping, mode_truth


@pytest.fixture(scope="module")
def net():
    contacts, masses, _ = random_network(40, seed=5, n_rattlers=2)
    n = masses.size
    K = stiffness_matrix(contacts, n)
    B = damping_matrix(contacts, n)
    u = undamped(K, masses, B=B, vectors=True)
    return contacts, masses, K, B, u


def assigned_distance(a, b):
    """Largest distance between two complex sets after an optimal one-to-one pairing."""
    d = np.abs(a[:, None] - b[None, :])
    r, c = linear_sum_assignment(d)
    return float(d[r, c].max())


def eq9_roots(w0, xi):
    """Both roots of Eq. 9 for every ω0 (over- and underdamped)."""
    disc = np.sqrt((1 - (xi * w0 / 2) ** 2).astype(complex))
    return np.concatenate([-1j * xi * w0 ** 2 / 2 + w0 * disc, -1j * xi * w0 ** 2 / 2 - w0 * disc])


def test_undamped_matches_dense_and_zero_modes(net):
    contacts, masses, K, B, u = net
    m3 = mass_diagonal(masses)
    Kt = K.toarray() / np.sqrt(m3)[:, None] / np.sqrt(m3)[None, :]
    ref = np.sort(np.linalg.eigvalsh(Kt))
    np.testing.assert_allclose(u.omega0_sq, ref, rtol=0, atol=1e-9 * ref.max())
    zm = u.zero_modes
    assert zm.rattlers.size == 2 and zm.isolated_dofs == 6
    assert [t["axis"] for t in zm.translations] == ["y"]
    assert zm.translations[0]["n_spheres"] == 38
    assert zm.other == 0 and zm.count == 7 == int(u.zero.sum())


def test_two_sphere_stack_damped_against_quartic():
    k1, k2, m0, m1, xi = 3.0e5, 1.0e5, 2.0e-3, 1.0e-3, 2e-4
    n = np.array([[0, 0, -1.0], [0, 0, 1.0]])
    c = Contacts(i=np.array([0, 0]), j=np.array([FLOOR, 1]), normal=n,
                 overlap=np.full(2, 1e-6), force=np.ones(2), stiffness=np.array([k1, k2]),
                 distance=np.array([1e-3, 2e-3]))
    K, B = stiffness_matrix(c, 2), damping_matrix(c, 2)
    kb = (k1 + k2) / 2
    # det [[k1+k2 - iw xi 2kb - w^2 m0, -k2 + iw xi kb], [-k2 + iw xi kb, k2 - iw xi kb - w^2 m1]]
    a = [k1 + k2, -1j * xi * 2 * kb, -m0]
    d = [k2, -1j * xi * kb, -m1]
    b = [-k2, 1j * xi * kb]
    quartic = P.polysub(P.polymul(a, d), P.polymul(b, b))
    ref = P.polyroots(quartic)
    (spec,) = damped(K, B, [m0, m1], xi)
    assert spec.counts()[ZERO] == 8              # x, y of both spheres: 4 DOFs, 2 roots each
    got = spec.omega[spec.cls != ZERO]
    assert assigned_distance(got, ref) <= 1e-9 * np.abs(ref).max()
    assert spec.n_deflated == 8 and np.all(spec.omega[spec.cls == ZERO] == 0)


def test_small_xi_tends_to_undamped_and_eq6_second_order(net):
    contacts, masses, K, B, u = net
    nz = u.nonzero
    w0 = u.omega0[nz]
    Bt = mass_normalise(B, masses)
    bnn = modal_damping(u, Bt)[nz]
    solver = DampedSolver.from_matrices(K, B, masses)
    xi0 = 1e-3 / w0.max()                        # ξ ω_max = 1e-3
    errs = []
    for xi in (xi0, xi0 / 2, xi0 / 4):
        spec = solver.solve(xi)
        pred = np.concatenate([w0 - 0.5j * xi * bnn, -w0 - 0.5j * xi * bnn])     # Eq. 6
        got = spec.omega[spec.cls != ZERO]
        errs.append(assigned_distance(got, pred))
        # as ξ → 0 the roots tend to ±ω0: distance ≤ ξ max B_nn / 2 + O(ξ²)
        assert assigned_distance(got, np.concatenate([w0, -w0])) <= 0.5 * xi * bnn.max() * 1.01
    ratios = [errs[0] / errs[1], errs[1] / errs[2]]
    assert errs[0] < 1e-2 * 0.5 * xi0 * bnn.max()          # far below the first-order shift
    assert ratios == pytest.approx([4.0, 4.0], rel=0.1)      # O(ξ²) error


@pytest.mark.parametrize("xi_wmax", [0.5, 3.0, 30.0])
def test_proportional_damping_obeys_eq9(net, xi_wmax):
    contacts, masses, K, _, u = net
    B = damping_matrix(contacts, masses.size, law="proportional")
    w0 = u.omega0[u.nonzero]
    xi = xi_wmax / w0.max()
    spec = DampedSolver.from_matrices(K, B, masses).solve(xi)
    got = spec.omega[spec.cls != ZERO]
    ref = eq9_roots(w0, xi)
    assert got.size == ref.size
    scale = np.abs(ref).max()
    assert assigned_distance(got, ref) <= 1e-10 * scale
    n_over = int(np.sum(w0 > 2 / xi))
    assert spec.counts()[OVERDAMPED] == 2 * n_over
    under = spec.cls == UNDERDAMPED
    np.testing.assert_allclose(np.abs(spec.omega[under] + 1j / xi), 1 / xi, rtol=1e-9)  # Eq. 11


def test_deflation_matches_undeflated_solve(net):
    contacts, masses, K, B, u = net
    xi = 2.0 / np.median(u.omega0[u.nonzero])
    a = DampedSolver.from_matrices(K, B, masses)
    b = DampedSolver.from_matrices(K, B, masses, deflate=False)
    assert a.size == b.size - 7
    sa, sb = a.solve(xi), b.solve(xi)
    assert sa.omega.size == sb.omega.size == 6 * masses.size
    assert sa.counts()[ZERO] == 14 and np.all(sa.omega[sa.cls == ZERO] == 0)
    big_a, big_b = sa.omega[sa.cls != ZERO], sb.omega[np.abs(sb.omega) > 1e-3 * a.omega_ref]
    assert assigned_distance(big_a, big_b) <= 1e-9 * np.abs(big_b).max()
    assert np.all(sa.omega.imag <= 1e-9 * a.omega_ref)     # every root decays (or is zero)


def test_vectors_solve_the_quadratic_problem(net):
    contacts, masses, K, B, u = net
    xi = 1.0 / np.median(u.omega0[u.nonzero])
    spec = DampedSolver.from_matrices(K, B, masses).solve(xi, vectors=True)
    Kt = mass_normalise(K, masses).toarray()
    Bt = mass_normalise(B, masses).toarray()
    resid = [np.linalg.norm((Kt - 1j * w * xi * Bt - w * w * np.eye(Kt.shape[0])) @ e)
             for w, e in zip(spec.omega, spec.vectors.T, strict=True)]
    assert max(resid) <= 1e-7 * np.abs(Kt).max()


def test_truth_dbnn_and_matching(net):
    contacts, masses, K, B, u = net
    m3 = mass_diagonal(masses)
    s = 1 / np.sqrt(m3)
    Kt = K.toarray() * s[:, None] * s[None, :]
    Bt = B.toarray() * s[:, None] * s[None, :]
    w, v = np.linalg.eigh(Kt)
    keep = w > 1e-8 * w.max()
    direct = np.einsum("ij,ij->j", v[:, keep], (Bt - Kt) @ v[:, keep])
    tab = mode_truth(u, mass_normalise(B, masses)).table
    np.testing.assert_allclose(tab["dB_nn"], direct, rtol=1e-7, atol=1e-9 * w.max())
    np.testing.assert_allclose(tab["xi_nc_prop"], 2 / np.sqrt(w[keep]), rtol=1e-9)
    # B = K: every mode's two roots are exactly its Eq. 9 pair, whatever the ξ
    Bp = damping_matrix(contacts, masses.size, law="proportional")
    xi = 1.0 / np.median(u.omega0[u.nonzero])
    spec = DampedSolver.from_matrices(K, Bp, masses).solve(xi, vectors=True)
    mr = match_roots(u, spec)
    assert mr.n_inconsistent == 0
    for mode in u.nonzero:
        got = np.sort_complex(spec.omega[mr.mode == mode])
        ref = np.sort_complex(eq9_roots(np.array([u.omega0[mode]]), xi))
        np.testing.assert_allclose(got, ref, atol=1e-8 * u.omega0.max())


def test_measured_selection(net):
    contacts, masses, K, B, u = net
    xi = 3.0 / np.median(u.omega0[u.nonzero])
    (spec,) = damped(K, B, masses, [xi])
    sel = spec.measured()
    assert np.all(spec.cls[sel] != ZERO)
    assert np.all((spec.omega[sel].real > 0) | (spec.cls[sel] == OVERDAMPED))
    c = spec.counts()
    assert sel.size == c[UNDERDAMPED] // 2 + c[OVERDAMPED]
    assert spec.measured(all_roots=True).size == 6 * masses.size


def test_xi_forms():
    np.testing.assert_allclose(xi_to_seconds([0.4], "2pi-ms"), [0.4e-3 / (2 * np.pi)])
    np.testing.assert_allclose(xi_to_seconds(3e-5), [3e-5])
    np.testing.assert_allclose(xi_to_seconds(1.0, "ms"), [1e-3])   # every --xi-unit
    with pytest.raises(ValueError, match="xi_form"):
        xi_to_seconds(1.0, "furlong")
    with pytest.raises(ValueError, match=r"xi\[1\]"):
        xi_to_seconds([1e-5, -1.0])


def test_prestress_lowers_every_ranked_omega0(net):
    contacts, masses, K, B, u = net
    eff = prestress_effect(contacts, masses)
    w2_full, w2_paper = eff.omega0_full ** 2, eff.omega0_paper ** 2
    assert np.all(w2_full <= w2_paper + 1e-12 * w2_paper.max())
    summ = eff.summary()
    assert 0 < summ["median_abs"] <= summ["max_abs"]


def test_floppy_sphere_is_named():
    # a row wall|0|1|2|wall on the floor, and sphere 3 on the floor touching sphere 2 at 45°
    # in the x-y plane: sphere 3 can move along (1, -1, 0) (a floppy mode, "other")
    k = 1e5
    d = np.sqrt(0.5)
    rows = [(0, -2, (-1, 0, 0)), (0, 1, (1, 0, 0)), (1, 2, (1, 0, 0)), (2, -3, (1, 0, 0)),
            (2, 3, (d, d, 0))] + [(i, FLOOR, (0, 0, -1)) for i in range(4)]
    i, j, nrm = (np.array(x) for x in zip(*rows, strict=True))
    c = Contacts(i=i, j=j, normal=nrm.astype(float), overlap=np.full(9, 1e-6),
                 force=np.ones(9), stiffness=np.full(9, k), distance=np.full(9, 2e-3))
    K = stiffness_matrix(c, 4)
    u = undamped(K, np.full(4, 1e-3), B=damping_matrix(c, 4), vectors=True)
    zm = u.zero_modes
    # y of spheres 0 and 1 have zero rows; spheres 2 and 3 slide together along y; sphere 3
    # alone moves along (1, -1, 0): 2 + 1 + 1 zero modes
    assert zm.isolated_dofs == 2
    assert zm.translations == [{"axis": "y", "n_spheres": 2}]
    assert zm.count == 4 and zm.other == 1
    assert zm.other_spheres[0]["sphere"] == 3
    assert {o["sphere"] for o in zm.other_spheres} <= {2, 3}


@pytest.mark.parametrize("xi_scale", [0.05, 1.0])
def test_sparse_assignment_equals_the_dense_hungarian(net, monkeypatch, xi_scale):
    """Above HUNGARIAN_MAX roots the map uses the sparse graph of the overlaps that matter:
    here the same maximum total overlap (and the same map) as the Hungarian algorithm on all
    of them (scipy's linear_sum_assignment on the dense overlaps, computed here)."""
    import simulate.spectrum.truth as truth

    contacts, masses, K, B, u = net
    xi = xi_scale / np.median(u.omega0[u.nonzero])
    spec = DampedSolver.from_matrices(K, B, masses).solve(xi, vectors=True)
    dense = match_roots(u, spec)
    assert dense.method == "hungarian"
    # the dense optimum, independently: every mode twice, every nonzero root once
    roots = np.flatnonzero(spec.cls != ZERO)
    X = spec.vectors[:, roots]
    ov = np.abs(u.vectors[:, u.nonzero].T @ X) ** 2 / np.sum(np.abs(X) ** 2, axis=0)
    r_, c_ = linear_sum_assignment(np.repeat(ov, 2, axis=0), maximize=True)
    best = ov[r_ // 2, c_].sum()
    monkeypatch.setattr(truth, "HUNGARIAN_MAX", 0)
    sparse = match_roots(u, spec)
    assert sparse.method == "sparse"
    assert sparse.overlap.sum() == pytest.approx(best, rel=1e-12)
    assert dense.overlap.sum() == pytest.approx(best, rel=1e-12)
    assert np.array_equal(sparse.mode, dense.mode)
    assert sparse.n_inconsistent == dense.n_inconsistent
    if xi_scale == 1.0:
        # mixed roots (smallest assigned overlap ~0.04): with only each root's best mode
        # in the graph there is no full matching, and the greedy assignment takes over
        monkeypatch.setattr(truth, "SPARSE_TOP", 1)
        monkeypatch.setattr(truth, "SPARSE_OVERLAP", 2.0)
        fallback = match_roots(u, spec)
        assert fallback.method == "greedy"
        assert fallback.overlap.sum() <= best * (1 + 1e-12)
