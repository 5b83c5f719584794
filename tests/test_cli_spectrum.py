"""Tests of ``granular-dos simulate spectrum`` (simulate.cli.spectrum), run in-process."""

from __future__ import annotations

import dataclasses
import json
from decimal import Decimal

import numpy as np
import pandas as pd
import pytest

from invert.io import read_modes
from simulate.cli.spectrum import main
from simulate.model.container import Container
from simulate.packing.params import PackingParams
from simulate.packing.result import Packing
from simulate.packing.settle import settle
from simulate.spectrum.matrices import damping_matrix, load_matrix, stiffness_matrix


@pytest.fixture(scope="module")
def packing_dir(tmp_path_factory):
    pk = settle(PackingParams(n_spheres=10, radius=1e-3, container=Container(0.005, 0.005),
                              seed=1), progress=False)
    assert pk.converged
    return pk.save(tmp_path_factory.mktemp("pk") / "packing")


@pytest.fixture(scope="module")
def run_out(packing_dir, tmp_path_factory):
    out = tmp_path_factory.mktemp("spec") / "out"
    code = main([str(packing_dir), "--xi", "0.0008", "0.08", "0.4", "--xi-unit", "2pi-ms",
                 "--out", str(out), "--no-progress", "--trajectories", "1"])
    assert code == 0
    return out


def test_files_and_matrices(run_out, packing_dir):
    names = {p.name for p in run_out.iterdir()}
    expected = {"K.npz", "B.npz", "truth.csv", "truth.json", "fig_complex_plane.png",
                "fig_dos.png"}
    expected |= {f"{s}_xi{k}.csv" for s in ("frequencies", "roots") for k in range(3)}
    assert expected <= names
    assert [n for n in names if n.startswith(".")] == [".granular-dos"]  # no temp files left
    pk = Packing.load(packing_dir)
    K, B = load_matrix(run_out / "K.npz"), load_matrix(run_out / "B.npz")
    assert K.shape == (3 * pk.n, 3 * pk.n)
    assert abs(K - stiffness_matrix(pk.contacts, pk.n)).max() == 0
    assert abs(B - damping_matrix(pk.contacts, pk.n)).max() == 0


def test_measured_csv_reads_back_and_agrees_with_an_independent_solve(run_out, packing_dir):
    doc = json.loads((run_out / "truth.json").read_text())
    pk = Packing.load(packing_dir)
    m3 = np.repeat(pk.masses, 3)
    K = stiffness_matrix(pk.contacts, pk.n).toarray()
    B = damping_matrix(pk.contacts, pk.n).toarray()
    n = K.shape[0]
    for entry in doc["xi"]:
        xi = entry["xi"]
        assert entry["two_pi_xi_ms"] == pytest.approx(2 * np.pi * xi * 1e3)
        modes = read_modes(run_out / entry["file"])
        head = dict(line[2:].split(": ", 1) for line in
                    (run_out / entry["file"]).read_text().splitlines() if line.startswith("# "))
        assert float(head["xi_s"]) == xi                        # exact
        assert float(head["two_pi_xi_ms"]) == pytest.approx(2 * np.pi * xi * 1e3, rel=1e-11)
        # for reading: at most 12 significant digits (no 0.39999999999999997)
        assert len(Decimal(head["two_pi_xi_ms"]).normalize().as_tuple().digits) <= 12
        roots = pd.read_csv(run_out / entry["roots_file"])
        listed = roots[roots["row"] > 0].sort_values("row")
        np.testing.assert_array_equal(modes.omega, listed["re"] + 1j * listed["im"])
        # straightforward Eq. 23 with numpy: every listed root is an eigenvalue
        A = np.block([[np.zeros((n, n)), np.eye(n)],
                      [-K / m3[:, None], -xi * B / m3[:, None]]])
        ref = 1j * np.linalg.eigvals(A)
        dist = np.abs(modes.omega[:, None] - ref[None, :]).min(axis=1)
        assert dist.max() <= 1e-7 * np.abs(ref).max()
        # what an experiment lists: 4th quadrant and negative imaginary axis, no zeros
        assert np.all(modes.omega.imag < 0)
        assert np.all(modes.omega.real >= 0)
        c = entry["counts"]
        assert entry["n_listed"] == len(modes) == c["underdamped"] // 2 + c["overdamped"]
        assert entry["n_zero_left_out"] == c["zero"] == 2 * doc["zero_modes"]["count"]
        assert sum(c.values()) == 6 * pk.n


