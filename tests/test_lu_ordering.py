"""Fill-reducing orderings of the damped windows' LU (simulate.spectrum.ordering).

Truth used here: the dense solve of Q(σ) x = b (``numpy.linalg.solve``) and the
residual of Q(σ) itself; the roots of the same window and band with SuperLU's own
minimum-degree ordering (the route before nested dissection) and the dense
``scipy.linalg.eigvals`` roots (:class:`simulate.spectrum.solvers.DampedSolver`); on a
3-D grid graph, nested dissection's known advantage in fill over minimum degree.
"""

from __future__ import annotations

import sys

import numpy as np
import pytest
import scipy.sparse as sp

from simulate.spectrum import ordering as od
from simulate.spectrum.damped_windows import WindowTask, band_roots, solve_window
from simulate.spectrum.first_order import pair_error
from simulate.spectrum.matrices import (
    damping_constants,
    damping_matrix,
    mass_normalise,
    random_network,
    stiffness_matrix,
)
from simulate.spectrum.solvers import DampedSolver, isolated_dofs, undamped
from simulate.validation.executor import LocalExecutor

needs_metis = pytest.mark.skipif(not od.have_metis(), reason="pymetis not installed")


@pytest.fixture(scope="module")
def small():
    contacts, masses, _ = random_network(60, seed=3, n_rattlers=2)
    n = masses.size
    K = stiffness_matrix(contacts, n)
    B = damping_matrix(contacts, n)
    u = undamped(K, masses, B=B)
    ratio = float(np.max(damping_constants(contacts) / contacts.stiffness))
    return masses, K, B, u.omega0[u.nonzero], ratio


@pytest.fixture(scope="module")
def net():
    contacts, masses, _ = random_network(120, seed=5, n_rattlers=3)
    n = masses.size
    K = stiffness_matrix(contacts, n)
    B = damping_matrix(contacts, n)
    Kt, Bt = mass_normalise(K, masses), mass_normalise(B, masses)
    act = np.flatnonzero(~isolated_dofs(Kt, Bt))
    ratio = float(np.max(damping_constants(contacts) / contacts.stiffness))
    return masses, K, B, sp.csc_array(Kt[act][:, act]), sp.csc_array(Bt[act][:, act]), act, ratio


def _q(Kt, Bt, xi, shift):
    sigma = -1j * shift
    return sp.csc_array(Kt + (sigma * xi) * Bt + sigma ** 2 * sp.eye_array(Kt.shape[0]))


