"""The library call behind ``simulate spectrum``: SpectrumParams and build_spectrum."""

from __future__ import annotations

import json
from dataclasses import fields

import numpy as np
import pandas as pd
import pytest
import scipy.sparse

from simulate.cli import effective_mass as cli_effective_mass
from simulate.cli import spectrum as cli_spectrum
from simulate.model.container import Container
from simulate.model.material import get_material
from simulate.packing.params import PackingParams
from simulate.packing.settle import settle
from simulate.spectrum.build import (
    EffectiveMassParams,
    SpectrumParams,
    build_spectrum,
    compute_effective_mass,
)
from simulate.spectrum.matrices import damping_matrix, stiffness_matrix


def test_params_have_every_option_with_the_commands_default():
    ns = cli_spectrum.get_parser().parse_args(["pk", "--xi", "0.4", "--out", "o"])
    dests = set(vars(ns)) - {"packing", "out"}
    assert {f.name for f in fields(SpectrumParams)} == dests
    params = SpectrumParams(xi=(0.4,))
    for name in dests:
        assert getattr(params, name) == (tuple(getattr(ns, name)) if name == "xi"
                                         else getattr(ns, name)), name
    # the record in truth.json: the parsed namespace, key for key and in order
    assert params.arguments("pk", "o") == vars(ns)
    assert list(params.arguments("pk", "o")) == list(vars(ns))


@pytest.mark.parametrize("kw, option", [({"xi": (-1.0,)}, "--xi"),
                                        ({"xi": (0.4,), "xi_form": "furlongs"}, "--xi"),
                                        ({"xi": (1e9,), "xi_form": "s"}, "--xi"),
                                        ({"xi": (0.4,), "trajectories": -1}, "--trajectories")])
def test_bad_options_raise_naming_the_option(kw, option):
    with pytest.raises(ValueError, match=f"^{option}"):
        SpectrumParams(**kw)


def test_build_spectrum_from_python(tmp_path):
    r = 4e-3
    pk = tmp_path / "pk"
    pk.mkdir()
    settle(PackingParams(n_spheres=10, radius=r, container=Container(8 * r, 8 * r),
                         material=get_material("glass"), seed=3, tol=1e-10),
           progress=False).write_files(pk)
    doc = build_spectrum(SpectrumParams(xi=(0.0008, 0.4), unit="kHz", no_figures=True),
                         pk, tmp_path / "sp", progress=False)
    on_disk = json.loads((tmp_path / "sp" / "truth.json").read_text())
    assert doc["n_modes"] == on_disk["n_modes"]
    # independent: omega0 of Eq. 9 from K.npz and the masses, by a dense numpy eigensolver
    K = scipy.sparse.load_npz(tmp_path / "sp" / "K.npz").toarray()
    m = np.repeat(np.load(pk / "packing.npz")["masses"], 3)
    lam = np.linalg.eigvalsh(K / np.sqrt(np.outer(m, m)))
    truth = pd.read_csv(tmp_path / "sp" / "truth.csv")
    mine = np.sort(truth["omega0"].to_numpy())
    big = lam > 1e-8 * lam.max()
    assert np.allclose(mine[-big.sum():], np.sqrt(lam[big]), rtol=1e-9)
    assert on_disk["arguments"]["xi"] == [0.0008, 0.4]
    assert on_disk["xi_given"] == [0.0008, 0.4]
    xi_s = [e["xi"] for e in on_disk["xi"]]
    assert xi_s == pytest.approx([0.0008e-3 / (2 * np.pi), 0.4e-3 / (2 * np.pi)])


def test_effective_mass_params_mirror_the_command():
    ns = cli_effective_mass.get_parser().parse_args(
        ["pk", "--xi", "0.008", "--freq", "0.1:5:10", "--out", "o"])
    params = EffectiveMassParams(xi=(0.008,), freq="0.1:5:10")
    assert {f.name for f in fields(EffectiveMassParams)} == set(vars(ns)) - {"packing", "out"}
    assert params.arguments("pk", "o") == vars(ns)
    assert list(params.arguments("pk", "o")) == list(vars(ns))
    assert params.omega() == pytest.approx(2e3 * np.pi * np.linspace(0.1, 5, 10))
    with pytest.raises(ValueError, match="^--freq"):
        EffectiveMassParams(xi=(0.008,), freq="0.1:5")
    with pytest.raises(ValueError, match="^--method lanczos"):
        EffectiveMassParams(xi=(0.0,), freq="0.1:5:10", method="lanczos")


def test_compute_effective_mass_from_python(tmp_path):
    r = 4e-3
    pk = tmp_path / "pk"
    pk.mkdir()
    packing = settle(PackingParams(n_spheres=10, radius=r, container=Container(8 * r, 8 * r),
                                   material=get_material("glass"), seed=3, tol=1e-10),
                     progress=False)
    packing.write_files(pk)
    xi_ms = 0.008
    doc = compute_effective_mass(EffectiveMassParams(xi=(xi_ms,), freq="0.5:30:7",
                                                     no_figure=True),
                                 pk, tmp_path / "em", progress=False)
    assert doc["files"] == {"csv": "effective_mass.csv", "figure": None}
    tab = pd.read_csv(tmp_path / "em" / "effective_mass.csv", comment="#")
    # independent: M~ = M_grains + w^2 1'M (K - i w xi B - w^2 M)^-1 M 1, dense numpy solve
    K = stiffness_matrix(packing.contacts, packing.n).toarray()
    B = damping_matrix(packing.contacts, packing.n).toarray()
    m = np.repeat(packing.masses, 3)
    one = np.zeros(m.size)
    one[2::3] = 1.0
    xi = xi_ms * 1e-3 / (2 * np.pi)
    for w, re, im in zip(tab["omega_rad_s"], tab["re_kg"], tab["im_kg"], strict=True):
        sol = np.linalg.solve(K - 1j * w * xi * B - w * w * np.diag(m), m * one)
        mt = m.sum() / 3 + w * w * (m * one) @ sol
        assert complex(re, im) == pytest.approx(mt, rel=1e-8)
