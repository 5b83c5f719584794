"""``simulate spectrum --method kpm|arnoldi`` (simulate.spectrum.large), run in-process.

Truth: exact eigenvalues of K̃ (dense eigh) for the KPM cumulative, the dense
roots of Eq. 23 for the band's frequencies.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from invert.io import read_modes
from simulate.cli.spectrum import main
from simulate.model.container import Container
from simulate.packing.params import PackingParams
from simulate.packing.result import Packing
from simulate.packing.settle import settle
from simulate.spectrum.large import AUTO_DENSE_MAX_SPHERES, choose_method
from simulate.spectrum.matrices import damping_matrix, stiffness_matrix
from simulate.spectrum.ordering import have_metis
from simulate.spectrum.solvers import DampedSolver, undamped

PAPER = Path(__file__).resolve().parents[1] / "sample_data" / "paper"


@pytest.fixture(scope="module")
def small_dir(tmp_path_factory):
    pk = settle(PackingParams(n_spheres=10, radius=1e-3, container=Container(0.005, 0.005),
                              seed=1), progress=False)
    return pk.save(tmp_path_factory.mktemp("pk") / "packing")


def test_kpm_files_and_cumulative_against_eigh(tmp_path):
    out = tmp_path / "kpm"
    assert main([str(PAPER), "--method", "kpm", "--moments", "256", "--vectors", "16",
                 "--out", str(out), "--no-progress"]) == 0
    names = {p.name for p in out.iterdir()}
    assert {"K.npz", "B.npz", "dos_undamped.csv", "truth.json", "fig_dos.png"} <= names
    assert "truth.csv" not in names
    assert not [n for n in names if n.startswith(".") and n != ".granular-dos"]  # marker only
    doc = json.loads((out / "truth.json").read_text())
    assert doc["method"] == "kpm" and doc["per_mode_truth"] is None
    assert "eigenvector" in doc["per_mode_truth_reason"]
    pk = Packing.load(PAPER)
    u = undamped(stiffness_matrix(pk.contacts, pk.n), pk.masses,
                 B=damping_matrix(pk.contacts, pk.n))
    assert doc["zero_modes"]["count"] == u.zero_modes.count
    w = np.sort(u.omega0[u.nonzero])
    tab = pd.read_csv(out / "dos_undamped.csv")
    est = np.interp(w, tab["omega0"], tab["cumulative"])
    ks = np.max(np.abs(est - np.arange(1, w.size + 1)))
    assert ks <= doc["undamped_dos"]["stated_bound_modes"]
    assert doc["undamped_dos"]["n_moments"] == 256 and doc["undamped_dos"]["n_vectors"] == 16


@pytest.mark.parametrize("lu_ordering", ["auto", "mmd"])
def test_arnoldi_band_equals_dense_roots(small_dir, tmp_path, lu_ordering):
    pk = Packing.load(small_dir)
    K, B = stiffness_matrix(pk.contacts, pk.n), damping_matrix(pk.contacts, pk.n)
    w0 = undamped(K, pk.masses).omega0
    lo, hi = (float(q) for q in np.quantile(w0[w0 > 0], [0.2, 0.7]))
    xi = float(0.3 / w0.max())
    out = tmp_path / "arn"
    assert main([str(small_dir), "--method", "arnoldi", "--xi", repr(xi), "--xi-unit", "s",
                 "--band", repr(lo), repr(hi), "--window-roots", "10", "--windows", "2",
                 "--lu-ordering", lu_ordering,
                 "--out", str(out), "--no-progress", "--no-figures"]) == 0
    doc = json.loads((out / "truth.json").read_text())
    assert doc["xi"][0]["band"]["covered"]
    ran = "nd" if lu_ordering == "auto" and have_metis() else "mmd"
    assert doc["xi"][0]["band"]["lu_ordering"] == ran
    assert doc["arguments"]["lu_ordering"] == lu_ordering
    got = read_modes(out / "frequencies_xi0.csv").omega
    spec = DampedSolver.from_matrices(K, B, pk.masses).solve(xi)
    ref = spec.omega[spec.measured()]
    ref = ref[(np.abs(ref) >= lo) & (np.abs(ref) <= hi)]
    assert got.size == ref.size > 0
    d = np.abs(got[:, None] - ref[None, :]) / np.abs(ref)[None, :]
    assert d.min(axis=1).max() < 1e-8 and d.min(axis=0).max() < 1e-8


@pytest.mark.parametrize("argv, msg", [
    (["--method", "kpm", "--xi", "1e-6"], "undamped DOS only"),
    (["--method", "kpm", "--xi-nc-modes", "all"], "per-mode truth"),
    (["--method", "arnoldi", "--xi", "1e-6"], "--band"),
    (["--method", "dense"], "--xi"),
    (["--method", "kpm", "--moments", "7"], "--moments"),
    (["--method", "arnoldi", "--xi", "1e-6", "--band", "5", "1"], "--band"),
    (["--method", "dense", "--xi", "1e-6", "--im-floor", "-1"],
     "--im-floor is only used by --method arnoldi (method dense)"),
    (["--method", "arnoldi", "--xi", "1e-6", "--band", "1", "5", "--im-floor", "0.5"],
     "--im-floor 0.5: must be finite and < 0"),
    (["--method", "kpm", "--lu-ordering", "mmd"],
     "--lu-ordering mmd: only used by --method arnoldi"),
])
def test_refusals_exit_2(small_dir, tmp_path, capsys, argv, msg):
    out = tmp_path / "o"
    assert main([str(small_dir), "--out", str(out), "--no-progress", *argv]) == 2
    err = capsys.readouterr().err
    assert msg in err and "Traceback" not in err and len(err.strip().splitlines()) == 1


def test_auto_method_by_size():
    n = AUTO_DENSE_MAX_SPHERES
    assert choose_method("auto", n, True, False) == "dense"
    assert choose_method("auto", n + 1, False, False) == "kpm"
    assert choose_method("auto", n + 1, True, True) == "arnoldi"
    with pytest.raises(ValueError, match="--band"):
        choose_method("auto", n + 1, True, False)


def _dense_zero_count(K_npz: Path, masses: np.ndarray) -> int:
    """Zero modes of K̃ from the written K.npz by dense eigvalsh (the dense route's rule:
    ω0² ≤ ZERO_RTOL ‖K̃‖_∞), independent of the KPM zero-mode searches."""
    from scipy import sparse

    from simulate.spectrum.solvers import ZERO_RTOL

    K = sparse.load_npz(K_npz).toarray()
    s = 1.0 / np.sqrt(np.repeat(masses, 3))
    Kt = s[:, None] * K * s[None, :]
    w = np.linalg.eigvalsh(Kt)
    return int(np.sum(np.abs(w) <= ZERO_RTOL * np.abs(Kt).sum(axis=1).max()))


@pytest.mark.parametrize("zero_method", ["lu", "amg"])
def test_zero_method_counts_as_dense_eigvalsh(tmp_path, zero_method):
    # the paper packing: 942 DOFs, above DENSE_ZERO_MAX, so the chosen search really runs
    out = tmp_path / zero_method
    assert main([str(PAPER), "--method", "kpm", "--moments", "32", "--vectors", "2",
                 "--zero-method", zero_method, "--out", str(out), "--no-progress",
                 "--no-figures"]) == 0
    doc = json.loads((out / "truth.json").read_text())
    assert doc["undamped_dos"]["zero_method"] == zero_method
    assert doc["arguments"]["zero_method"] == zero_method
    ref = _dense_zero_count(out / "K.npz", Packing.load(PAPER).masses)
    assert ref > 0 and doc["zero_modes"]["count"] == ref


def test_zero_method_amg_without_pyamg_exit_2(small_dir, tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(__import__("sys").modules, "pyamg", None)     # import fails
    out = tmp_path / "o"
    assert main([str(small_dir), "--method", "kpm", "--zero-method", "amg", "--out", str(out),
                 "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert "--zero-method amg" in err and 'pip install ".[large]"' in err
    assert not out.exists()


def test_lu_ordering_nd_without_pymetis_exit_2(small_dir, tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(__import__("sys").modules, "pymetis", None)     # import fails
    out = tmp_path / "o"
    assert main([str(small_dir), "--method", "arnoldi", "--xi", "1e-6", "--band", "1", "5",
                 "--lu-ordering", "nd", "--out", str(out), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert "--lu-ordering nd" in err and 'pip install ".[large]"' in err
    assert not out.exists()


def test_zero_method_refused_by_dense(small_dir, tmp_path, capsys):
    out = tmp_path / "o"
    assert main([str(small_dir), "--method", "dense", "--xi", "1", "--zero-method", "lu",
                 "--out", str(out), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "--zero-method lu" in err
    assert not out.exists()