def test_truth_table(run_out):
    doc = json.loads((run_out / "truth.json").read_text())
    tab = pd.read_csv(run_out / "truth.csv")
    K = load_matrix(run_out / "K.npz")
    assert len(tab) == doc["n_modes"] == K.shape[0] - doc["zero_modes"]["count"]
    np.testing.assert_allclose(tab["xi_nc_prop"], 2 / tab["omega0"], rtol=1e-12)
    np.testing.assert_allclose(tab["dB_nn"], tab["B_nn"] - tab["omega0"] ** 2,
                               rtol=1e-9, atol=1e-9 * tab["B_nn"].abs().max())
    assert set(tab["xi_nc_method"]) <= {"first-order", "continuation"}
    assert (tab["xi_nc_method"] == "continuation").sum() == 1 == len(doc["trajectories"])
    assert doc["matrices"]["damping_law"] == "eq22" and doc["packing"]["sha256"]["packing.npz"]
    assert doc["zero_modes"]["translations"][0]["axis"] == "y"


def test_all_roots_and_proportional(packing_dir, tmp_path):
    out = tmp_path / "o"
    assert main([str(packing_dir), "--xi", "2e-5", "--xi-unit", "s",
                 "--damping", "proportional", "--all-roots",
                 "--out", str(out), "--no-progress", "--no-figures", "--unit", "kHz"]) == 0
    doc = json.loads((out / "truth.json").read_text())
    with pytest.warns(UserWarning, match="mirrors"):        # all 6N: ± pairs both listed
        modes = read_modes(out / "frequencies_xi0.csv")
    assert len(modes) == doc["xi"][0]["n_listed"] == 30 * 2
    xi = doc["xi"][0]["xi"]
    tab = pd.read_csv(out / "truth.csv")
    np.testing.assert_allclose(tab["xi_nc"], 2 / tab["omega0"], rtol=1e-9)   # B = K: Eq. 9
    under = np.abs(modes.omega.real) > 1e-6 * np.abs(modes.omega)
    np.testing.assert_allclose(np.abs(modes.omega[under] + 1j / xi), 1 / xi, rtol=1e-9)


def test_bad_input_exit_2(packing_dir, tmp_path, capsys):
    assert main([str(tmp_path / "nowhere"), "--xi", "1e-5", "--xi-unit", "s",
                 "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "packing.npz" in err and err.count("\n") == 1
    assert main([str(packing_dir), "--xi", "-1", "--out", str(tmp_path / "o")]) == 2
    assert "xi[0]" in capsys.readouterr().err
    pk = Packing.load(packing_dir)
    bad = dataclasses.replace(pk, converged=False)
    bad.save(tmp_path / "unconverged")
    assert main([str(tmp_path / "unconverged"), "--xi", "1e-5", "--xi-unit", "s", "--out",
                 str(tmp_path / "o2"), "--no-progress"]) == 2
    assert "not converged" in capsys.readouterr().err
    assert not (tmp_path / "o2").exists()


def test_continuation_xi_nc_is_a_coalescence(run_out, packing_dir):
    # the followed mode's xi_nc: just below it the pair is complex, just above two roots
    # sit on the negative imaginary axis (one more overdamped mode)
    from simulate.spectrum.solvers import DampedSolver

    doc = json.loads((run_out / "truth.json").read_text())
    pk = Packing.load(packing_dir)
    K, B = stiffness_matrix(pk.contacts, pk.n), damping_matrix(pk.contacts, pk.n)
    solver = DampedSolver.from_matrices(K, B, pk.masses)
    (tr,) = doc["trajectories"]
    lo = solver.solve(tr["xi_nc"] * (1 - 1e-4)).counts()["overdamped"]
    hi = solver.solve(tr["xi_nc"] * (1 + 1e-4))
    assert hi.counts()["overdamped"] == lo + 2
    od = hi.omega[hi.cls == "overdamped"]
    assert np.min(np.abs(np.abs(od) - tr["lambda_n"])) <= 0.05 * tr["lambda_n"]


def test_full_hessian_and_xi_nc_modes(packing_dir, tmp_path):
    out = tmp_path / "fh"
    assert main([str(packing_dir), "--xi", "1e-5", "--xi-unit", "s",
                 "--full-hessian", "--xi-nc-modes", "5,9",
                 "--out", str(out), "--no-progress", "--no-figures"]) == 0
    pk = Packing.load(packing_dir)
    K = load_matrix(out / "K.npz")
    assert abs(K - stiffness_matrix(pk.contacts, pk.n, full_hessian=True)).max() == 0
    doc = json.loads((out / "truth.json").read_text())
    assert doc["matrices"]["full_hessian"] is True
    assert 0 < doc["prestress_effect_on_omega0"]["max_abs"] < 0.5
    tab = pd.read_csv(out / "truth.csv").set_index("mode")
    assert list(tab.index[tab["xi_nc_method"] == "continuation"]) == [5, 9]
    assert main([str(packing_dir), "--xi", "1e-5", "--xi-unit", "s",
                 "--xi-nc-modes", "0,x", "--out",
                 str(tmp_path / "bad"), "--no-progress"]) == 2
