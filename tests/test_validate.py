"""Tests of ``granular-dos validate`` (simulate → CSV → invert → compare with the truth).

The truth the checks use is built here, independently of the simulator's
``simulate.matrices``, ``simulate.spectrum`` and ``simulate.truth``: K (Eq. 21)
and B (Eq. 22) are assembled in this file from the packing's contact list, the
undamped modes come from ``numpy.linalg.eigh`` of M^{-1/2} K M^{-1/2}, the
true ΔB̃_nn from Eq. 15 on those vectors, and ξ from the numbers given on the
command line. What the run reads back and inverts is read here from its output
files (``inversion/modes.csv``).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from simulate import validate

TWO_PI_XI_PROP = (0.0008, 0.08, 0.8)       # ms; the last has overdamped modes
TWO_PI_XI_EQ22 = (0.0008, 0.008, 0.08)


# --------------------------------------------------------------------------- independent truth


def assemble(npz: dict, coeff: np.ndarray, n: int) -> np.ndarray:
    """Dense Σ_c coeff_c n̂n̂ (pairs: +ii, +jj, −ij, −ji; walls: +ii), 3N × 3N."""
    A = np.zeros((3 * n, 3 * n))
    for i, j, nv, c in zip(npz["contact_i"], npz["contact_j"], npz["contact_normal"], coeff,
                           strict=True):
        blk = c * np.outer(nv, nv)
        si = slice(3 * i, 3 * i + 3)
        A[si, si] += blk
        if j >= 0:
            sj = slice(3 * j, 3 * j + 3)
            A[sj, sj] += blk
            A[si, sj] -= blk
            A[sj, si] -= blk
    return A


class Truth:
    """Undamped modes and ΔB̃_nn of a packing, from its contact list (Eqs. 15, 21, 22)."""

    def __init__(self, packing_dir: Path, damping: str):
        with np.load(packing_dir / "packing.npz") as z:
            npz = {k: z[k] for k in z.files}
        n = npz["masses"].size
        k = npz["contact_stiffness"]
        K = assemble(npz, k, n)
        b = k if damping == "proportional" else np.full(k.size, k[k > 0].mean())
        B = assemble(npz, b, n)
        s = 1.0 / np.sqrt(np.repeat(npz["masses"], 3))
        Kt, Bt = s[:, None] * K * s[None, :], s[:, None] * B * s[None, :]
        w2, v = np.linalg.eigh(Kt)
        nz = w2 > 1e-10 * np.abs(Kt).sum(axis=1).max()
        self.omega0 = np.sqrt(w2[nz])
        vecs = v[:, nz]
        self.B_nn = np.einsum("ij,ij->j", vecs, Bt @ vecs)
        self.dB_nn = self.B_nn - w2[nz]


def xi_s(two_pi_xi_ms: float) -> float:
    return two_pi_xi_ms * 1e-3 / (2 * np.pi)


def nearest(omega0: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Index into the sorted ``omega0`` of the nearest true mode to each value."""
    idx = np.clip(np.searchsorted(omega0, values), 1, omega0.size - 1)
    left = np.abs(values - omega0[idx - 1]) < np.abs(values - omega0[idx])
    return idx - left


def read_modes_table(out: Path) -> pd.DataFrame:
    return pd.read_csv(out / "inversion" / "modes.csv", keep_default_na=False,
                       na_values=[""])


# --------------------------------------------------------------------------- fixtures


@pytest.fixture(scope="module")
def packing_dir(tmp_path_factory) -> Path:
    """A small settled packing: 36 glass spheres in a 3 × 3 diameter box, several layers."""
    from simulate.container import Container
    from simulate.packing_params import PackingParams
    from simulate.settle import settle

    folder = tmp_path_factory.mktemp("packing")
    params = PackingParams(n_spheres=36, radius=1e-3, container=Container(0.006, 0.006),
                           seed=3)
    settle(params, progress=False).write_files(folder)
    return folder


