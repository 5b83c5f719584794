"""The spectrum reader (invert.poles.spectrum) and the CLIs ``granular-dos poles`` and
``granular-dos invert --spectrum``, in-process.

Truth: spectra written by the simulator's own writer (simulate.spectrum.effective_mass.write_csv)
from known poles, and hand-made files in the other forms (kHz, magnitude/phase in degrees,
e^{+iωt}) holding the same numbers.
"""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from invert.io import InputError, read_modes
from invert.poles import PoleModel, read_spectrum
from invert.poles.cli import main as poles_main
from invert.poles.spectrum import SpectrumWarning, looks_like_spectrum
from simulate.spectrum.effective_mass import EffectiveMass, write_csv

TRUTH = PoleModel([2 * np.pi * 1.2e3 - 40j, 2 * np.pi * 2.5e3 - 90j, -2 * np.pi * 1.5e3j],
                  [-0.02 * 2 * np.pi * 1.2e3 / 2, -0.03 * 2 * np.pi * 2.5e3 / 2,
                   1j * 0.01 * 2 * np.pi * 1.5e3], 0.005)


def _grid(n=400):
    return 2 * np.pi * np.linspace(200.0, 3.5e3, n)


def write_simulator_csv(path, xis=(1e-6,)):
    w = _grid()
    runs = [EffectiveMass(w, TRUTH(w) * (1 + k * 0.0), 0.06, xi) for k, xi in enumerate(xis)]
    return write_csv(runs, path, extra_header={"packing": "p", "damping_law": "eq22"})


def test_reads_the_simulators_csv_as_written(tmp_path):
    path = write_simulator_csv(tmp_path / "effective_mass.csv", xis=(1e-6, 2e-6))
    text = path.read_text()
    assert "# convention: exp(-iwt)\n" in text and "# passive_damping: Im M~ >= 0" in text
    assert looks_like_spectrum(path)
    with pytest.warns(SpectrumWarning, match="not used \\(redundant\\)"):
        specs = read_spectrum(path)
    assert [s.name for s in specs] == ["xi=1e-06 s", "xi=2e-06 s"]
    s = specs[0]
    np.testing.assert_allclose(s.omega, _grid(), rtol=1e-14)
    np.testing.assert_allclose(s.mass, TRUTH(_grid()), rtol=1e-14)
    assert s.mass_unit == "kg" and s.grain_mass == 0.06 and (s.unit, s.quantity) == ("Hz", "f")
    assert not s.has_sigma


def test_other_forms_give_the_same_spectrum(tmp_path):
    w = _grid()
    h = TRUTH(w)
    f_khz = w / (2 * np.pi) / 1e3
    a = tmp_path / "khz.csv"
    a.write_text("# unit: kHz\n# quantity: f\nf,re,im,re_err,im_err\n" + "\n".join(
        f"{float(x)!r},{float(z.real)!r},{float(z.imag)!r},1e-4,2e-4"
        for x, z in zip(f_khz, h, strict=True)))
    b = tmp_path / "magphase.csv"
    b.write_text("# phase_unit: deg\n# convention: exp(+iwt)\nfrequency,abs,phase\n" + "\n".join(
        f"{float(x)!r},{float(abs(z))!r},{float(-np.degrees(np.angle(z)))!r}"
        for x, z in zip(w / (2 * np.pi), h, strict=True)))
    c = tmp_path / "omega_plus.csv"      # e^{+iwt}, no convention stated: converted
    c.write_text("omega,re,im\n" + "\n".join(f"{float(x)!r},{float(z.real)!r},{float(-z.imag)!r}"
                                            for x, z in zip(w, h, strict=True)))
    sa = read_spectrum(a)[0]
    np.testing.assert_allclose(sa.omega, w, rtol=1e-13)
    np.testing.assert_allclose(sa.mass, h, rtol=1e-13)
    np.testing.assert_allclose(sa.sigma_im, 2e-4)
    with pytest.warns(SpectrumWarning) as rec:
        sb = read_spectrum(b)[0]
    notes = " ".join(str(w.message) for w in rec)
    assert "converted from exp(+iwt)" in notes and "read as cyclic f in Hz" in notes
    np.testing.assert_allclose(sb.mass, h, rtol=1e-12, atol=1e-15)
    with pytest.warns(SpectrumWarning, match="read as exp\\(\\+iwt\\) and converted"):
        sc = read_spectrum(c)[0]
    np.testing.assert_allclose(sc.mass, h, rtol=1e-13)


