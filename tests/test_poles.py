"""Pole extraction (invert.poles) against independent truth.

Truth: an exact rational function built from chosen poles and residues (no
noise: the poles to 1e-8), the simulator's M̃(ω) of a settled 10-sphere Hertz
packing (simulate.spectrum.effective_mass, direct sparse solves) whose true poles,
residues and modal masses come from the dense eigenproblem of Eq. 23
(simulate.spectrum.effmass_poles, checked here against the direct M̃), and repeated
noise realisations for the coverage of the 1σ/2σ intervals.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from invert.poles import PoleModel, extract_poles, spectrum_from_arrays
from invert.poles.model import from_laplace, to_laplace
from invert.poles.rational import HAVE_AAA, aaa_poles, vector_fit
from simulate.spectrum.effmass_poles import effective_mass_poles, match_poles


def rational_truth(seed: int = 0, n: int = 8):
    rng = np.random.default_rng(seed)
    re = np.sort(rng.uniform(1e3, 1e4, n))
    im = -re * rng.uniform(0.005, 0.04, n)
    mass = rng.uniform(0.05, 1.0, n)
    p = re + 1j * im
    # residues of damped oscillators m ω_n²(1 - iωξ)/(...) have A = -m p²/(2 Re p); perturb
    a = -mass * p ** 2 / (2 * re) * (1 + 0.1j * rng.normal(size=n))
    p = np.r_[p, -2500j]
    a = np.r_[a, 0.3j * 2500]                       # overdamped root, modal mass 0.3
    return PoleModel(p, a, 0.2)


def test_model_symmetry_and_modal_mass_sum():
    m = rational_truth()
    w = np.array([1.0 + 0.5j, 3e3 - 20j, 7e3 + 1e2j])
    np.testing.assert_allclose(m(-np.conj(w)), np.conj(m(w)), rtol=1e-13)
    # Σ m_p + M_∞ = M̃(0)
    assert m.modal_mass.sum() + m.constant == pytest.approx(m(np.array([0.0]))[0].real,
                                                            rel=1e-12)
    assert abs(m(np.array([0.0]))[0].imag) < 1e-12
    # the overdamped root's term is i a/(ω + iγ): modal mass a/γ
    assert m.modal_mass[-1] == pytest.approx(0.3, rel=1e-14)
    back = from_laplace(*to_laplace(m), m.constant)
    order = np.argsort(np.abs(back.poles))
    np.testing.assert_allclose(back.poles[order], m.poles[np.argsort(np.abs(m.poles))],
                               rtol=1e-15)
    ww = np.linspace(0, 1.2e4, 50)
    np.testing.assert_allclose(back(ww), m(ww), rtol=1e-12)


def _match_rel(found, true):
    return np.array([np.min(np.abs(found - t)) / abs(t) for t in true])


def test_exact_rational_data_gives_the_poles_to_1e_8():
    truth = rational_truth()
    w = np.linspace(0.0, 1.1e4, 900)
    spec = spectrum_from_arrays(w, truth(w), grain_mass=float(truth.modal_mass.sum()))
    res = extract_poles(spec, orders=[4, 8, 9, 10, 12])
    got = res.model
    assert res.physical.sum() == len(truth) and not res.background.any()
    assert _match_rel(got.poles, truth.poles).max() < 1e-8
    o_t, o_g = np.argsort(np.abs(truth.poles)), np.argsort(np.abs(got.poles))
    np.testing.assert_allclose(got.residues[o_g], truth.residues[o_t], rtol=1e-7)
    np.testing.assert_allclose(got.modal_mass[o_g], truth.modal_mass[o_t], rtol=1e-7)
    assert got.constant == pytest.approx(truth.constant, rel=1e-7)
    tab = res.table()
    assert (tab["class"] == "overdamped").sum() == 1
    assert tab.loc[tab["class"] == "overdamped", "re"].iloc[0] == 0.0


@pytest.mark.skipif(not HAVE_AAA, reason="scipy.interpolate.AAA needs scipy >= 1.15")
def test_aaa_and_vector_fitting_agree_on_exact_data():
    truth = rational_truth(seed=3)
    w = np.linspace(0.0, 1.1e4, 700)
    h = truth(w)
    aaa, zeros = aaa_poles(w, h)
    assert _match_rel(aaa.poles, truth.poles).max() < 1e-8
    vf = vector_fit(w, h, n_pairs=len(truth), n_iter=30)
    assert _match_rel(vf.poles, truth.poles).max() < 1e-8
    res = extract_poles(spectrum_from_arrays(w, h), start="aaa")
    assert _match_rel(res.model.poles[res.physical], truth.poles).max() < 1e-8
    assert res.physical.sum() == len(truth)


def test_coverage_of_the_intervals_from_repeated_noise():
    """20 noise realisations: the error of each pole against its 1σ (Re and Im)."""
    truth = PoleModel([2e3 - 30j, 3.1e3 - 80j, 5e3 - 60j],
                      [-0.4 * 2e3 / 2, -0.3 * 3.1e3 / 2, -0.5 * 5e3 / 2], 0.1)
    w = np.linspace(500.0, 6500.0, 600)
    h0 = truth(w)
    rng = np.random.default_rng(7)
    z = []
    for _ in range(20):
        s = 0.01 * np.abs(h0) / np.sqrt(2)
        h = h0 + s * (rng.normal(size=w.size) + 1j * rng.normal(size=w.size))
        res = extract_poles(spectrum_from_arrays(w, h, sigma=s), orders=[3, 4, 5])
        tab = res.table()
        got = (tab["re"] + 1j * tab["im"]).to_numpy()
        ot, _ = match_poles(got, truth.poles, rtol=0.01)
        assert np.all(ot >= 0)
        for j, i in enumerate(ot):
            z += [(got[i].real - truth.poles[j].real) / tab["re_err"][i],
                  (got[i].imag - truth.poles[j].imag) / tab["im_err"][i]]
    z = np.abs(np.array(z))
    # 120 z values: the 68 % and 95 % intervals cover 0.68 ± 0.09 and 0.95 ± 0.05
    assert 0.58 <= np.mean(z < 1) <= 0.80
    assert 0.89 <= np.mean(z < 1.96) <= 1.0


# ------------------------------------------------------------------ the simulator's M~


_PACKING: list = []   # the settled packing of the fixture, for the stage that loads a folder


@pytest.fixture(scope="module")
def packing_matrices():
    from simulate.model.container import Container
    from simulate.packing.params import PackingParams
    from simulate.packing.settle import settle
    from simulate.spectrum.matrices import damping_matrix, stiffness_matrix

    pk = settle(PackingParams(n_spheres=10, radius=1e-3, container=Container(0.005, 0.005),
                              seed=2), progress=False)
    assert pk.converged
    K = stiffness_matrix(pk.contacts, pk.n)
    B = damping_matrix(pk.contacts, pk.n)
    m = np.repeat(pk.masses, 3)
    wmax = float(np.sqrt(scipy.linalg.eigh(K.toarray(), np.diag(m), eigvals_only=True)[-1]))
    _PACKING[:] = [pk]
    return K, B, pk.masses, wmax


def test_true_poles_reproduce_the_direct_effective_mass(packing_matrices):
    from simulate.spectrum.effective_mass import effective_mass

    K, B, masses, wmax = packing_matrices
    xi = 0.1 / wmax
    tp = effective_mass_poles(K, B, masses, xi)
    w = np.linspace(0.0, 1.3 * wmax, 200)
    direct = effective_mass(K, B, masses, w, xi).mass
    model = PoleModel(tp.poles, tp.residues, 0.0)
    np.testing.assert_allclose(model(w), direct, rtol=0, atol=1e-9 * np.abs(direct).max())
    assert tp.modal_mass.sum() == pytest.approx(tp.grain_mass, rel=1e-9)


#: visible = |modal mass| >= 1 % of the grain mass; recovered = within 1 % of |ω_p|
VISIBLE = 0.01


@pytest.mark.parametrize("eps, min_recovered", [(0.001, 1.0), (0.01, 1.0), (0.05, 0.9)])
def test_poles_of_the_simulated_packing_with_noise(packing_matrices, eps, min_recovered):
    from invert.analysis import analyze
    from invert.io import modes_from_array
    from simulate.spectrum.effective_mass import effective_mass

    K, B, masses, wmax = packing_matrices
    xi = 0.1 / wmax
    tp = effective_mass_poles(K, B, masses, xi)
    top = 0.6 * wmax
    w = np.linspace(0.02 * wmax, top, 800)
    clean = effective_mass(K, B, masses, w, xi).mass
    rng = np.random.default_rng(11)
    s = eps * np.abs(clean) / np.sqrt(2)    # complex Gaussian noise, E|n|² = (eps |M~|)²
    data = clean + s * (rng.normal(size=w.size) + 1j * rng.normal(size=w.size))
    res = extract_poles(spectrum_from_arrays(w, data, sigma=s, grain_mass=tp.grain_mass))
    tab = res.table()
    got = (tab["re"] + 1j * tab["im"]).to_numpy()
    visible = (np.abs(tp.modal_mass) >= VISIBLE * tp.grain_mass) & (np.abs(tp.poles) < 0.97 * top)
    assert visible.sum() >= 10
    of_true, of_found = match_poles(got, tp.poles, rtol=0.01)
    recovered = (of_true >= 0) & visible
    assert recovered.sum() / visible.sum() >= min_recovered
    # spurious: a reported pole of visible modal mass that matches no true pole
    big = np.abs(tab["modal_mass"].to_numpy()) >= VISIBLE * tp.grain_mass
    assert np.count_nonzero(big & (of_found < 0)) <= 1
    # errors against σ on the recovered visible poles (measured: 95 % intervals cover
    # 0.92-1.0, 68 % intervals only 0.42-0.62: σ is too small at the core)
    idx = of_true[recovered]
    z = np.abs(np.r_[(got[idx].real - tp.poles[recovered].real) / tab["re_err"].to_numpy()[idx],
                     (got[idx].imag - tp.poles[recovered].imag) / tab["im_err"].to_numpy()[idx]])
    assert np.mean(z < 1.96) >= 0.85
    assert np.mean(z < 1.0) >= 0.35
    # the modal masses of the recovered poles
    mm_err = np.abs(tab["modal_mass"].to_numpy()[idx] - tp.modal_mass[recovered])
    assert np.all(mm_err <= 5 * tab["modal_mass_err"].to_numpy()[idx] + 1e-3 * tp.grain_mass)
    # ξ from the recovered poles (with their σ) against ξ from the same true poles
    found_modes = modes_from_array(got[idx], sigma_re=tab["re_err"].to_numpy()[idx],
                                   sigma_im=tab["im_err"].to_numpy()[idx])
    true_modes = modes_from_array(tp.poles[recovered], sigma_re=tab["re_err"].to_numpy()[idx],
                                  sigma_im=tab["im_err"].to_numpy()[idx])   # same weights
    xi_f = analyze(found_modes, estimator="wls", n_boot=0).datasets["0"].xi
    xi_t = analyze(true_modes, estimator="wls", n_boot=0).datasets["0"].xi
    # (the circle's ξ differs from the simulated ξ with Eq. 22 damping: validate's subject)
    assert abs(xi_f.value - xi_t.value) <= 3 * xi_f.stderr + 1e-3 * xi_t.value


def test_validate_pole_path_stage(packing_matrices, tmp_path):
    """The stage ``granular-dos validate --poles-noise`` runs, on a saved packing."""
    from simulate.validation.params import check_poles_args
    from simulate.validation.poles import poles_stage

    K, B, masses, wmax = packing_matrices
    folder = _PACKING[0].save(tmp_path / "packing")
    xi = 0.05 / wmax
    summary = poles_stage(tmp_path / "pp", folder, [{"dataset": "lvl", "xi": xi}],
                          damping="eq22", noise=[0.001], n_freq=400, seed=1)
    (row,) = summary["rows"]
    assert row["n_visible"] >= 10 and row["recovered_fraction"] >= 0.8
    assert row["spurious_visible"] <= 2
    # ξ of the recovered poles against ξ of the same true poles, same σ
    assert abs(row["xi_hat_s"] - row["xi_hat_true_poles_s"]) <= 3 * row["xi_hat_err_s"] \
        + 1e-3 * row["xi_hat_true_poles_s"]
    assert (tmp_path / "pp" / "summary.md").exists() and (tmp_path / "pp" / row["file"]).exists()
    with pytest.raises(ValueError, match="--poles-noise"):
        check_poles_args([0.0], 100)
    with pytest.raises(ValueError, match="--poles-freq"):
        check_poles_args([0.01], 10)