@pytest.fixture(scope="module")
def proportional_run(packing_dir, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("runs") / "prop"
    rc = validate.main([str(packing_dir), "--damping", "proportional", "--xi",
                        *map(str, TWO_PI_XI_PROP), "--xi-form", "2pi-ms", "--n-boot", "0",
                        "--no-figures", "--quiet", "--out", str(out)])
    assert rc == 0
    return out


@pytest.fixture(scope="module")
def eq22_run(packing_dir, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("runs") / "eq22"
    rc = validate.main([str(packing_dir), "--xi", *map(str, TWO_PI_XI_EQ22), "--n-boot", "0",
                        "--trajectories", "1", "--quiet", "--out", str(out)])
    assert rc == 0
    return out


# --------------------------------------------------------------------------- proportional


def test_proportional_recovers_xi_omega0_and_zero_deviation(proportional_run, packing_dir):
    truth = Truth(packing_dir, "proportional")
    doc = json.loads((proportional_run / "validation.json").read_text())
    table = read_modes_table(proportional_run)
    assert [d["name"] for d in doc["datasets"]] == ["xi0", "xi1", "xi2"]
    for d, tp in zip(doc["datasets"], TWO_PI_XI_PROP, strict=True):
        xi_true = xi_s(tp)
        assert d["xi"]["recovered"] == pytest.approx(xi_true, rel=1e-8)
        sub = table[table["dataset"] == d["name"]]
        w0 = np.sort(sub["omega0"].dropna().to_numpy())
        # each undamped mode counted exactly once, under- and overdamped alike
        assert w0.size == truth.omega0.size
        np.testing.assert_allclose(w0, truth.omega0, rtol=1e-8)
        db = sub["dB_nn"].dropna().to_numpy()
        w = np.abs(sub["re"] + 1j * sub["im"]).to_numpy()[sub["dB_nn"].notna().to_numpy()]
        assert db.size > 0
        assert np.max(np.abs(db) / w ** 2) < 1e-8
        # the run's own summary says the same
        assert d["counts"]["counted"] == truth.omega0.size
        assert d["counts"]["modes_counted_twice"] == 0
        for part in ("underdamped", "overdamped"):
            m = d["omega0"][part]["matched"]
            if m["n"]:
                assert m["max_abs"] < 1e-8
        assert d["dB_nn"]["max_abs_err_rel"] < 1e-8
        # equal up to rounding: the KS distance is at most a tie's worth of steps
        assert d["dos"]["ks_total_vs_truth"] <= 2.0 / truth.omega0.size + 1e-12
    # the most damped level really exercises Eq. 25
    last = doc["datasets"][-1]["counts"]
    assert last["overdamped_minus"] > 0 and last["overdamped_plus"] == last["overdamped_minus"]


def test_proportional_csvs_are_what_a_user_reads(proportional_run):
    from invert.io import read_modes

    doc = json.loads((proportional_run / "validation.json").read_text())
    for inp in doc["setup"]["inputs"]:
        path = proportional_run / inp["file"]
        assert path.read_text().startswith("# unit: kHz\n# quantity: f\n")
        ms = read_modes(path)
        assert ms.unit == "kHz" and ms.quantity == "f" and len(ms) == inp["n_rows"]
        assert np.all(ms.omega.imag < 0)


# --------------------------------------------------------------------------- Eq. 22


def test_eq22_underdamped_omega0_second_order(eq22_run, packing_dir):
    """Eq. 18: |ω_n| = ω_n0 up to O(ΔB²); at small ξ the error grows as ξ² (ΔB enters as ξΔB)."""
    truth = Truth(packing_dir, "eq22")
    table = read_modes_table(eq22_run)
    sub = table[table["dataset"] == "xi0"]
    assert (sub["class"] == "underdamped").all()
    w0 = np.sort(sub["omega0"].to_numpy())
    assert w0.size == truth.omega0.size
    med = [np.median(np.abs(w0 - truth.omega0) / truth.omega0)]
    assert med[0] < 1e-3
    # at the next level a few weakly stiff, strongly damped modes are overdamped already:
    # compare the underdamped ones with their nearest true mode
    sub = table[(table["dataset"] == "xi1") & (table["class"] == "underdamped")]
    w = sub["omega0"].to_numpy()
    assert w.size > 0.8 * truth.omega0.size
    k = nearest(truth.omega0, w)
    med.append(np.median(np.abs(w - truth.omega0[k]) / truth.omega0[k]))
    # a factor 10 in ξ gives a factor ~100 in the error of Eq. 18 (found: ~1e2)
    assert 30 < med[1] / med[0] < 300
    doc = json.loads((eq22_run / "validation.json").read_text())
    rep = doc["datasets"][0]["omega0"]["underdamped"]["sorted_within_class"]["median_abs"]
    assert rep == pytest.approx(med[0], rel=1e-6)


def test_eq22_xi_is_the_first_order_effective_one(eq22_run, packing_dir):
    """With Eq. 22 the circle's ξ is ξ B̃_nn/ω0² on average (Eq. 6), not the simulated ξ."""
    from invert import circle

    truth = Truth(packing_dir, "eq22")
    doc = json.loads((eq22_run / "validation.json").read_text())
    d = doc["datasets"][0]
    xi = xi_s(TWO_PI_XI_EQ22[0])
    # first-order roots of the independent truth, fitted with the estimator the run used
    fit = circle.fit_xi_robust if d["xi"]["estimator"] == "robust" else circle.fit_xi_wls
    expected = fit(truth.omega0 - 0.5j * xi * truth.B_nn).value
    assert d["xi"]["recovered"] == pytest.approx(expected, rel=1e-3)
    assert abs(d["xi"]["recovered"] / xi - 1) > 0.01        # Eq. 22 is not proportional
    assert d["xi"]["first_order_effective"] == pytest.approx(expected, rel=1e-6)


def test_eq22_deduced_deviation_correlates_with_truth(eq22_run, packing_dir):
    truth = Truth(packing_dir, "eq22")
    table = read_modes_table(eq22_run)
    doc = json.loads((eq22_run / "validation.json").read_text())
    sub = table[(table["dataset"] == "xi0") & table["dB_nn"].notna()]
    k = nearest(truth.omega0, sub["omega0"].to_numpy())
    assert np.unique(k).size == k.size
    db = sub["dB_nn"].to_numpy()
    r = np.corrcoef(db, truth.dB_nn[k])[0, 1]
    assert r > 0.9
    # only ξB is observable: against the truth referred to the recovered ξ it is exact
    # to first order in ξ
    c = xi_s(TWO_PI_XI_EQ22[0]) / doc["datasets"][0]["xi"]["recovered"]
    ref = c * truth.B_nn[k] - truth.omega0[k] ** 2
    assert np.corrcoef(db, ref)[0, 1] > 0.999
    assert np.median(np.abs(db - ref) / truth.omega0[k] ** 2) < 1e-2
    rep = doc["datasets"][0]["dB_nn"]
    assert rep["pearson"] == pytest.approx(r, abs=1e-6)
    assert rep["n"] == db.size


def test_eq22_outputs(eq22_run):
    doc = json.loads((eq22_run / "validation.json").read_text())
    assert doc["schema"] == validate.SCHEMA
    from simulate.figures_validate import FIGURE_FILES

    assert doc["files"]["figures"] == list(FIGURE_FILES)
    for name in FIGURE_FILES:
        data = (eq22_run / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000, name
    md = (eq22_run / "validation.md").read_text()
    assert "| 2πξ (ms) | recovered (ms)" in md and "fig6_deviation.png" in md
    rows = pd.read_csv(eq22_run / "comparison.csv")
    assert len(rows) == sum(d["counts"]["listed"] for d in doc["datasets"])
    assert doc["trajectories"]["modes"] and math.isfinite(doc["trajectories"]["xi_nc"][0])
    # the zero modes were left out of the CSVs and nothing read back is a zero mode
    assert all(d["counts"]["zero"] == 0 for d in doc["datasets"])
    # no temporary folder left beside the output
    assert [p.name for p in eq22_run.parent.iterdir() if p.name.startswith(".")] == []


# --------------------------------------------------------------------------- pure functions


def test_error_and_deviation_stats():
    e = validate.error_stats(np.array([1e-3, -2e-3, np.nan, 4e-3]))
    assert e["n"] == 3 and e["median_abs"] == pytest.approx(2e-3) and e["max_abs"] == 4e-3
    assert validate.error_stats(np.array([]))["median_abs"] is None
    r = validate.sorted_relative_errors([3.0, 1.0, 2.2], [2.0, 3.0, 1.0])
    np.testing.assert_allclose(r, [0.0, 0.1, 0.0])
    with pytest.raises(ValueError, match="equal sizes"):
        validate.sorted_relative_errors([1.0], [1.0, 2.0])
    w0 = np.array([1.0, 2.0, 3.0, 4.0])
    t = np.array([0.1, -0.2, 0.5, 1.0])
    s = validate.deviation_stats(2 * t, t, w0)
    assert s["pearson"] == pytest.approx(1.0) and s["slope"] == pytest.approx(2.0)
    assert s["median_abs_err_rel"] == pytest.approx(np.median(np.abs(t) / w0 ** 2))
    z = validate.deviation_stats(np.zeros(4), np.zeros(4), w0)
    assert z["pearson"] is None and z["max_abs_err_rel"] == 0.0


def test_first_order_xi_proportional_is_exact():
    w0 = np.linspace(1e3, 5e4, 40)
    xi = 1e-7
    same, med = validate.first_order_xi(w0, w0 ** 2, xi, "robust")
    assert same == pytest.approx(xi, rel=1e-6) and med == pytest.approx(xi, rel=1e-12)
    assert validate.first_order_xi(w0[:1], w0[:1] ** 2, xi, "wls") == (None, None)


# --------------------------------------------------------------------------- bad input


@pytest.mark.parametrize("args, words", [
    (["--xi", "-1"], "--xi"),
    (["--spheres", "1"], "--spheres"),
    (["--xi", "0.1", "0.1"], "distinct"),
    (["--estimator", "bootstrap", "--n-boot", "0"], "--n-boot"),
])
def test_bad_parameters_exit_2(tmp_path, capsys, args, words):
    rc = validate.main([*args, "--out", str(tmp_path / "o"), "--quiet"])
    err = capsys.readouterr().err
    assert rc == 2
    assert err.startswith("granular-dos validate: error:") and words in err
    assert err.count("\n") == 1
    assert not (tmp_path / "o").exists()


def test_bad_packing_dir_and_existing_out(tmp_path, capsys):
    rc = validate.main([str(tmp_path / "nope"), "--out", str(tmp_path / "o"), "--quiet"])
    err = capsys.readouterr().err
    assert rc == 2 and "PACKING_DIR" in err and "packing.npz" in err
    (tmp_path / "o").mkdir()
    rc = validate.main(["--out", str(tmp_path / "o"), "--quiet"])
    err = capsys.readouterr().err
    assert rc == 2 and "--force" in err and err.count("\n") == 1


# --------------------------------------------------------------------------- paper's setup


@pytest.mark.slow
def test_full_paper_setup(tmp_path):
    """The paper's run: 314 spheres, six levels 2πξ = 0.0008 ... 1.6 ms, Eq. 22 damping."""
    out = tmp_path / "v314"
    assert validate.main(["--spheres", "314", "--seed", "1", "--quiet", "--out", str(out)]) == 0
    doc = json.loads((out / "validation.json").read_text())
    assert doc["setup"]["xi_given"] == list(validate.PAPER_TWO_PI_XI_MS)
    n = doc["truth"]["n_modes"]
    assert n + doc["truth"]["zero_modes"]["count"] == 3 * 314
    d0 = doc["datasets"][0]
    assert d0["counts"]["counted"] == n and d0["counts"]["underdamped"] == n
    assert d0["omega0"]["underdamped"]["sorted_within_class"]["median_abs"] < 1e-3
    assert d0["xi"]["rel_err_vs_first_order"] is not None
    assert abs(d0["xi"]["rel_err_vs_first_order"]) < 1e-2
    assert d0["dB_nn"]["at_recovered_xi"]["pearson"] > 0.99
    assert doc["datasets"][-1]["counts"]["overdamped_minus"] > 0