@pytest.mark.parametrize("body, where", [
    ("f,re,im\n1,2,3\n" * 1 + "".join(f"{k},1,x\n" if k == 5 else f"{k},1,1\n"
                                      for k in range(2, 12)), "row 5, column 'im'"),
    ("f,re,im\n" + "".join(f"{k},1,1\n" for k in range(10)) + "-1,1,1\n",
     "row 11, column 'f': frequency -1.0 is negative"),
    ("f,re,im\n" + "".join(f"{k},1,1\n" for k in range(10)) + "3,1,1\n",
     "row 11, column 'f': frequency 3.0 given twice"),
    ("f,abs,phase\n" + "".join(f"{k},1,10\n" for k in range(10)),
     "column 'phase': the phase unit is not stated"),
    ("f,abs\n" + "".join(f"{k},1\n" for k in range(10)), "no columns giving M~"),
    ("# convention: exp(-iwt)\nf,re,im\n" + "".join(f"{k},1,-1\n" for k in range(1, 11)),
     "row 1, column 'im': Im M~ < 0"),
    ("f,re,im\n1,1,1\n2,1,1\n", "at least 8"),
    ("f,re,im,re_err,im_err\n" + "".join(f"{k},1,1,-1,1\n" for k in range(10)),
     "row 1, column 're_err'"),
])
def test_bad_input_names_file_row_and_column(tmp_path, body, where):
    path = tmp_path / "bad.csv"
    path.write_text(body)
    with pytest.raises(InputError) as exc:
        read_spectrum(path)
    assert str(exc.value).startswith(str(path))
    assert where in str(exc.value)


def test_cli_poles_writes_a_file_invert_reads(tmp_path, capsys):
    path = write_simulator_csv(tmp_path / "effective_mass.csv")
    out = tmp_path / "out"
    assert poles_main([str(path), "--out", str(out), "--max-order", "6", "-q"]) == 0
    names = {p.name for p in out.iterdir()}
    assert {"poles.csv", "report.json", "report.md", "report.html", "fit.png",
            "stabilisation.png", "poles.png"} <= names
    modes = read_modes(out / "poles.csv")
    assert modes.unit == "Hz" and modes.quantity == "f" and modes.convention == "exp(-iwt)"
    got = np.sort_complex(modes.omega)
    want = np.sort_complex(TRUTH.poles)
    np.testing.assert_allclose(got, want, rtol=1e-8)
    df = pd.read_csv(out / "poles.csv", comment="#")
    assert {"re_err", "im_err", "modal_mass", "modal_mass_err", "modal_mass_fraction"} <= set(df)
    order = np.argsort(np.abs(TRUTH.poles))
    np.testing.assert_allclose(df["modal_mass"], TRUTH.modal_mass[order], rtol=1e-7)
    rep = json.loads((out / "report.json").read_text())
    assert rep["schema"] == "granular-dos/poles/1"
    assert rep["datasets"][0]["n_poles"] == 3 and rep["datasets"][0]["n_overdamped"] == 1
    # a second run replaces the folder granular-dos wrote; once it holds a user's file it
    # is refused without --force, and nothing changes
    assert poles_main([str(path), "--out", str(out), "-q", "--format", "csv"]) == 0
    (out / "notes.txt").write_text("mine")
    before = (out / "poles.csv").read_bytes()
    assert poles_main([str(path), "--out", str(out), "-q", "--format", "csv"]) == 2
    assert "--force" in capsys.readouterr().err
    assert (out / "poles.csv").read_bytes() == before and (out / "notes.txt").exists()


