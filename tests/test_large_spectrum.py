"""Large-N spectral routes (issue 16) against the dense solvers and exact results.

Truth used here: exact eigenvalues of K̃ (``scipy.linalg.eigh`` on the dense
matrix, via :func:`simulate.spectrum.solvers.undamped`), all damped roots of Eq. 23 from
the dense ``scipy.linalg.eigvals`` (:class:`simulate.spectrum.solvers.DampedSolver`), and
Eq. 9, exact under B = K.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sp

from simulate.spectrum.damped_windows import band_roots, solve_window
from simulate.spectrum.first_order import eq9_roots, fast_path_error, fast_roots, pair_error
from simulate.spectrum.matrices import (
    damping_constants,
    damping_matrix,
    mass_normalise,
    random_network,
    stiffness_matrix,
)
from simulate.spectrum.ordering import have_metis
from simulate.spectrum.solvers import DampedSolver, undamped
from simulate.spectrum.stochastic_dos import (
    jackson_kernel,
    kpm_dos,
    ks_distance,
    slq_dos,
    zero_subspace,
)
from simulate.validation.executor import LocalExecutor

PAPER = Path(__file__).resolve().parents[1] / "sample_data" / "paper"


@pytest.fixture(scope="module")
def net():
    contacts, masses, _ = random_network(60, seed=3, n_rattlers=2)
    n = masses.size
    K = stiffness_matrix(contacts, n)
    B = damping_matrix(contacts, n)
    u = undamped(K, masses, B=B)
    ratio = float(np.max(damping_constants(contacts) / contacts.stiffness))
    return masses, K, B, u, ratio


def test_jackson_kernel_is_a_positive_kernel():
    g = jackson_kernel(64)
    assert g[0] == pytest.approx(1.0, abs=1e-12)
    assert np.all(np.diff(g) < 0) and g[-1] > 0


@pytest.mark.parametrize("method", ["kpm", "slq"])
def test_stochastic_dos_of_a_network_within_its_stated_bound(net, method):
    masses, K, B, u, _ = net
    w = u.omega0[u.nonzero]
    est = (kpm_dos(K, masses, B=B, n_moments=256, n_vectors=16, seed=1) if method == "kpm"
           else slq_dos(K, masses, B=B, n_steps=80, n_vectors=16, seed=1))
    # zero modes counted apart, exactly as the dense route (2 rattlers: 6 DOFs + y-slide)
    assert est.zero_modes.count == u.zero_modes.count == 7
    assert est.zero_modes.isolated_dofs == u.zero_modes.isolated_dofs
    assert est.zero_modes.translations == u.zero_modes.translations
    assert est.n_modes == w.size
    assert est.cumulative[0] == pytest.approx(0.0, abs=1.0)
    assert est.cumulative[-1] == pytest.approx(w.size, abs=1e-6 * w.size)
    ks = ks_distance(est, w)
    assert ks <= est.error_bound()
    assert ks / w.size < 0.06


def test_kpm_of_the_paper_packing_against_eigh():
    from simulate.packing.result import Packing

    pk = Packing.load(PAPER)
    K = stiffness_matrix(pk.contacts, pk.n)
    B = damping_matrix(pk.contacts, pk.n)
    u = undamped(K, pk.masses, B=B)
    w = u.omega0[u.nonzero]
    est = kpm_dos(K, pk.masses, B=B, n_moments=512, n_vectors=32, seed=0)
    assert est.zero_modes.count == u.zero_modes.count
    ks = ks_distance(est, w)
    assert ks <= est.error_bound()
    assert ks / w.size < 0.02                     # measured 0.007 (seed 0)
    # more vectors: smaller statistical error (∝ R^-1/2)
    few = kpm_dos(K, pk.masses, B=B, n_moments=512, n_vectors=8, seed=0)
    assert few.stderr.max() > 1.4 * est.stderr.max()


def test_kpm_refuses_bad_parameters(net):
    masses, K, B, _, _ = net
    with pytest.raises(ValueError, match="n_moments"):
        kpm_dos(K, masses, n_moments=7)
    with pytest.raises(ValueError, match="n_vectors"):
        kpm_dos(K, masses, n_vectors=1)


@pytest.fixture(scope="module")
def floppy():
    """200 spheres (600 DOFs, above the dense zero search): 3 rattlers, the y-slide, and six
    spheres left with 1, 1, 2, 2, 3, 2 contacts (2 + 2 + 1 + 1 + 0 + 1 floppy modes)."""
    contacts, masses, _ = random_network(200, seed=1, n_rattlers=3)
    rng = np.random.default_rng(1)
    keep = np.ones(len(contacts), dtype=bool)
    for s, nk in zip(rng.choice(200, 6, replace=False), [1, 1, 2, 2, 3, 2], strict=True):
        idx = np.flatnonzero((contacts.i == s) | (contacts.j == s))
        keep[idx[nk:]] = False
    c = contacts.take(np.flatnonzero(keep))
    K, B = stiffness_matrix(c, 200), damping_matrix(c, 200)
    return masses, K, B, undamped(K, masses, B=B)


@pytest.mark.parametrize("zero_method", ["lu", "amg"])
def test_sparse_zero_searches_count_as_dense_eigh(floppy, zero_method):
    if zero_method == "amg":
        pytest.importorskip("pyamg")
    masses, K, B, u = floppy
    zs = zero_subspace(K, masses, B=B, zero_method=zero_method)
    assert zs.method == zero_method
    # dense eigh: 9 isolated DOFs + the y-slide + 7 floppy modes
    assert zs.zero_modes.count == u.zero_modes.count == 17
    assert zs.zero_modes.isolated_dofs == u.zero_modes.isolated_dofs == 9
    assert zs.zero_modes.other == u.zero_modes.other == 7
    # the same subspace as dense eigh's null vectors (principal angles ~ 0)
    Kt = mass_normalise(K, masses)
    A = Kt[zs.active][:, zs.active].toarray()
    w, v = np.linalg.eigh(A)
    null = v[:, np.abs(w) <= u.zero_modes.threshold]
    assert zs.basis.shape == null.shape
    cosines = np.linalg.svd(null.T @ zs.basis, compute_uv=False)
    assert cosines.min() > 1 - 1e-8
    assert np.linalg.norm(A @ zs.basis, axis=0).max() <= 1e-8 * zs.norm


def test_kpm_with_the_amg_zero_search_against_eigh(floppy):
    pytest.importorskip("pyamg")
    masses, K, B, u = floppy
    w = u.omega0[u.nonzero]
    est = kpm_dos(K, masses, B=B, n_moments=256, n_vectors=16, seed=2, zero_method="amg")
    assert est.summary()["zero_method"] == "amg"
    assert est.n_modes == w.size
    ks = ks_distance(est, w)
    assert ks <= est.error_bound()
    assert ks / w.size < 0.06


def test_auto_zero_search_by_size_and_without_pyamg(monkeypatch):
    from simulate.spectrum import stochastic_dos as sd

    assert sd._zero_method("auto", sd.DENSE_ZERO_MAX) == "dense"
    assert sd._zero_method("amg", sd.DENSE_ZERO_MAX + 1) == "amg"
    assert sd._zero_method("auto", sd.AMG_MIN_DOFS - 1) == "lu"
    monkeypatch.setitem(__import__("sys").modules, "pyamg", None)     # import fails
    assert sd._zero_method("auto", sd.AMG_MIN_DOFS) == "lu"


def test_zero_search_refuses_an_unknown_method(floppy):
    masses, K, B, _ = floppy
    with pytest.raises(ValueError, match="zero_method"):
        zero_subspace(K, masses, B=B, zero_method="cholesky")


def test_kpm_of_an_unstable_stiffness_counts_its_negative_eigenvalue():
    """K with one negative eigenvalue (a diagonal entry flipped): the Chebyshev interval must
    start below it (it started at a small negative margin: moments overflowed, error 178 of
    179 modes); truth: dense eigvalsh of K̃."""
    contacts, masses, _ = random_network(60, seed=3)
    K = sp.lil_array(stiffness_matrix(contacts, 60))
    K[30, 30] = -2.0 * K[30, 30]
    K = sp.csr_array(K)
    Kt = mass_normalise(K, masses).toarray()
    w = np.linalg.eigvalsh(Kt)
    nz = np.sort(w[np.abs(w) > 1e-10 * np.abs(Kt).sum(axis=1).max()])
    assert np.sum(nz < 0) == 1
    with pytest.warns(RuntimeWarning, match="1 negative eigenvalues"):
        est = kpm_dos(K, masses, n_moments=256, n_vectors=16, seed=1)
    assert est.bounds[0] < nz[0]
    exact = np.searchsorted(nz, est.omega ** 2, side="right")
    assert est.cumulative[0] == pytest.approx(1.0, abs=1.0)
    assert np.abs(est.cumulative - exact).max() <= est.error_bound() < 0.1 * nz.size


def _dense_band(K, B, masses, xi, lo, hi):
    spec = DampedSolver.from_matrices(K, B, masses).solve(xi)
    om = spec.omega[spec.measured()]
    return om[(np.abs(om) >= lo) & (np.abs(om) <= hi)]


@pytest.mark.parametrize("scale", [0.2, 40.0])     # ξ ω_max / 0.2: light; ξ ~ 2/ω_median: heavy
def test_band_windows_equal_the_dense_roots(net, scale):
    masses, K, B, u, ratio = net
    w0 = u.omega0[u.nonzero]
    xi = 0.2 / w0.max() if scale < 1 else 2.0 / np.median(w0)
    lo, hi = np.quantile(w0, [0.3, 0.6])
    ref = _dense_band(K, B, masses, xi, lo, hi)
    bs = band_roots(K, B, masses, xi, (lo, hi), n_windows=3, k=20, damping_ratio=ratio,
                    executor=LocalExecutor(1))
    assert bs.covered
    assert len(bs.windows) > 1 and bs.n_duplicates > 0        # windows overlap ...
    assert bs.omega.size == ref.size                          # ... none missing, none twice
    d = np.abs(ref[:, None] - bs.omega[None, :]) / np.abs(ref)[:, None]
    assert d.min(axis=1).max() < 1e-8 and d.min(axis=0).max() < 1e-8
    assert pair_error(bs.omega, ref).max() < 1e-8
    assert bs.summary()["lu_ordering"] == ("nd" if have_metis() else "mmd")    # the default
    if scale > 1:
        assert bs.summary()["counts"]["overdamped"] > 0


def test_band_windows_in_local_processes(net):
    masses, K, B, u, ratio = net
    w0 = u.omega0[u.nonzero]
    xi = 0.5 / w0.max()
    lo, hi = np.quantile(w0, [0.1, 0.3])
    ref = _dense_band(K, B, masses, xi, lo, hi)
    with LocalExecutor(2) as ex:
        bs = band_roots(K, B, masses, xi, (lo, hi), n_windows=2, k=20, damping_ratio=ratio,
                        executor=ex)
    assert bs.covered and bs.omega.size == ref.size
    assert pair_error(bs.omega, ref).max() < 1e-8


def test_one_window_returns_the_nearest_roots(net):
    masses, K, B, u, _ = net
    from simulate.spectrum.damped_windows import WindowTask
    from simulate.spectrum.matrices import mass_normalise
    from simulate.spectrum.solvers import isolated_dofs

    Kt, Bt = mass_normalise(K, masses), mass_normalise(B, masses)
    act = np.flatnonzero(~isolated_dofs(Kt, Bt))
    xi = 1e-6
    shift = complex(np.median(u.omega0[u.nonzero]))
    res = solve_window(WindowTask(Kt=Kt[act][:, act], Bt=Bt[act][:, act], xi=xi, shift=shift,
                                  k=10))
    spec = DampedSolver.from_matrices(K, B, masses).solve(xi)
    nearest = spec.omega[np.argsort(np.abs(spec.omega - shift))[:10]]
    assert pair_error(res.omega, nearest).max() < 1e-9
    assert res.backward_error.max() < 1e-10


def test_band_refuses_bad_band(net):
    masses, K, B, _, _ = net
    with pytest.raises(ValueError, match="band"):
        band_roots(K, B, masses, 1e-6, (2.0, 1.0))
    with pytest.raises(ValueError, match="xi"):
        band_roots(K, B, masses, 0.0, (1.0, 2.0))


def test_fast_path_is_exact_for_proportional_damping(net):
    masses, K, _, u, _ = net
    w0 = u.omega0[u.nonzero]
    xis = np.array([0.1, 1.0, 1.9, 3.0]) / w0.max()          # incl. overdamped modes
    err = fast_path_error(K, K, masses, xis)
    assert err.max_rel.max() < 1e-10
    plus, minus = eq9_roots(np.array([1.0, 4.0]), 1.0)     # ξω0 = 1 (under) and 4 (over)
    assert plus[0].real > 0 and abs(plus[0]) == pytest.approx(1.0)
    assert plus[1].real == 0 and abs(plus[1]) < 2.0 < abs(minus[1])


@pytest.mark.parametrize("form", ["eq14", "modal"])
def test_fast_path_error_is_second_order_in_delta_b(net, form):
    masses, K, B, u, _ = net
    w0 = u.omega0[u.nonzero]
    xis = np.array([0.1, 0.5]) / w0.max()
    e1 = fast_path_error(K, K + 0.1 * (B - K), masses, xis, form=form).max_rel
    e2 = fast_path_error(K, K + 0.05 * (B - K), masses, xis, form=form).max_rel
    assert np.all(e1 > 0)
    assert np.allclose(e1 / e2, 4.0, rtol=0.15)            # halving ΔB quarters the error


def test_fast_roots_count_and_zero_dB(net):
    _, _, _, u, _ = net
    w0 = u.omega0[u.nonzero]
    r = fast_roots(w0, None, 1e-6)
    assert r.size == 2 * w0.size
    assert np.allclose(np.abs(r[:w0.size]), w0)               # Eq. 10 circles
    with pytest.raises(ValueError, match="xi"):
        fast_roots(w0, None, -1.0)
