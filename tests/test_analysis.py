"""The one call `analyze` against independent spring-network truth and invariances."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from networks import (
    critical_margin,
    damped_roots,
    gram_stiffness,
    measured_modes,
    psd_perturbation,
    random_masses,
    spring_network,
    undamped_truth,
)

from invert.analysis import analyze
from invert.io import InputError
from invert.io.columns import MODES_COLUMNS
from invert.modes import ModeSet

# ξ in units of 2/ω_max; the seed-2 network below keeps every mode more than 1e-3
# (relative, |ξω0/2 − 1|) away from critical damping at these values (asserted).
FACTORS = (1e-4, 0.3, 1.6, 3.0)


@pytest.fixture(scope="module")
def net():
    rng = np.random.default_rng(2)
    n = 80
    m = random_masses(rng, n)
    K = gram_stiffness(rng, n, shift=0.2)  # ω0 spread ≈ 5.5: both classes at 3·2/ω_max
    truth = undamped_truth(K, m)
    wmax = truth.omega0.max()
    spectra = {}
    for f in FACTORS:
        xi = f * 2.0 / wmax
        assert critical_margin(truth.omega0, xi) > 1e-3
        meas = measured_modes(damped_roots(K, m, xi * K))
        perm = rng.permutation(meas.omega.size)  # mix the classes in the listing
        spectra[f] = (xi, meas.omega[perm], meas.kind[perm])
    return dict(m=m, K=K, truth=truth, spectra=spectra, rng=rng)


@pytest.mark.parametrize("factor", FACTORS)
def test_proportional_network_recovers_xi_omega0_and_zero_deviation(net, factor):
    xi, omega, kind = net["spectra"][factor]
    truth = net["truth"]
    res = analyze(ModeSet.from_omega(omega), n_boot=50, seed=1)
    ds = res.datasets["0"]
    n_axis = int(np.count_nonzero(kind == "overdamped"))
    expected = {"wls", "robust", "bootstrap", "median", "whole"}
    assert set(ds.xi_estimators) == expected | ({"overdamped"} if n_axis >= 4 else set())
    for name, est in ds.xi_estimators.items():   # B = K: every estimator is exact
        assert est.value == pytest.approx(xi, rel=1e-8), name
    assert ds.xi.value == pytest.approx(xi, rel=1e-8)
    assert ds.xi_dos.value == pytest.approx(xi, rel=1e-8)
    assert ds.xi_dos.estimator == ("overdamped" if n_axis >= 4 else ds.xi.estimator)
    t = res.table
    assert list(t.columns) == list(MODES_COLUMNS) and len(t) == omega.size
    np.testing.assert_array_equal(t["class"].to_numpy(), kind)
    counted = np.sort(t["omega0"].dropna().to_numpy())
    assert counted.size == truth.omega0.size  # each undamped mode once
    np.testing.assert_allclose(counted, truth.omega0, rtol=1e-8, atol=0)
    assert ds.counts["underdamped"] + ds.counts["overdamped"] // 2 == truth.omega0.size
    under = t["class"] == "underdamped"
    dB = t.loc[under, "dB_nn"].to_numpy()
    w0 = t.loc[under, "omega0"].to_numpy()
    assert np.all(np.isfinite(dB))  # B = K: every underdamped mode has an intersection
    assert np.all(np.abs(dB) <= 1e-8 * w0**2)
    assert np.all(t.loc[under, "dB_nn_lo"] < 0) and np.all(t.loc[under, "dB_nn_hi"] > 0)
    over = t["class"] == "overdamped"
    assert np.all(t.loc[over & (t.branch == "+"), "omega0"].isna())
    assert np.all(t.loc[over & (t.branch == "+"), "mode_flags"].str.contains("plus_branch"))
    assert np.all(t.loc[over & (t.branch == "-"), "omega0"] > 2.0 / xi)
    assert (t.loc[over, "branch"] == "-").sum() == (t.loc[over, "branch"] == "+").sum()
    assert np.all(t.loc[~over, "branch"] == "")
    assert ds.proportional.consistent
    # DOS: counts add up to the counted modes, partial DOS where the paper puts them
    tot = res.dos[res.dos.part == "total"]
    assert tot["count"].sum() == truth.omega0.size
    if factor >= 1.6:
        od = res.dos[res.dos.part == "overdamped"]
        assert od["count"].sum() == (t.branch == "-").sum()
        assert od.loc[od["count"] > 0, "omega0_hi"].min() > 2.0 / xi


def test_rayleigh_damping_is_flagged_and_alpha_beta_recovered(net):
    m, K, truth = net["m"], net["K"], net["truth"]
    wmin, wmax = truth.omega0.min(), truth.omega0.max()
    alpha, beta = 0.2 * wmin, 0.3 * 2.0 / wmax  # damping ratio (α/ω0 + βω0)/2 < 1: underdamped
    meas = measured_modes(damped_roots(K, m, alpha * np.diag(m) + beta * K))
    assert np.all(meas.kind == "underdamped")
    ds = analyze(ModeSet.from_omega(meas.omega), n_boot=0).datasets["0"]
    assert ds.rayleigh.alpha == pytest.approx(alpha, rel=1e-6)
    assert ds.rayleigh.beta == pytest.approx(beta, rel=1e-6)
    assert not ds.proportional.consistent
    assert ds.proportional.reason
    # |ω| = ω0 holds exactly under classical damping
    np.testing.assert_allclose(np.sort(ds.omega0()), truth.omega0, rtol=1e-8)


def test_nonproportional_deviation_with_fixed_xi_converges_as_eps_squared():
    rng = np.random.default_rng(5)
    n = 60
    m = random_masses(rng, n)
    K = spring_network(rng, n)
    D = psd_perturbation(rng, n)
    truth = undamped_truth(K, m)
    d_nn = np.einsum("in,ij,jn->n", truth.e, D, truth.e)  # ẽᵀ M^-1/2 D M^-1/2 ẽ / ẽᵀẽ
    xi = 0.5 * 2.0 / truth.omega0.max()
    rms = []
    for eps in (1e-2, 5e-3):
        omega = measured_modes(damped_roots(K, m, xi * (K + eps * D))).omega
        res = analyze(ModeSet.from_omega(omega), xi=xi, xi_err=0.0)
        ds = res.datasets["0"]
        assert ds.xi.estimator == "fixed" and ds.xi.value == xi
        assert set(ds.xi_estimators) == {"fixed"}
        t = res.table.sort_values("omega0")
        np.testing.assert_allclose(t.omega0, truth.omega0, rtol=1e-5)  # matched mode by mode
        err = t.dB_nn.to_numpy() - eps * d_nn
        assert np.sqrt(np.mean(err**2)) < 1e-3 * np.sqrt(np.mean((eps * d_nn) ** 2))
        rms.append(np.sqrt(np.mean(err**2)))
    assert 3.5 < rms[0] / rms[1] < 4.5


def test_several_datasets_common_bins_collapse_and_json(net):
    truth = net["truth"]
    omegas, labels = [], []
    for f in FACTORS:
        xi, omega, _ = net["spectra"][f]
        omegas.append(omega)
        labels += [f"xi={f:g}"] * omega.size
    modes = ModeSet.from_omega(np.concatenate(omegas), dataset=np.array(labels), source="x.csv")
    res = analyze(modes, n_boot=20, bins=12, log_bins=True, norm="area")
    assert list(res.datasets) == [f"xi={f:g}" for f in FACTORS]
    for f, (name, ds) in zip(FACTORS, res.datasets.items(), strict=True):
        assert ds.xi.value == pytest.approx(net["spectra"][f][0], rel=1e-8)
        np.testing.assert_allclose(np.sort(ds.omega0()), truth.omega0, rtol=1e-8)
        assert len(ds.table) == net["spectra"][f][1].size
        assert (ds.table.dataset == name).all()
        d = ds.dos[ds.dos.part == "total"]
        np.testing.assert_allclose(((d.omega0_hi - d.omega0_lo) * d.density).sum(), 1.0)
    edges = [tuple(res.dos[(res.dos.dataset == k) & (res.dos.part == "total")].omega0_lo)
             for k in res.datasets]
    assert len(set(edges)) == 1  # common bins
    # B = K: every dataset has the same ω0 up to rounding, so KS ≤ 1/n
    assert res.collapse["ks"] <= 1.0 / truth.omega0.size + 1e-12
    assert res.collapse["ks"] == 0.0  # ω0 compared at a relative tolerance of 1e-9
    assert len(res.collapse["pairs"]) == 6
    # one row per input row, in input order
    np.testing.assert_array_equal(res.table["re"], modes.omega.real)
    np.testing.assert_array_equal(res.table["row"], modes.row)
    text = json.dumps(res.to_dict(), allow_nan=False)
    back = json.loads(text)
    assert [d["name"] for d in back["datasets"]] == list(res.datasets)
    d0 = back["datasets"][0]
    for key in ("name", "n_modes", "counts", "xi", "xi_estimators", "rayleigh",
                "proportional_damping", "free_circle"):
        assert key in d0
    assert d0["xi"]["unit"] == "s" and d0["n_counted"]["total"] == truth.omega0.size


def proportional_modes(rng, n_under, n_over, xi):
    """Eq. 9 roots: underdamped modes below 2/ξ and overdamped pairs above (Eq. 24)."""
    w_u = rng.uniform(0.05, 0.9, n_under) * 2 / xi
    u = xi * w_u / 2
    under = w_u * np.sqrt(1 - u**2) - 0.5j * xi * w_u**2
    w_o = rng.uniform(1.2, 5.0, n_over) * 2 / xi
    u = xi * w_o / 2
    plus = -1j * (xi * w_o**2 / 2 - w_o * np.sqrt(u**2 - 1))
    minus = -1j * (xi * w_o**2 / 2 + w_o * np.sqrt(u**2 - 1))
    return under, w_u, np.concatenate([plus, minus]), w_o


def test_partners_folding_zero_modes_and_branches():
    rng = np.random.default_rng(3)
    xi = 0.01
    under, w_u, over, w_o = proportional_modes(rng, 30, 5, xi)
    mirrors = -np.conj(under[:4])  # 3rd-quadrant twins of listed modes
    lone = -np.conj(under[4])  # a 3rd-quadrant entry whose twin is not listed
    omega = np.concatenate([under[:4], under[5:], over, mirrors, [lone, 0.0 + 0.0j, 1e-12 - 0j]])
    partner = np.full(omega.size, -1)
    partner[under.size - 1 + over.size:under.size - 1 + over.size + 4] = np.arange(4)
    modes = ModeSet.from_omega(omega, partner=partner)
    res = analyze(modes, n_boot=0)
    t = res.table
    ds = res.datasets["0"]
    assert ds.n_partners == 4
    assert ds.counts == {"underdamped": 30, "overdamped": 10, "zero": 2}
    assert t["mode_flags"][partner >= 0].str.contains("partner").all()
    assert t.omega0[partner >= 0].isna().all()
    lone_row = t.iloc[-3]
    assert "folded" in lone_row["mode_flags"]
    assert lone_row.omega0 == pytest.approx(w_u[4], rel=1e-12)
    assert t.iloc[-2:]["class"].tolist() == ["zero", "zero"]
    assert t.iloc[-2:].omega0.isna().all()
    assert t.iloc[-2:]["mode_flags"].str.contains("zero").all()
    np.testing.assert_allclose(np.sort(ds.omega0()), np.sort(np.concatenate([w_u, w_o])),
                               rtol=1e-10)
    assert res.dos[res.dos.part == "total"]["count"].sum() == 35  # no zero mode, no partner
    assert ds.xi.value == pytest.approx(xi, rel=1e-10)
    # the mirrors change nothing
    ref = analyze(ModeSet.from_omega(np.concatenate([under, over])), n_boot=0).datasets["0"]
    assert ref.xi.value == pytest.approx(ds.xi.value, rel=1e-12)
    np.testing.assert_allclose(np.sort(ref.omega0()), np.sort(ds.omega0()), rtol=1e-12)


def test_too_few_underdamped_modes_raise_input_error_naming_file_and_dataset():
    rng = np.random.default_rng(4)
    under, _, over, _ = proportional_modes(rng, 1, 1, 0.01)
    good, _, _, _ = proportional_modes(rng, 10, 0, 0.01)
    omega = np.concatenate([good, under, over])
    labels = np.array(["ok"] * 10 + ["sparse"] * 3)
    with pytest.raises(InputError) as info:
        analyze(ModeSet.from_omega(omega, dataset=labels, source="spectra.csv"), n_boot=0)
    msg = str(info.value)
    assert "spectra.csv" in msg and "'sparse'" in msg and info.value.file == "spectra.csv"
    # with ξ given, no fit is needed
    res = analyze(ModeSet.from_omega(omega, dataset=labels), xi=0.01, n_boot=0)
    assert res.datasets["sparse"].xi.estimator == "fixed"
    with pytest.raises(ValueError, match="estimator"):
        analyze(ModeSet.from_omega(good), estimator="mean")
    with pytest.raises(ValueError, match="xi"):
        analyze(ModeSet.from_omega(good), xi=-1.0)


def test_overdamped_roots_alone_give_xi_when_too_few_modes_are_underdamped():
    # 1 underdamped mode (no circle fit) and 3 overdamped pairs: B = K, so the sum of
    # the axis roots gives ξ exactly (trace identity) and Eq. 25 every ω0
    rng = np.random.default_rng(4)
    under, w_u, over, w_o = proportional_modes(rng, 1, 3, 0.01)
    ds = analyze(ModeSet.from_omega(np.concatenate([under, over])), n_boot=0).datasets["0"]
    assert (ds.xi.estimator, ds.xi_dos.estimator) == ("whole", "overdamped")
    assert ds.xi.value == pytest.approx(0.01, rel=1e-10)
    assert ds.xi_dos.value == pytest.approx(0.01, rel=1e-10)
    np.testing.assert_allclose(np.sort(ds.omega0()), np.sort(np.concatenate([w_u, w_o])),
                               rtol=1e-9)
    assert "xi_circle" in ds.summary["diagnostics_skipped"]


def test_scaling_all_frequencies_scales_xi_inversely():
    rng = np.random.default_rng(6)
    under, _, over, _ = proportional_modes(rng, 40, 6, 2e-3)
    noisy = under + (rng.standard_normal(40) + 1j * rng.standard_normal(40)) * 1e-3 * np.abs(under)
    omega = np.concatenate([noisy, over])
    base = analyze(ModeSet.from_omega(omega), n_boot=30, seed=3)
    for c in (1e-3, 7.0, 2.0e4):
        sc = analyze(ModeSet.from_omega(omega * c), n_boot=30, seed=3)
        for name, est in base.datasets["0"].xi_estimators.items():
            assert sc.datasets["0"].xi_estimators[name].value == pytest.approx(
                est.value / c, rel=1e-9), name
        np.testing.assert_allclose(sc.table.omega0, base.table.omega0 * c, rtol=1e-9)
        # ΔB̃ ∝ Δθ is small here (noise 1e-3): ξ's 1e-9 fit tolerance gives ~1e-6 in ΔB̃
        np.testing.assert_allclose(sc.table.dB_nn, base.table.dB_nn * c**2, rtol=1e-5)
        assert (sc.table.branch == base.table.branch).all()


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n_under=st.integers(5, 25), n_over=st.integers(0, 4))
def test_permuting_rows_changes_nothing(seed, n_under, n_over):
    rng = np.random.default_rng(seed)
    under, _, over, _ = proportional_modes(rng, n_under, n_over, 1.0)
    noisy = under * (1 + 1e-3 * rng.standard_normal(n_under))
    omega = np.concatenate([noisy, over])
    sig = np.abs(omega) * 1e-3
    modes = ModeSet.from_omega(omega, sigma_re=sig, sigma_im=sig)
    perm = rng.permutation(omega.size)
    a = analyze(modes, n_boot=0)
    b = analyze(modes.take(perm), n_boot=0)
    for name in ("wls", "robust"):
        assert b.datasets["0"].xi_estimators[name].value == pytest.approx(
            a.datasets["0"].xi_estimators[name].value, rel=1e-9)
    ta = a.table.iloc[perm].reset_index(drop=True)
    tb = b.table
    assert (ta["row"] == tb["row"]).all() and (ta["mode_flags"] == tb["mode_flags"]).all()
    for col in ("omega0", "omega0_err", "dB_nn", "dB_nn_err"):
        np.testing.assert_allclose(tb[col], ta[col], rtol=1e-8, equal_nan=True)
    np.testing.assert_array_equal(a.dos["count"], b.dos["count"])


@pytest.fixture(scope="module")
def nonprop_spectrum():
    """B = K + εD network: underdamped modes (with ΔB̃ ≠ 0) and overdamped roots."""
    rng = np.random.default_rng(12)
    n = 50
    m = random_masses(rng, n)
    K = gram_stiffness(rng, n, shift=0.2)
    D = psd_perturbation(rng, n, scale=0.05)
    truth = undamped_truth(K, m)
    xi = 1.3 * 2.0 / truth.omega0.max()
    assert critical_margin(truth.omega0, xi) > 1e-2
    meas = measured_modes(damped_roots(K, m, xi * (K + D)))
    return meas.omega, meas.kind


def _frames(omega):
    """The same modes written in every input form and unit the reader knows."""
    import pandas as pd

    two_pi = 2 * np.pi
    yield "re/im rad/s", pd.DataFrame({"re": omega.real, "im": omega.imag}), {}
    f = omega / (two_pi * 1e3)
    yield "re/im kHz cyclic", pd.DataFrame({"re": f.real, "im": f.imag}), dict(
        unit="kHz", quantity="f")
    z = np.conj(omega / two_pi)
    yield "exp(+iwt) Hz", pd.DataFrame({"re": z.real, "im": z.imag}), dict(
        unit="Hz", quantity="f", convention="exp(+iwt)")
    s = -1j * omega / 1e6
    yield "laplace MHz angular", pd.DataFrame({"s_re": s.real, "s_im": s.imag}), dict(
        unit="MHz", quantity="omega")
    yield "complex strings", pd.DataFrame({"omega": [repr(complex(w)) for w in omega]}), {}


def test_same_modes_in_every_convention_and_unit_give_the_same_analysis(nonprop_spectrum,
                                                                         tmp_path):
    import pandas as pd

    from invert.io import modes_from_frame, read_modes, write_modes_csv

    omega, kind = nonprop_spectrum
    ref = analyze(ModeSet.from_omega(omega), n_boot=0)
    ref_t = ref.table

    def same(res, ref_res, label):
        a, b = res.datasets[next(iter(res.datasets))], ref_res.datasets["0"]
        for name in ("wls", "robust"):
            assert a.xi_estimators[name].value == pytest.approx(
                b.xi_estimators[name].value, rel=1e-9), (label, name)
        ta, tb = res.table, ref_res.table
        np.testing.assert_allclose(ta["re"], tb["re"], rtol=1e-12, atol=1e-12 * np.abs(omega).max())
        for col in ("omega0", "dB_nn", "dB_nn_lo", "dB_nn_hi"):
            np.testing.assert_allclose(ta[col], tb[col], rtol=1e-7, equal_nan=True,
                                       err_msg=f"{label}: {col}")
        assert (ta["branch"] == tb["branch"]).all() and (ta["class"] == tb["class"]).all()

    assert np.isfinite(ref_t["dB_nn"]).sum() > 10 and (ref_t["branch"] == "-").sum() > 2
    for label, df, kw in _frames(omega):
        same(analyze(modes_from_frame(df, **kw), n_boot=0), ref, label)

    # natural frequency with ζ or Q: underdamped modes only (one row cannot say which
    # overdamped root was measured), compared with the analysis of the same subset
    under = omega[kind == "underdamped"]
    sub_ref = analyze(ModeSet.from_omega(under), n_boot=0)
    wn = np.abs(under)
    zeta = -under.imag / wn
    same(analyze(modes_from_frame(pd.DataFrame({"f_n": wn / (2e3 * np.pi), "zeta": zeta}),
                                  unit="kHz", quantity="f"), n_boot=0), sub_ref, "f_n zeta")
    same(analyze(modes_from_frame(pd.DataFrame({"f_n": wn / (2 * np.pi), "Q": 0.5 / zeta}),
                                  unit="Hz", quantity="f"), n_boot=0), sub_ref, "f_n Q")

    # through a file with a header, as a user brings it
    path = write_modes_csv(tmp_path / "modes.csv", omega, unit="kHz", quantity="f")
    res = analyze(read_modes(path), n_boot=0)
    same(res, ref, "file kHz")
    assert str(path) in res.datasets[next(iter(res.datasets))].modes.source


def test_free_network_zero_mode_is_reported_never_counted():
    rng = np.random.default_rng(21)
    n = 40
    m = random_masses(rng, n)
    K = spring_network(rng, n, p=0.6, ground=0.0)  # free: one rigid (zero) mode
    truth = undamped_truth(K, m)
    assert truth.omega0[0] < 1e-6 * truth.omega0[-1] < truth.omega0[1]
    xi = 0.4 * 2.0 / truth.omega0.max()
    meas = measured_modes(damped_roots(K, m, xi * K), n_zero=1, zero_atol=1e-6)
    res = analyze(ModeSet.from_omega(meas.omega), n_boot=0)
    t = res.table
    np.testing.assert_array_equal(t["class"].to_numpy(), meas.kind)
    zero = t["class"] == "zero"
    assert zero.sum() == 1 and t.loc[zero, "omega0"].isna().all()
    assert t.loc[zero, "mode_flags"].str.contains("zero").all()
    np.testing.assert_allclose(np.sort(t.omega0.dropna()), truth.omega0[1:], rtol=1e-8)
    assert res.dos[res.dos.part == "total"]["count"].sum() == n - 1
    assert res.dos.attrs["edges"][0] >= truth.omega0[1] * (1 - 1e-12)
    assert res.datasets["0"].xi.value == pytest.approx(xi, rel=1e-8)


def test_too_few_modes_for_any_diagnostic_say_not_tested():
    rng = np.random.default_rng(8)
    under, w_u, over, _ = proportional_modes(rng, 2, 1, 0.01)  # ξ needs 2, Rayleigh 3
    res = analyze(ModeSet.from_omega(np.concatenate([under, over])), n_boot=0)
    ds = res.datasets["0"]
    assert ds.xi.value == pytest.approx(0.01, rel=1e-10)
    assert ds.rayleigh is None and ds.free_circle is None and ds.trend is None
    pd_ = ds.to_dict()["proportional_damping"]
    assert pd_["tested"] is False and pd_["consistent"] is True
    assert "could not be tested" in pd_["reason"] and "at least 3" in pd_["reason"]
    np.testing.assert_allclose(np.sort(ds.omega0("underdamped")), np.sort(w_u), rtol=1e-10)


@pytest.mark.parametrize("missing", ["none", "some_both", "re_only", "all"])
def test_no_sigma_flag_marks_exactly_the_modes_without_any_sigma(missing):
    """``no_sigma`` flags a row iff neither σ(Re ω) nor σ(Im ω) is given for it."""
    rng = np.random.default_rng(31)
    n, xi = 300, 1e-3
    w0 = rng.uniform(0.05, 0.9, n) * 2 / xi
    om = -0.5j * xi * w0**2 + w0 * np.sqrt(1 - (0.5 * xi * w0) ** 2)
    s = 1e-4 * np.abs(om)
    om = om + s * (rng.standard_normal(n) + 1j * rng.standard_normal(n))
    om = om.real + 1j * np.minimum(om.imag, 0.0)
    sre, sim = s.copy(), s.copy()
    pick = rng.random(n) < 0.2
    if missing == "some_both":
        sre[pick] = np.nan
        sim[pick] = np.nan
    elif missing == "re_only":       # σ(Im ω) still given: not "no sigma"
        sre[pick] = np.nan
    elif missing == "all":
        sre[:] = np.nan
        sim[:] = np.nan
    want = np.isnan(sre) & np.isnan(sim)
    flags = analyze(ModeSet.from_omega(om, sre, sim), n_boot=0).table["mode_flags"]
    got = np.array(["no_sigma" in f.split(";") for f in flags])
    np.testing.assert_array_equal(got, want)