def test_cli_bad_input_is_one_line_and_exit_2(tmp_path, capsys):
    bad = tmp_path / "bad.csv"
    bad.write_text("f,re,im\n" + "".join(f"{k},1,{'y' if k == 3 else 1}\n" for k in range(12)))
    assert poles_main([str(bad), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "row 4, column 'im'" in err[0] and str(bad) in err[0]
    assert not (tmp_path / "o").exists()
    assert poles_main([str(bad), "--orders", "a,b", "--out", str(tmp_path / "o")]) == 2


def test_invert_spectrum_carries_the_pole_sigma(tmp_path, capsys):
    from invert.cli.invert import main as invert_main

    w = _grid(600)
    h = TRUTH(w)
    rng = np.random.default_rng(3)
    s = 0.003 * np.abs(h) / np.sqrt(2)
    noisy = h + s * (rng.normal(size=w.size) + 1j * rng.normal(size=w.size))
    path = tmp_path / "sweep.csv"
    path.write_text("# unit: Hz\nf,re,im,re_err,im_err\n" + "\n".join(
        f"{float(x)!r},{float(z.real)!r},{float(z.imag)!r},{float(e)!r},{float(e)!r}"
        for x, z, e in zip(w / (2 * np.pi), noisy, s, strict=True)))
    assert not looks_like_spectrum(path)          # f, re, im: needs --spectrum
    out = tmp_path / "dos"
    assert invert_main([str(path), "--spectrum", "--out", str(out), "--max-order", "6",
                        "-q", "--n-boot", "0", "--format", "json,csv"]) == 0
    assert (out / "poles" / "poles.csv").exists() and (out / "report.json").exists()
    modes = pd.read_csv(out / "modes.csv")
    assert len(modes) == 3
    poles = pd.read_csv(out / "poles" / "poles.csv", comment="#")
    under = modes["class"] == "underdamped"
    assert under.sum() == 2
    # ω0 = |ω| (Eq. 18): its σ is the pole's σ (light damping: that of Re ω), in rad/s
    got = modes.loc[under, "omega0_err"].to_numpy()
    want = 2 * np.pi * poles.loc[poles["class"] == "underdamped", "re_err"].to_numpy()
    np.testing.assert_allclose(got, want, rtol=0.05)
    rep = json.loads((out / "report.json").read_text())
    assert rep["inputs"][0]["path"] == str(path)
    # the detected simulator file needs no flag, and says so
    sim = write_simulator_csv(tmp_path / "effective_mass.csv")
    assert invert_main([str(sim), "--out", str(tmp_path / "d2"), "--max-order", "6", "-q",
                        "--n-boot", "0", "--format", "json"]) == 0
    assert "effective-mass spectrum M~(omega) detected" in capsys.readouterr().err


def test_cli_no_model_sigma_gives_the_fit_sigma_alone(tmp_path):
    """``--no-model-sigma``: re_err/im_err are the fit covariance's; by default they are
    the total √(σ_fit² + σ_model²), never smaller."""
    path = write_simulator_csv(tmp_path / "effective_mass.csv")
    a, b = tmp_path / "a", tmp_path / "b"
    assert poles_main([str(path), "--out", str(a), "--max-order", "6", "-q",
                       "--format", "csv"]) == 0
    assert poles_main([str(path), "--out", str(b), "--max-order", "6", "-q",
                       "--no-model-sigma"]) == 0
    da, db = (pd.read_csv(d / "poles.csv", comment="#") for d in (a, b))
    for c in ("re", "im"):
        np.testing.assert_allclose(db[f"{c}_err"], db[f"{c}_err_fit"], rtol=1e-12)
        np.testing.assert_allclose(da[f"{c}_err_fit"], db[f"{c}_err_fit"], rtol=1e-9)
        total = np.hypot(da[f"{c}_err_fit"], da[f"{c}_err_model"].fillna(0.0))
        np.testing.assert_allclose(da[f"{c}_err"], total, rtol=1e-9)
    assert json.loads((b / "report.json").read_text())["settings"]["model_sigma"] is False