@needs_metis
def test_nested_dissection_is_a_permutation_keeping_spheres_together(net):
    _, K, _, Kt, Bt, act, _ = net
    m = act.size
    assert m < K.shape[0]                            # rattlers: isolated DOFs were dropped
    for groups in (act // 3, None):
        p = od.nested_dissection(Kt + Bt, groups)
        assert p.shape == (m,) and np.array_equal(np.sort(p), np.arange(m))
    p = od.nested_dissection(Kt + Bt, act // 3)
    g = (act // 3)[p]                         # sphere of each position: one run per sphere
    runs = np.flatnonzero(np.diff(g) != 0).size + 1
    assert runs == np.unique(g).size
    assert not np.array_equal(p, np.arange(m))                  # it does reorder
    with pytest.raises(ValueError, match="groups"):
        od.nested_dissection(Kt, np.zeros(m + 1, int))


@needs_metis
def test_nested_dissection_of_tiny_and_edgeless_graphs():
    for m in (0, 1, 2, 5):                   # METIS itself fails on an empty graph
        p = od.nested_dissection(sp.eye_array(m, format="csr"))
        assert np.array_equal(np.sort(p), np.arange(m))


@pytest.mark.parametrize("method", ["nd", "mmd"])
def test_ordered_lu_solves_as_the_dense_solve(net, method):
    if method == "nd" and not od.have_metis():
        pytest.skip("pymetis not installed")
    _, _, _, Kt, Bt, act, _ = net
    w = float(np.sqrt(0.25 * np.abs(Kt).sum(axis=1).max()))
    xi = 0.3 / w
    Q = _q(Kt, Bt, xi, complex(w, -0.1 * w))
    order = od.choose_ordering(Kt + Bt, groups=act // 3, method=method)
    assert order.method == method and (order.perm is None) == (method == "mmd")
    lu = od.OrderedLU(Q, order)
    assert lu.ordering == method and lu.nnz >= Q.nnz
    rng = np.random.default_rng(0)
    b = rng.standard_normal((act.size, 3)) + 1j * rng.standard_normal((act.size, 3))
    x = lu.solve(b)
    dense = np.linalg.solve(Q.toarray(), b)
    assert np.linalg.norm(x - dense) <= 1e-10 * np.linalg.norm(dense)
    r = Q @ x - b
    assert np.linalg.norm(r) <= 1e-10 * np.linalg.norm(b)
    x1 = lu.solve(b[:, 0].real)                                     # 1-D, real right-hand side
    assert np.linalg.norm(Q @ x1 - b[:, 0].real) <= 1e-10 * np.linalg.norm(b[:, 0].real)


@needs_metis
def test_nested_dissection_fills_less_than_minimum_degree_on_a_3d_grid():
    n = 16                                    # 7-point Laplacian of a 16³ grid, + shift
    lap = sp.diags_array([-1.0, 2.0, -1.0], offsets=[-1, 0, 1], shape=(n, n))
    eye = sp.eye_array(n)
    A = (sp.kron(sp.kron(lap, eye), eye) + sp.kron(sp.kron(eye, lap), eye)
         + sp.kron(sp.kron(eye, eye), lap) + 0.1 * sp.eye_array(n ** 3)).tocsc()
    nd = od.OrderedLU(A, od.choose_ordering(A, method="nd"))
    mmd = od.OrderedLU(A, od.choose_ordering(A, method="mmd"))
    assert nd.nnz < 0.9 * mmd.nnz
    b = np.ones(n ** 3)
    assert np.linalg.norm(A @ nd.solve(b).real - b) < 1e-10 * np.linalg.norm(b)


@needs_metis
def test_one_window_has_the_same_roots_with_both_orderings(net):
    masses, K, B, Kt, Bt, act, _ = net
    w = float(np.sqrt(0.25 * np.abs(Kt).sum(axis=1).max()))
    xi = 0.2 / w
    shift = complex(w, -0.05 * w)
    res = {}
    for method in ("nd", "mmd"):
        order = od.choose_ordering(Kt + Bt, groups=act // 3, method=method)
        res[method] = solve_window(WindowTask(Kt=Kt, Bt=Bt, xi=xi, shift=shift, k=12,
                                              ordering=order))
        assert res[method].ordering == method and res[method].lu_nnz > 0
    a, b = res["nd"].omega, res["mmd"].omega
    assert a.size == b.size == 12
    assert pair_error(a, b).max() < 1e-10
    assert abs(res["nd"].radius - res["mmd"].radius) < 1e-10 * abs(shift)
    spec = DampedSolver.from_matrices(K, B, masses).solve(xi)
    nearest = spec.omega[np.argsort(np.abs(spec.omega - shift))[:12]]
    assert pair_error(a, nearest).max() < 1e-9


@needs_metis
def test_band_roots_equal_with_nd_and_mmd_and_say_which(small):
    masses, K, B, w0, ratio = small
    xi = 0.2 / w0.max()
    band = tuple(np.quantile(w0, [0.4, 0.6]))
    bs = {m: band_roots(K, B, masses, xi, band, n_windows=2, k=20, damping_ratio=ratio,
                        executor=LocalExecutor(1), ordering=m) for m in ("nd", "mmd")}
    for m, b in bs.items():
        s = b.summary()
        assert b.covered and s["lu_ordering"] == m
        assert len(s["lu_nnz"]) == s["n_windows"] and min(s["lu_nnz"]) > 0
    assert bs["nd"].omega.size == bs["mmd"].omega.size > 0
    assert pair_error(bs["nd"].omega, bs["mmd"].omega).max() < 1e-10
    assert od.resolve_ordering("auto") == "nd"


def test_without_pymetis_auto_falls_back_to_minimum_degree(net, small, monkeypatch):
    _, _, _, Kt, Bt, act, _ = net
    monkeypatch.setitem(sys.modules, "pymetis", None)             # import fails
    assert not od.have_metis()
    assert od.resolve_ordering("auto") == "mmd"
    assert od.choose_ordering(Kt + Bt, groups=act // 3).method == "mmd"
    with pytest.raises(ValueError, match="pymetis"):
        od.resolve_ordering("nd")
    with pytest.raises(ImportError, match="pymetis"):
        od.nested_dissection(Kt)
    masses, K, B, w0, ratio = small
    xi = 0.2 / w0.max()
    lo, hi = np.quantile(w0, [0.4, 0.55])
    bs = band_roots(K, B, masses, xi, (lo, hi), n_windows=2, k=20, damping_ratio=ratio)
    assert bs.covered and bs.summary()["lu_ordering"] == "mmd"
    spec = DampedSolver.from_matrices(K, B, masses).solve(xi)
    ref = spec.omega[spec.measured()]
    ref = ref[(np.abs(ref) >= lo) & (np.abs(ref) <= hi)]
    assert bs.omega.size == ref.size and pair_error(bs.omega, ref).max() < 1e-8


def test_unknown_ordering_is_refused(net):
    masses, K, B, *_ = net
    with pytest.raises(ValueError, match="LU ordering 'amd'"):
        od.resolve_ordering("amd")
    with pytest.raises(ValueError, match="LU ordering"):
        band_roots(K, B, masses, 1e-6, (1.0, 2.0), ordering="amd")
