"""The library call behind ``simulate spectrum``: SpectrumParams and build_spectrum."""

from __future__ import annotations

import json
from dataclasses import fields

import numpy as np
import pandas as pd
import pytest
import scipy.sparse

from simulate.cli import spectrum as cli_spectrum
from simulate.model.container import Container
from simulate.model.material import get_material
from simulate.packing.params import PackingParams
from simulate.packing.settle import settle
from simulate.spectrum.build import SpectrumParams, build_spectrum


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
