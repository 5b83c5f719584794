"""The user's path (issue 14): nothing the user gave is dropped in silence.

Truths used: a proportionally damped mode ω_n with ζ = ξω_n/2 has the roots of
−ω² − iξω_n²ω + ω_n² = 0 (Eq. 9 of the paper), so a file stating (f_n, ζ) of such
modes is an independent truth for the stated-f_n rule; every header the project
writes must parse with its own reader.
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from invert.analysis import analyze
from invert.cli import invert as cli
from invert.io import InputWarning, read_header, read_modes

FAST = ["--n-boot", "0", "--format", "json,csv,md"]
ROOT = Path(__file__).resolve().parents[1]


def _run(capsys, *argv):
    rc = cli.main([str(a) for a in argv])
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


def _proportional_fn_file(path: Path, xi: float, fn_khz: np.ndarray, *, q_form: bool,
                          extra: str = "") -> Path:
    """(f_n, ζ or Q) rows of a proportionally damped system: ζ = ξ ω_n / 2."""
    wn = 2 * np.pi * fn_khz * 1e3
    zeta = xi * wn / 2
    lines = ["# unit: kHz", "mode_id,f_n," + ("Q" if q_form else "zeta") + extra]
    for k, (f, z) in enumerate(zip(fn_khz, zeta, strict=True)):
        val = 1 / (2 * z) if q_form else z
        lines.append(f"m{k + 1},{float(f)!r},{float(val)!r}" + ("," * extra.count(",")))
    path.write_text("\n".join(lines) + "\n")
    return path


# ------------------------------------------------------------------ f_n rows with ζ > 1


@pytest.mark.parametrize("q_form", [False, True])
def test_overdamped_fn_rows_keep_their_stated_frequency(tmp_path, q_form):
    xi = 2 / (2 * np.pi * 6e3)           # critical damping at f = 6 kHz
    fn = np.array([0.5, 1.0, 1.7, 2.2, 3.1, 4.0, 4.4, 5.3, 6.9, 8.2])   # kHz; two > 6 kHz
    src = _proportional_fn_file(tmp_path / "poles.csv", xi, fn, q_form=q_form)
    ms = read_modes(src)
    a = analyze(ms, n_boot=0)
    t = a.table
    # every mode counted once, at its stated natural frequency
    np.testing.assert_allclose(np.sort(t["omega0"].dropna()), 2 * np.pi * fn * 1e3, rtol=1e-9)
    over = t["class"] == "overdamped"
    assert over.sum() == 2 and (t.loc[over, "branch"] == "-").all()
    assert t.loc[over, "mode_flags"].str.contains("stated_fn").all()
    ds = a.datasets["poles"]
    assert ds.summary["n_counted"]["total"] == fn.size
    st = ds.summary["stated_natural_frequency"]
    # proportional damping: the rows imply the fitted ξ, and Eq. 25 agrees with f_n
    assert st["n"] == 2 and st["xi_row"]["median"] == pytest.approx(xi, rel=1e-9)
    assert st["eq25_over_stated"]["median"] == pytest.approx(1.0, rel=1e-6)
    assert list(t["mode_id"]) == [f"m{k + 1}" for k in range(fn.size)]


def test_overdamped_fn_rows_off_the_circle_are_kept_and_said(tmp_path, capsys):
    """Q = 0.35, 0.30 rows beside underdamped ones of another ξ: Eq. 25 would drop them."""
    xi = 2 / (2 * np.pi * 60e3)            # light damping for the underdamped rows
    fn = np.array([0.5, 1.0, 1.7, 2.2, 3.1, 4.0, 4.4, 5.3])
    src = tmp_path / "mixed.csv"
    _proportional_fn_file(src, xi, fn, q_form=True)
    with open(src, "a") as fh:
        fh.write("o1,6.9,0.35\no2,8.2,0.30\n")
    out = tmp_path / "o"
    rc, _, err = _run(capsys, src, "--out", out, *FAST)
    assert rc == 0, err
    modes = pd.read_csv(out / "modes.csv", dtype={"mode_id": str})
    got = modes.set_index("mode_id").loc[["o1", "o2"], "omega0"].to_numpy()
    np.testing.assert_allclose(got, 2 * np.pi * np.array([6.9e3, 8.2e3]), rtol=1e-12)
    assert "counted at the stated f_n" in err and "+ branch" in err
    rep = json.loads((out / "report.json").read_text())
    assert rep["datasets"][0]["n_counted"]["total"] == 10
    assert rep["modes"]["mode_id"][-2:] == ["o1", "o2"]
    assert "| o1 |" in (out / "report.md").read_text()


# ------------------------------------------------------------------ unpartnered roots


def test_one_unpartnered_root_is_warned_about(tmp_path, capsys):
    xi = 2 / 5000.0                         # critical at |ω| = 5000 rad/s
    w0 = np.array([1000.0, 1500, 2000, 2600, 3100, 3900])
    lam = [np.roots([1, 1j * xi * w ** 2, -(w ** 2)]) for w in w0]  # −ω² − iξω0²ω + ω0²
    rows = [r for ro in lam for r in ro if r.real > 0]
    w_over = 7000.0
    s1 = np.sort(np.abs(np.roots([1, -xi * w_over ** 2, w_over ** 2])))[0]   # the + root
    rows.append(complex(0, -s1))
    src = tmp_path / "slow.csv"
    body = "".join(f"{float(r.real)!r},{float(r.imag)!r}\n" for r in rows)
    src.write_text("# unit: rad/s\nre,im\n" + body)
    rc, _, err = _run(capsys, src, "--out", tmp_path / "o", *FAST)
    assert rc == 0, err
    assert "1 overdamped root on the + branch" in err and "1 mode is missing" in err
    assert "slow root" in err


# ------------------------------------------------------------------ columns


@pytest.mark.parametrize("suffix", ["_err", "_stderr", "_sigma", "_unc"])
def test_error_column_spellings_are_read(tmp_path, suffix):
    text = (f"# unit: kHz\nf_n,Q,f_n{suffix},Q{suffix}\n"
            "1.0,50,0.001,2\n2.0,40,0.002,1\n3.0,30,0.003,1\n")
    ms = read_modes(_write(tmp_path / "a.csv", text))
    ref = read_modes(_write(tmp_path / "b.csv", text.replace(suffix, "_err")))
    assert np.isfinite(ms.sigma_im).all()
    np.testing.assert_array_equal(ms.sigma_re, ref.sigma_re)
    np.testing.assert_array_equal(ms.sigma_im, ref.sigma_im)


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def test_every_unused_column_is_listed_with_a_hint(tmp_path):
    src = _write(tmp_path / "u.csv", "# unit: Hz\nre,im,temperature,re_error_pct,note\n"
                                     "1,-0.1,20,1,a\n2,-0.2,21,1,b\n")
    with pytest.warns(InputWarning) as rec:
        read_modes(src)
    text = " ".join(str(w.message) for w in rec)
    for col in ("'temperature'", "'re_error_pct'", "'note'"):
        assert col in text
    assert "looks like an uncertainty" in text and "re_err" in text


def test_a_poles_csv_gets_no_advice_to_rename_its_own_columns(tmp_path):
    """poles.csv (``# schema: granular-dos/poles/1``): its extra columns are named as the
    extraction's, without the hint that they look like misspelt uncertainties."""
    body = "re,im,re_err,im_err,re_err_fit,im_err_fit,modal_mass\n1,-0.1,0.01,0.01,0.01,0.01,2\n" \
           "2,-0.2,0.01,0.01,0.01,0.01,3\n"
    src = _write(tmp_path / "poles.csv", "# unit: Hz\n# schema: granular-dos/poles/1\n" + body)
    with pytest.warns(InputWarning) as rec:
        ms = read_modes(src)
    text = " ".join(str(w.message) for w in rec)
    assert "the pole extraction's columns 're_err_fit', 'im_err_fit', 'modal_mass' not used" \
        in text and "looks like an uncertainty" not in text
    np.testing.assert_allclose(ms.sigma_re, 2 * np.pi * 0.01, rtol=1e-12)   # Hz -> rad/s
    # the same columns without the schema line: the hint is given
    with pytest.warns(InputWarning) as rec:
        read_modes(_write(tmp_path / "other.csv", "# unit: Hz\n" + body))
    assert "looks like an uncertainty" in " ".join(str(w.message) for w in rec)


def test_assumed_unit_is_said_in_terminal_and_report(tmp_path, capsys):
    src = _write(tmp_path / "nounit.csv", "re,im\n1000,-1\n2000,-4\n3000,-9\n4000,-16\n")
    out = tmp_path / "o"
    rc, _, err = _run(capsys, src, "--out", out, *FAST)
    assert rc == 0, err
    assert "no '# unit:' line" in err and "rad/s" in err
    rep = json.loads((out / "report.json").read_text())
    assert rep["inputs"][0]["unit_assumed"] is True
    md = (out / "report.md").read_text().replace("\\", "")   # Markdown escapes aside
    assert "assumed: no '# unit:' line" in md
    with warnings.catch_warnings():
        warnings.simplefilter("error", InputWarning)
        read_modes(src, unit="rad/s")     # given: no warning


def test_na_in_a_sigma_column_is_said(tmp_path):
    src = _write(tmp_path / "na.csv", "# unit: Hz\nre,im,re_err,im_err\n1,-0.1,0.01,0.01\n"
                                      "2,-0.2,n/a,n/a\n")
    with pytest.warns(InputWarning, match="1 of 2 rows have no uncertainty"):
        ms = read_modes(src)
    assert np.isnan(ms.sigma_im[1]) and ms.sigma_im[0] == pytest.approx(2 * np.pi * 0.01)


# ------------------------------------------------------------------ headers


def test_every_header_the_project_writes_parses(tmp_path):
    from invert.io import write_modes_csv
    from simulate.spectrum.effective_mass import EffectiveMass, write_csv

    w = np.linspace(1.0, 10.0, 5)
    em = EffectiveMass(w, (1 + 0.1j) * np.ones(5), 2.0, 1e-4)
    path = write_csv([em], tmp_path / "effective_mass.csv",
                     extra_header={"packing": "/some/where", "damping_law": "eq22"})
    h = read_header(path)
    assert h["convention"] == "exp(-iwt)" and float(h["grain_mass_kg"]) == 2.0
    p2 = write_modes_csv(tmp_path / "m.csv", np.array([1 - 0.1j]), unit="kHz", quantity="f",
                         header={"xi_s": "1e-5", "source": "granular-dos simulate spectrum"})
    assert read_header(p2) == {"unit": "kHz", "quantity": "f", "convention": "exp(-iwt)",
                               "xi_s": "1e-5", "source": "granular-dos simulate spectrum"}
    for shipped in [*sorted((ROOT / "sample_data").glob("*.csv")),
                    *sorted((ROOT / "sample_data" / "paper").glob("frequencies_*.csv"))]:
        read_header(shipped)           # raises InputError on a header it cannot read


def test_old_modes_csv_with_flags_column_reads(tmp_path):
    from invert.report import read_modes_table

    p = _write(tmp_path / "modes.csv", "dataset,row,re,im,flags\na,1,1.0,-0.1,zero\n")
    df = read_modes_table(p)
    assert df.mode_flags.tolist() == ["zero"]


# ------------------------------------------------------------------ one convention


COMMANDS = {
    "invert": ("invert.cli.invert", True),
    "simulate packing": ("simulate.cli.packing", False),
    "simulate spectrum": ("simulate.cli.spectrum", True),
    "simulate effective-mass": ("simulate.cli.effective_mass", True),
    "validate": ("simulate.cli.validate", True),
}


@pytest.mark.parametrize("name", sorted(COMMANDS))
def test_every_help_has_version_verbosity_exit_status_and_one_xi_unit(name, capsys):
    import importlib

    module, has_xi = COMMANDS[name]
    mod = importlib.import_module(module)
    assert mod.main(["--help"]) == 0
    out = " ".join(capsys.readouterr().out.split())
    for needle in ("--version", "--quiet, -q", "--verbose, -v", "exit status: 0 success",
                   "2 bad input"):
        assert needle in out, (name, needle)
    if has_xi:
        assert "--xi-unit UNIT" in out and "[default: 2pi-ms]" in out
        assert "--xi-form" not in out          # deprecated: accepted, not advertised
    if name != "invert":
        assert "--threads N" in out
    assert mod.main(["--version"]) == 0
    assert capsys.readouterr().out.startswith("granular-dos ")


def test_deprecated_xi_form_still_works_and_says_so(capsys):
    from simulate.cli import spectrum as cli_spectrum

    p = cli_spectrum.get_parser()
    args = p.parse_args(["pk", "--xi", "0.4", "--xi-form", "s", "--out", "o"])
    assert args.xi_form == "s"
    assert "--xi-form is deprecated; write --xi-unit s" in capsys.readouterr().err
    assert p.parse_args(["pk", "--xi", "0.4", "--out", "o"]).xi_form == "2pi-ms"


def test_invert_default_xi_unit_is_2pi_ms_and_said(tmp_path, capsys):
    """2πξ = 0.2 ms given bare is ξ = 0.2e-3/(2π) s; the run says which ξ it used."""
    src = _write(tmp_path / "a.csv", "# unit: kHz\nre,im\n1,-0.001\n2,-0.004\n3,-0.009\n")
    out = tmp_path / "o"
    rc, _, err = _run(capsys, src, "--out", out, "--xi", "0.2", *FAST)
    assert rc == 0, err
    xi = json.loads((out / "report.json").read_text())["datasets"][0]["xi"]["value"]
    assert xi == pytest.approx(0.2e-3 / (2 * np.pi), rel=1e-12)
    assert "xi = 3.1831e-05 s" in err


def test_critical_damping_warning_for_one_sided_levels():
    from simulate.spectrum.build import critical_damping_warning

    over = [{"underdamped": 0, "overdamped": 60, "zero": 2}]
    assert "every mode is overdamped" in critical_damping_warning(over, [0.4], "s")
    under = [{"underdamped": 30, "overdamped": 0}] * 2
    assert "every mode is underdamped" in critical_damping_warning(under, [1e-9, 1e-8],
                                                                   "2pi-ms")
    mixed = [{"underdamped": 30, "overdamped": 0}, {"underdamped": 0, "overdamped": 60}]
    assert critical_damping_warning(mixed, [1e-9, 1.0], "s") is None


def test_threads_limit_the_blas_pools():
    from threadpoolctl import threadpool_info

    from invert.cli.common import limit_threads, progress_enabled, resolve_threads

    with limit_threads(1) as k:
        assert k == 1
        assert all(p["num_threads"] == 1 for p in threadpool_info())
    assert resolve_threads(0) >= 1
    with pytest.raises(ValueError, match="--threads"):
        resolve_threads(-1)
    assert progress_enabled(False) is False          # pytest's stderr is not a terminal


def test_bench_circle_help_does_not_crash():
    import subprocess
    import sys

    r = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "bench_circle.py"), "--help"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and "n_modes" in r.stdout, r.stderr


