"""Tests of simulate.spectrum.trajectories against independent truth.

Truth: Eq. 9 (proportional damping, analytic), and the dense eigenvalues of the
companion matrix A of Eq. 23 (scipy.linalg.eigvals), built in the tests from
small random spring networks.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
import scipy.sparse as sp

from simulate.spectrum.trajectories import (
    dofs_masses,
    eq7_roots,
    follow_mode,
    omega_derivative,
    trajectories,
    undamped_modes,
)


def spring_network(n_nodes: int = 10, seed: int = 0, sigma: float = 0.3,
                   proportional: bool = False):
    """Random 3D spring network anchored to walls: K (Eq. 21-like), B (Eq. 22-like), m."""
    rng = np.random.default_rng(seed)
    pos = rng.uniform(0.0, 1.0, (n_nodes, 3))
    n = 3 * n_nodes
    K = np.zeros((n, n))
    B = np.zeros((n, n))
    pairs = [(i, j) for i in range(n_nodes) for j in range(i + 1, n_nodes)
             if np.linalg.norm(pos[i] - pos[j]) < 0.6]
    k = 1e5 * rng.lognormal(0.0, sigma, len(pairs) + n_nodes)
    kbar = k.mean()
    for (i, j), kc in zip(pairs, k, strict=False):
        d = pos[j] - pos[i]
        P = np.outer(d, d) / (d @ d)
        for a, b, s in ((i, i, 1), (j, j, 1), (i, j, -1), (j, i, -1)):
            K[3 * a:3 * a + 3, 3 * b:3 * b + 3] += s * kc * P
            B[3 * a:3 * a + 3, 3 * b:3 * b + 3] += s * kbar * P
    for i in range(n_nodes):  # each node held by a wall contact and a weak isotropic spring
        d = rng.normal(size=3)
        P = 0.3 * np.eye(3) + np.outer(d, d) / (d @ d)
        K[3 * i:3 * i + 3, 3 * i:3 * i + 3] += k[len(pairs) + i] * P
        B[3 * i:3 * i + 3, 3 * i:3 * i + 3] += kbar * P
    if proportional:
        B = K.copy()
    m = np.repeat(1e-3 * rng.uniform(0.8, 1.2, n_nodes), 3)
    return sp.csr_matrix(K), sp.csr_matrix(B), m


def dense_roots(K, B, m, xi):
    """All 2n complex frequencies ω = iλ from the eigenvalues λ of A (Eq. 23)."""
    Kd, Bd = K.toarray(), B.toarray()
    n = Kd.shape[0]
    A = np.block([[np.zeros((n, n)), np.eye(n)],
                  [-Kd / m[:, None], -xi * Bd / m[:, None]]])
    return 1j * scipy.linalg.eigvals(A)


def nearest(roots, w):
    return roots[np.argmin(np.abs(roots - w))]


def test_proportional_damping_obeys_eq9_and_exact_branch_point():
    K, B, m = spring_network(9, seed=1, proportional=True)
    for tr in trajectories(K, B, m, modes=[0, 13, 26]):
        w0 = tr.omega0
        assert tr.xi_nc == pytest.approx(2.0 / w0, rel=1e-12)
        assert tr.lambda_n == pytest.approx(w0, rel=1e-12)
        assert tr.g_n == pytest.approx(w0 ** 1.5, rel=1e-8)
        xi = tr.under.xi
        eq9 = -0.5j * xi * w0 ** 2 + w0 * np.sqrt(1.0 - (0.5 * xi * w0) ** 2)
        np.testing.assert_allclose(tr.under.omega, eq9, rtol=1e-10, atol=0)
        for br, sgn in ((tr.over_plus, -1.0), (tr.over_minus, 1.0)):
            xi = br.xi
            assert xi.size > 5 and np.all(xi > tr.xi_nc) and np.all(np.diff(xi) > 0)
            mu = 0.5 * xi * w0 ** 2 + sgn * w0 * np.sqrt((0.5 * xi * w0) ** 2 - 1.0)
            np.testing.assert_allclose(br.omega, -1j * mu, rtol=1e-10, atol=0)
            assert xi[-1] == pytest.approx(1.5 * tr.xi_nc, rel=1e-12)
        assert tr.notes == ()


def test_every_point_is_a_root_of_the_dense_problem():
    K, B, m = spring_network(10, seed=2)
    for tr in trajectories(K, B, m, modes=[2, 17, 29]):
        for br in (tr.under, tr.over_plus, tr.over_minus):
            assert len(br) > 3
            for xi, w in list(zip(br.xi, br.omega, strict=True))[::4]:
                roots = dense_roots(K, B, m, xi)
                assert abs(nearest(roots, w) - w) <= 1e-10 * abs(w)
        assert np.all(tr.under.omega.real > 0) and np.all(tr.under.omega.imag <= 0)
        np.testing.assert_allclose(tr.over_plus.omega.real, 0.0, atol=0)
        assert np.all(np.abs(tr.over_plus.omega) < tr.lambda_n)
        assert np.all(np.abs(tr.over_minus.omega) > tr.lambda_n)


def test_small_xi_follows_eq6():
    K, B, m = spring_network(10, seed=3)
    w0s, vecs = undamped_modes(K, m, index=[5])
    w0, e = w0s[0], vecs[:, 0]
    # first-order slope from the test's own symmetric eigen-solution: Eq. 6
    s = 1.0 / np.sqrt(m)
    kt = K.toarray() * s[:, None] * s[None, :]
    bt = B.toarray() * s[:, None] * s[None, :]
    w2, vt = np.linalg.eigh(kt)
    et = vt[:, 5]
    assert np.sqrt(w2[5]) == pytest.approx(w0, rel=1e-12)
    b_nn = et @ bt @ et
    errors = []
    for xi in (1e-3 / w0, 1e-4 / w0):
        w = nearest(dense_roots(K, B, m, xi), w0)
        errors.append(abs(w - (w0 - 0.5j * xi * b_nn)))
        tr = follow_mode(K, B, m, w0, e, xi_max=xi)
        assert tr.under.xi[-1] == pytest.approx(xi, rel=1e-14)
        assert abs(tr.under.omega[-1] - w) <= 1e-10 * w0
        assert not tr.critical
    # the error of Eq. 6 is O(xi^2)
    assert 50.0 < errors[0] / errors[1] < 200.0
    assert omega_derivative(e, w0, 0.0, B, m) == pytest.approx(-0.5j * b_nn, rel=1e-10)


def test_omega_derivative_matches_finite_difference():
    K, B, m = spring_network(8, seed=4)
    tr = trajectories(K, B, m, modes=[10], xi_max=None)[0]
    xi = 0.5 * tr.xi_nc
    h = 1e-6 * xi
    guess = tr.under.omega[np.argmin(np.abs(tr.under.xi - xi))]
    w = nearest(dense_roots(K, B, m, xi), guess)
    wp = nearest(dense_roots(K, B, m, xi + h), w)
    wm = nearest(dense_roots(K, B, m, xi - h), w)
    Q = K.toarray() - 1j * w * xi * B.toarray() - w * w * np.diag(m)
    e = scipy.linalg.null_space(Q, rcond=1e-9)
    assert e.shape[1] == 1
    d = omega_derivative(e[:, 0], w, xi, B, m)
    assert abs(d - (wp - wm) / (2 * h)) <= 1e-6 * abs(d)


def test_coalescence_is_eq7_square_root_branch_point():
    K, B, m = spring_network(10, seed=5)
    tr = trajectories(K, B, m, modes=[12])[0]
    lam, xi_nc, g = tr.lambda_n, tr.xi_nc, tr.g_n
    assert tr.critical and lam > 0 and g > 0
    # at xi_nc the dense problem has a double root at -i lambda
    roots = dense_roots(K, B, m, xi_nc)
    two = np.sort(np.abs(roots + 1j * lam))[:2]
    assert two[1] <= 1e-6 * lam
    # below and above: Eq. 7 holds with an error O(xi - xi_nc), not O(sqrt)
    for side in (-1.0, 1.0):
        res = []
        for eps in (1e-4, 1e-6):
            xi = xi_nc * (1.0 + side * eps)
            wp, wm = eq7_roots(xi, xi_nc, lam, g)
            roots = dense_roots(K, B, m, xi)
            gp, gm = nearest(roots, wp), nearest(roots, wm)
            res.append(max(abs(gp - wp), abs(gm - wm)) / (eps * xi_nc))
            sep = abs(wp - wm)
            assert sep == pytest.approx(2 * g * np.sqrt(eps * xi_nc), rel=1e-6)
            assert max(abs(gp - wp), abs(gm - wm)) < 0.05 * sep
            if side > 0:  # both roots on the negative imaginary axis
                assert abs(gp.real) <= 1e-7 * lam and abs(gm.real) <= 1e-7 * lam
            else:
                assert gp.real > 0 and gm.real < 0
        # residual / (xi - xi_nc) stays bounded as eps shrinks 100-fold
        assert res[1] < 3.0 * res[0] + 1e-3 * g


def test_trajectory_passes_continuously_through_critical_damping():
    K, B, m = spring_network(10, seed=6)
    for tr in trajectories(K, B, m, modes=[4, 20]):
        segments = tr.segments()
        assert len(segments) == 3
        for seg in segments:
            jumps = np.abs(np.diff(seg)) / np.abs(seg[1:])
            assert jumps.max() < 0.06
        # the underdamped branch ends next to -i lambda; both overdamped ones start there
        assert abs(tr.under.omega[-1] + 1j * tr.lambda_n) < 0.03 * tr.omega0
        for br in (tr.over_plus, tr.over_minus):
            assert abs(br.omega[0] + 1j * tr.lambda_n) < 0.03 * tr.omega0
        assert tr.under.xi[-1] < tr.xi_nc < min(tr.over_plus.xi[0], tr.over_minus.xi[0])
        mirror = tr.segments(mirror=True)[0][: len(tr.under)]
        np.testing.assert_allclose(mirror, -np.conj(tr.under.omega))
        path = tr.path()  # one polyline: arc, down the axis, back up, on to the other end
        assert path.size == sum(s.size for s in segments) + len(tr.over_plus) - 2
        assert np.abs(np.diff(path)).max() < 0.06 * np.abs(path).max()
        assert path[-1] == tr.over_minus.omega[-1]


def test_precomputed_undamped_modes_give_the_same_trajectory():
    K, B, m = spring_network(8, seed=9)
    s = 1.0 / np.sqrt(m)
    w2, vt = np.linalg.eigh(K.toarray() * s[:, None] * s[None, :])
    a = trajectories(K, B, m, modes=[8], omega0=np.sqrt(w2), vectors=vt * s[:, None])[0]
    b = trajectories(K, B, m, modes=[8])[0]
    assert a.xi_nc == pytest.approx(b.xi_nc, rel=1e-12)
    assert a.lambda_n == pytest.approx(b.lambda_n, rel=1e-12)


def test_degenerate_undamped_frequency():
    # an extra sphere held isotropically (K = k I) but damped anisotropically: its
    # frequency is triple at xi = 0 and B splits it (degenerate perturbation theory)
    K1, B1, m1 = spring_network(6, seed=9)
    k, mass = 2.3e5, 1.1e-3
    n1, n2 = np.array([1.0, 2.0, 2.0]) / 3.0, np.array([2.0, 1.0, -2.0]) / 3.0
    b_blk = 1e5 * (0.3 * np.eye(3) + np.outer(n1, n1) + 0.5 * np.outer(n2, n2))
    K = sp.block_diag([K1, sp.csr_matrix(k * np.eye(3))], format="csr")
    B = sp.block_diag([B1, sp.csr_matrix(b_blk)], format="csr")
    m = np.concatenate([m1, np.full(3, mass)])
    w0 = np.sqrt(k / mass)
    e0 = np.zeros(m.size)
    e0[-3:] = 0.9 * n1 + 0.3 * n2 + 0.3 * np.cross(n1, n2)  # mostly along n1
    e0 /= np.sqrt(e0 @ (m * e0))
    tr = follow_mode(K, B, m, w0, e0)
    assert any("degenerate" in n for n in tr.notes)
    b = 1e5 * 1.3  # the B eigenvalue along n1
    xi = tr.under.xi
    exact = -0.5j * xi * b / mass + np.sqrt(w0 ** 2 - (0.5 * xi * b / mass) ** 2)
    np.testing.assert_allclose(tr.under.omega, exact, rtol=1e-10)
    assert tr.xi_nc == pytest.approx(2.0 * np.sqrt(k * mass) / b, rel=1e-10)


def test_degeneracy_that_damping_does_not_split():
    # regression (100 spheres, seed 1: "no overdamped root found at mu/w0 = -0"): a sphere
    # held AND damped isotropically (K = k I, B = b I) keeps its triple frequency for every
    # xi, so the bordered Newton is singular at every step. Truth: the dense roots of Eq. 23
    # and the one-sphere oscillator m w^2 + i xi b w - k = 0 (the triple root).
    K1, B1, m1 = spring_network(6, seed=9)
    k, b, mass = 2.3e5, 1.7e5, 1.1e-3
    K = sp.block_diag([K1, sp.csr_matrix(k * np.eye(3))], format="csr")
    B = sp.block_diag([B1, sp.csr_matrix(b * np.eye(3))], format="csr")
    m = np.concatenate([m1, np.full(3, mass)])
    w0 = np.sqrt(k / mass)
    w_all = undamped_modes(K, m, index=range(m.size))[0]
    top = np.flatnonzero(np.abs(w_all - w0) <= 1e-9 * w0)
    assert top.size == 3
    tr = trajectories(K, B, m, modes=[int(top[1])])[0]
    assert tr.omega0 == pytest.approx(w0, rel=1e-12)
    assert tr.xi_nc == pytest.approx(2.0 * np.sqrt(k * mass) / b, rel=1e-12)
    assert tr.lambda_n == pytest.approx(w0, rel=1e-12)
    assert tr.g_n == pytest.approx(np.sqrt(b * w0 / mass), rel=1e-10)  # 1-DOF Eq. 7
    assert len(tr.under) > 5 and len(tr.over_plus) > 5 and len(tr.over_minus) > 5
    for br in (tr.under, tr.over_plus, tr.over_minus):
        for xi, w in list(zip(br.xi, br.omega, strict=True))[::3]:
            roots = dense_roots(K, B, m, xi)
            exact = np.roots([mass, 1j * xi * b, -k])
            assert np.min(np.abs(exact - w)) <= 1e-10 * abs(w)
            close = np.abs(roots - w) <= 1e-7 * abs(w)
            assert np.count_nonzero(close) == 3  # a triple root of the dense problem
    assert np.all(tr.under.omega.real > 0) and np.all(np.diff(tr.under.xi) > 0)
    assert np.all(np.abs(tr.over_plus.omega) < w0) and np.all(np.abs(tr.over_minus.omega) > w0)
    assert tr.over_minus.xi[-1] == pytest.approx(1.5 * tr.xi_nc, rel=1e-12)
    assert any("closed form" in n for n in tr.notes)


def test_xi_max_below_critical_and_masses_per_sphere():
    K, B, m = spring_network(8, seed=7)
    w0s, vecs = undamped_modes(K, m[::3], index=[3])
    tr = follow_mode(K, B, m[::3], w0s[0], vecs[:, 0], xi_max=0.3 / w0s[0])
    assert not tr.critical and np.isnan(tr.xi_nc) and len(tr.over_plus) == 0
    assert tr.under.xi[-1] == pytest.approx(0.3 / w0s[0], rel=1e-14)
    np.testing.assert_array_equal(dofs_masses(m[::3], K.shape[0]), m)
    near = undamped_modes(K, m, near=[w0s[0] * 1.0001])[0]
    assert near[0] == pytest.approx(w0s[0], rel=1e-12)


def test_bad_input_is_refused():
    K, B, m = spring_network(6, seed=8)
    w0s, vecs = undamped_modes(K, m, index=[2])
    with pytest.raises(ValueError, match="omega0"):
        follow_mode(K, B, m, -1.0, vecs[:, 0])
    with pytest.raises(ValueError, match="not an undamped eigenvector"):
        follow_mode(K, B, m, 1.1 * w0s[0], vecs[:, 0])
    with pytest.raises(ValueError, match="masses"):
        follow_mode(K, B, m[:5], w0s[0], vecs[:, 0])
    with pytest.raises(ValueError, match="exactly one"):
        undamped_modes(K, m)
