"""Tests of ``granular-dos simulate effective-mass`` (simulate.cli.effective_mass), in-process."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pandas as pd
import pytest

from simulate.cli.effective_mass import main
from simulate.cli.main import main as simulate_main
from simulate.model.container import Container
from simulate.packing.params import PackingParams
from simulate.packing.result import Packing
from simulate.packing.settle import settle
from simulate.spectrum.matrices import damping_matrix, stiffness_matrix


@pytest.fixture(scope="module")
def packing_dir(tmp_path_factory):
    pk = settle(PackingParams(n_spheres=10, radius=1e-3, container=Container(0.005, 0.005),
                              seed=2), progress=False)
    assert pk.converged
    return pk.save(tmp_path_factory.mktemp("pk") / "packing")


def test_files_and_values_against_a_dense_solve(packing_dir, tmp_path):
    out = tmp_path / "out"
    code = main([str(packing_dir), "--xi", "0.05", "0.4", "--xi-unit", "2pi-ms",
                 "--freq", "0:20:41", "--freq-unit", "kHz", "--out", str(out),
                 "--no-progress"])
    assert code == 0
    assert {p.name for p in out.iterdir()} == {".granular-dos", "effective_mass.csv",
                                              "effective_mass.json", "fig_effective_mass.png"}
    doc = json.loads((out / "effective_mass.json").read_text())
    pk = Packing.load(packing_dir)
    grain = pk.masses.sum()
    assert doc["grain_mass_kg"] == pytest.approx(grain, rel=1e-14)
    xis = np.array([0.05, 0.4]) * 1e-3 / (2 * np.pi)
    np.testing.assert_allclose(doc["xi_s"], xis, rtol=1e-15)
    df = pd.read_csv(out / "effective_mass.csv", comment="#")
    assert len(df) == 82
    K = stiffness_matrix(pk.contacts, pk.n).toarray()
    B = damping_matrix(pk.contacts, pk.n).toarray()
    m = np.repeat(pk.masses, 3)
    one = np.zeros(m.size)
    one[2::3] = 1.0
    for xi in xis:
        sel = df[np.isclose(df.xi_s, xi, rtol=1e-12)]
        w = 2 * np.pi * sel.frequency_hz.to_numpy()
        assert w[-1] == pytest.approx(2 * np.pi * 20e3)
        got = sel.re_kg.to_numpy() + 1j * sel.im_kg.to_numpy()
        assert got[0] == pytest.approx(grain, rel=1e-14)
        for wk, gk in list(zip(w, got, strict=True))[1::8]:
            x = np.linalg.solve(K - 1j * wk * xi * B - wk * wk * np.diag(m), m * one)
            assert gk == pytest.approx(grain + wk * wk * (m * one) @ x, rel=1e-9)
        assert np.all(sel.im_kg.to_numpy()[1:] > 0)


def test_dispatcher_and_proportional(packing_dir, tmp_path, capsys):
    out = tmp_path / "p"
    code = simulate_main(["effective-mass", str(packing_dir), "--xi", "1e-5", "--xi-unit", "s",
                          "--damping",
                          "proportional", "--freq", "100:5000:5", "--freq-unit", "Hz",
                          "--out", str(out), "--no-progress", "--no-figure"])
    assert code == 0
    line = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert line["n_frequencies"] == 5
    df = pd.read_csv(out / "effective_mass.csv", comment="#")
    np.testing.assert_allclose(df.frequency_hz, [100, 1325, 2550, 3775, 5000])
    assert not (out / "fig_effective_mass.png").exists()
    lz = tmp_path / "lz"
    assert main([str(packing_dir), "--xi", "1e-5", "--xi-unit", "s",
                 "--damping", "proportional", "--freq",
                 "100:5000:5", "--freq-unit", "Hz", "--out", str(lz), "--no-progress",
                 "--no-figure", "--method", "lanczos"]) == 0
    dl = pd.read_csv(lz / "effective_mass.csv", comment="#")
    scale = np.abs(df.re_kg + 1j * df.im_kg).max()
    np.testing.assert_allclose(dl.re_kg + 1j * dl.im_kg, df.re_kg + 1j * df.im_kg,
                               rtol=0, atol=1e-6 * scale)
    info = json.loads((lz / "effective_mass.json").read_text())["method"][0]
    assert info["method"] == "lanczos" and info["converged"]


@pytest.mark.parametrize("freq, text", [("0:5", "START:STOP:N"), ("a:5:10", "numbers"),
                                        ("5:1:10", "start < stop"), ("0:5:1", ">= 2"),
                                        ("0:5:2.5", "integer")])
def test_bad_frequency_grid_exit_2(packing_dir, tmp_path, capsys, freq, text):
    assert main([str(packing_dir), "--xi", "1e-5", "--xi-unit", "s", "--freq", freq, "--out",
                 str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert text in err and err.count("\n") == 1 and "--freq" in err
    assert not (tmp_path / "o").exists()


def test_bad_input_exit_2(packing_dir, tmp_path, capsys):
    args = ["--freq", "0:5:10", "--no-progress"]
    assert main([str(tmp_path / "nowhere"), "--xi", "1e-5", "--xi-unit", "s",
                 "--out", str(tmp_path / "o"),
                 *args]) == 2
    assert capsys.readouterr().err.count("\n") == 1
    assert main([str(packing_dir), "--xi", "-1", "--out", str(tmp_path / "o"), *args]) == 2
    assert "xi[0]" in capsys.readouterr().err
    bad = dataclasses.replace(Packing.load(packing_dir), converged=False)
    bad.save(tmp_path / "unconverged")
    assert main([str(tmp_path / "unconverged"), "--xi", "1e-5", "--xi-unit", "s", "--out",
                 str(tmp_path / "o2"), *args]) == 2
    assert "not converged" in capsys.readouterr().err
    assert main([str(packing_dir), "--xi", "0", "--method", "lanczos", "--out",
                 str(tmp_path / "o3"), *args]) == 2
    assert "xi > 0" in capsys.readouterr().err
    assert not (tmp_path / "o2").exists()
    assert main(["--help"]) == 0