def test_verdict_is_written_in_the_input_units():
    """−2 Im ω = α + β|ω|² reads −2 Im f = α/2π + 2πβ|f|²: kHz and ms beside f in kHz."""
    from invert.common.units import DisplayUnits
    from invert.report import localise_reason

    si = ("Rayleigh α = 5950 ± 490 1/s (β = 4.874e-05 s) differs from 0 by 12.2σ; "
          "free-circle centre Re c = -2000 ± 100 rad/s is off the imaginary axis by 3.1σ; "
          "ξ_n changes with |ω| (slope -1.5e-13 ± 2.5e-14 s², -23 % across the modes)")
    got = localise_reason(si, DisplayUnits("kHz", "f"))
    assert f"α/2π = {5950 / (2 * np.pi * 1e3):.4g} ± {490 / (2 * np.pi * 1e3):.2g} kHz" in got
    assert f"(2πβ = {4.874e-05 * 2 * np.pi * 1e3:.4g} ms)" in got
    assert f"Re c = {-2000 / (2 * np.pi * 1e3):.4g} ± {100 / (2 * np.pi * 1e3):.2g} kHz" in got
    slope = -1.5e-13 * (2 * np.pi * 1e3) ** 2
    assert f"slope {slope:.4g} ±" in got and "ms/kHz" in got
    assert "1/s" not in got and "rad/s" not in got
    assert localise_reason(si, DisplayUnits("rad/s", "omega")) == si


def test_top_level_help_shows_version_and_exit_status(capsys):
    from invert.cli import dispatcher

    assert dispatcher.main(["--help"]) == 0
    out = capsys.readouterr().out
    assert "--version" in out and "exit status: 0 success" in out
    assert dispatcher.main(["--version"]) == 0
    assert capsys.readouterr().out.startswith("granular-dos ")
