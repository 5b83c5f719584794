"""End-to-end runs of ``granular-dos invert`` (``invert.cli.main``) in-process."""

from __future__ import annotations

import base64
import html
import json
import math
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import matplotlib.image as mpimg
import numpy as np
import pandas as pd
import pytest
import scipy.linalg

from invert.analysis import analyze
from invert.cli import invert as cli
from invert.io import read_modes

SAMPLE = Path(__file__).resolve().parents[1] / "sample_data" / "spring_network.csv"
FAST = ["--n-boot", "20", "--format", "json,csv"]


# --------------------------------------------------------------------------- truth built here


def _proportional_system(seed: int = 3, n: int = 30):
    """Random SPD stiffness, diagonal masses, B = K: undamped ω0 (rad/s), ascending."""
    rng = np.random.default_rng(seed)
    g = rng.standard_normal((n, n + 10))
    k = g @ g.T + 0.5 * n * np.eye(n)
    m = rng.uniform(0.5, 2.0, n)
    w2 = scipy.linalg.eigh(k, np.diag(m), eigvals_only=True)
    scale = (2 * np.pi * 2000.0) ** 2 / w2.max()  # highest mode at 2 kHz
    return k * scale, m, np.sqrt(w2 * scale)


def _damped(k, m, xi):
    """ω = iλ, λ the eigenvalues of A (Eq. 23) with B = K: an independent solve."""
    n = m.size
    a = np.block([[np.zeros((n, n)), np.eye(n)],
                  [-k / m[:, None], -xi * k / m[:, None]]])
    return 1j * scipy.linalg.eigvals(a)


def _write_modes(path: Path, omega: np.ndarray, header=("# unit: Hz", "# quantity: f")):
    """4th-quadrant underdamped roots and all overdamped roots, as f in Hz."""
    keep = (np.abs(omega.real) <= 1e-9 * np.abs(omega)) | (omega.real > 0)
    f = omega[keep] / (2 * np.pi)
    re_ = np.where(np.abs(f.real) <= 1e-9 * np.abs(f), 0.0, f.real)
    lines = [*header, "re,im"] + [f"{float(x)!r},{float(y)!r}"
                                  for x, y in zip(re_, f.imag, strict=True)]
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.fixture(scope="module")
def truth_case(tmp_path_factory):
    k, m, w0 = _proportional_system()
    # damping with some overdamped modes, none too close to critical (ξω0/2 = 1)
    xi = float(2.0 / np.sqrt(w0[12] * w0[13]))
    assert np.min(np.abs(xi * w0 / 2 - 1)) > 0.02
    path = _write_modes(tmp_path_factory.mktemp("truth") / "prop.csv", _damped(k, m, xi))
    return path, xi, w0


def _run(capsys, *argv):
    rc = cli.main([str(a) for a in argv])
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


def _listing(folder: Path) -> dict[str, bytes]:
    """Every file under ``folder`` (the output marker ``.granular-dos`` aside) and its bytes."""
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file() and p.name != ".granular-dos"}


# --------------------------------------------------------------------------- parser


def test_help_exits_0_and_shows_an_example(capsys):
    rc, out, err = _run(capsys, "--help")
    assert rc == 0
    assert "examples:" in out and "granular-dos invert sample_data/spring_network.csv" in out
    assert "--xi-unit" in out and "2pi-ms" in out and "exit status" in out


@pytest.mark.parametrize("argv, needle", [
    (["x.csv", "--no-such-flag"], "--no-such-flag"),
    ([], "FILE"),
    (["x.csv", "--estimator", "magic"], "--estimator"),
    (["x.csv", "--bins", "ten"], "--bins"),
])
def test_usage_errors_exit_2(capsys, tmp_path, argv, needle):
    rc, out, err = _run(capsys, *argv, "--out", tmp_path / "o")
    assert rc == 2 and needle in err and "Traceback" not in err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("argv, needle", [
    (["--format", "json,gif"], "--format: unknown format 'gif'"),
    (["--bins", "0"], "--bins"),
    (["--xi", "-1"], "--xi"),
    (["--xi", "0.2furlong"], "--xi: unknown unit"),
    (["--xi-err", "1e-6"], "--xi-err"),
    (["--bin-width", "0"], "--bin-width"),
    (["--smear", "-3"], "--smear"),
    (["--n-boot", "0", "--estimator", "bootstrap"], "--n-boot"),
    (["--dataset", "nope"], "--dataset: no dataset named 'nope'"),
])
def test_bad_flag_values_exit_2_naming_the_flag(capsys, tmp_path, argv, needle):
    rc, out, err = _run(capsys, SAMPLE, *argv, "--out", tmp_path / "o")
    assert rc == 2, err
    assert needle in err and err.count("\n") == 1 and "Traceback" not in err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("text, unit, seconds", [
    ("3.2e-5", "s", 3.2e-5), ("0.2", "2pi-ms", 0.2e-3 / (2 * math.pi)),
    ("0.2ms", "s", 0.2e-3), ("12us", "s", 12e-6), ("1", "2pi-s", 1 / (2 * math.pi)),
    ("0.2 2pi-ms", "s", 0.2e-3 / (2 * math.pi)),
])
def test_parse_xi_units(text, unit, seconds):
    assert cli.parse_xi(text, unit) == pytest.approx(seconds, rel=1e-15)


# --------------------------------------------------------------------------- against truth


def test_recovers_the_truth_of_an_independent_proportional_system(capsys, tmp_path,
                                                                   truth_case):
    path, xi, w0 = truth_case
    out = tmp_path / "o"
    rc, stdout, err = _run(capsys, path, "--out", out, *FAST, "--estimator", "wls")
    assert rc == 0, err
    rep = json.loads((out / "report.json").read_text())
    (ds,) = rep["datasets"]
    assert ds["xi"]["estimator"] == "wls" and ds["xi"]["unit"] == "s"
    assert ds["xi"]["value"] == pytest.approx(xi, rel=1e-8)
    for est in ds["xi_estimators"].values():
        assert est["value"] == pytest.approx(xi, rel=1e-8)
        lo, hi = est["ci68"]
        assert lo <= est["value"] <= hi
    n_over = int(np.sum(xi * w0 > 2))
    assert ds["counts"] == {"underdamped": w0.size - n_over, "overdamped": 2 * n_over,
                            "zero": 0}
    assert ds["proportional_damping"]["consistent"] is True
    modes = pd.read_csv(out / "modes.csv", keep_default_na=False, na_values=[""])
    assert list(modes.columns)[:15] == list(cli_columns())
    got = np.sort(modes["omega0"].dropna().to_numpy())
    np.testing.assert_allclose(got, w0, rtol=1e-8)  # Eqs. 18 and 25, each mode once
    np.testing.assert_allclose(modes["dB_nn"].dropna(), 0.0, atol=1e-8 * w0.max() ** 2)
    dos = pd.read_csv(out / "dos.csv")
    assert dos.loc[dos["part"] == "total", "count"].sum() == w0.size  # conservation
    # the summary quotes 2πξ in s beside f in Hz (in ms beside kHz)
    shown = re.search(r"2πξ \(s\)\s+wls\*†?\s+([\d.]+) \[", stdout)
    assert shown and float(shown.group(1)) == pytest.approx(2 * math.pi * xi, rel=1e-4)
    assert "proportional damping: consistent" in stdout
    assert rep["inputs"][0]["unit"] == "Hz" and rep["inputs"][0]["quantity"] == "f"
    assert re.fullmatch(r"[0-9a-f]{64}", rep["inputs"][0]["sha256"])


def cli_columns():
    from invert.io.columns import MODES_COLUMNS

    return MODES_COLUMNS


def test_fixed_xi_skips_the_fit(capsys, tmp_path, truth_case, monkeypatch):
    path, xi, w0 = truth_case
    import invert.xi

    def boom(*a, **k):
        raise AssertionError("the fit ran although xi was given")

    for name in ("fit_xi_wls", "fit_xi_robust", "fit_xi_bootstrap"):
        monkeypatch.setattr(invert.xi, name, boom)
    two_pi_xi_s = 2 * math.pi * xi  # input in Hz: the paper's form is 2πξ in s
    out = tmp_path / "o"
    rc, stdout, err = _run(capsys, path, "--out", out, *FAST, "--xi", repr(two_pi_xi_s),
                           "--xi-unit", "2pi-s")
    assert rc == 0, err
    (ds,) = json.loads((out / "report.json").read_text())["datasets"]
    assert ds["xi"]["estimator"] == "fixed"
    assert ds["xi"]["value"] == pytest.approx(xi, rel=1e-14)
    assert list(ds["xi_estimators"]) == ["fixed"]
    modes = pd.read_csv(out / "modes.csv")
    np.testing.assert_allclose(np.sort(modes["omega0"].dropna()), w0, rtol=1e-8)


def test_report_numbers_equal_the_librarys(capsys, tmp_path):
    out = tmp_path / "o"
    rc, stdout, err = _run(capsys, SAMPLE, "--out", out, "--n-boot", "30", "--seed", "7",
                           "--format", "json,csv", "--bins", "25")
    assert rc == 0, err
    rep = json.loads((out / "report.json").read_text())
    lib = analyze(read_modes(SAMPLE), estimator="auto", n_boot=30, seed=7, bins=25)
    lib_ds = lib.to_dict()["datasets"]
    assert [d["name"] for d in rep["datasets"]] == list(lib.datasets)
    assert len(rep["datasets"]) == 4
    for mine, theirs in zip(rep["datasets"], lib_ds, strict=True):
        assert mine == theirs  # every number, exactly (JSON floats at repr precision)
    assert rep["collapse"]["ks"] == lib.collapse["ks"]
    assert rep["collapse"]["pair"] == lib.collapse["pair"]
    modes = pd.read_csv(out / "modes.csv", keep_default_na=False, na_values=[""])
    for c in ("re", "im", "omega0", "omega0_err", "delta_theta", "dB_nn", "dB_nn_lo"):
        np.testing.assert_array_equal(modes[c].to_numpy(float), lib.table[c].to_numpy(float))
    assert (modes["class"] == lib.table["class"]).all()
    assert modes["row"].tolist() == lib.table["row"].tolist()
    dos = pd.read_csv(out / "dos.csv")
    np.testing.assert_array_equal(dos["density"], lib.dos["density"])
    np.testing.assert_array_equal(dos["omega0_lo"], lib.dos["omega0_lo"])
    assert rep["schema"] == "granular-dos/report/1"
    assert {"numpy", "scipy", "lmfit", "python", "version"} <= set(rep["software"])
    assert rep["settings"]["seed"] == 7 and rep["settings"]["n_boot"] == 30
    # terminal summary: every dataset with its recommended 2πξ in ms (sample: f in kHz)
    blocks = re.split(r"^(?=2pi_xi_)", stdout, flags=re.M)[1:]
    assert len(blocks) == 4
    for d, block in zip(rep["datasets"], blocks, strict=True):
        assert block.startswith(d["name"] + ":")
        c = d["counts"]
        assert (f"({c['underdamped']} underdamped, {c['overdamped']} overdamped, "
                f"{c['zero']} zero)") in block
        rec = re.search(r"(\w+)\*†?\s+([\d.]+) \[([\d.]+), ([\d.]+)\]", block)
        assert rec.group(1) == d["xi"]["estimator"]
        shown = [float(x) for x in rec.groups()[1:]]
        want = [2 * math.pi * 1e3 * x for x in (d["xi"]["value"], *d["xi"]["ci68"])]
        np.testing.assert_allclose(shown, want, rtol=2e-4)
    assert "2πξ (ms)" in stdout and "DOS collapse" in stdout
    # against the sample's truth (sample_data/spring_network_truth.csv): every undamped mode
    # counted exactly once per level; at the lightest damping Eq. 18 is exact to O(ξ²ΔB̃²)
    truth = np.sort(pd.read_csv(SAMPLE.with_name("spring_network_truth.csv"),
                                comment="#")["omega0"].to_numpy())
    for name, g in modes.groupby("dataset", sort=False):
        assert g["omega0"].notna().sum() == truth.size, name
        tot = dos[(dos["dataset"] == name) & (dos["part"] == "total")]
        assert tot["count"].sum() == truth.size
    light = np.sort(modes.loc[modes["dataset"] == "2pi_xi_0.002ms", "omega0"].to_numpy())
    np.testing.assert_allclose(light, truth, rtol=1e-4)


# --------------------------------------------------------------------------- bad input


BAD_INPUTS = {
    "missing.csv": ("x,y\n1.0,-0.1\n", ["no columns giving the modes"]),
    "ambiguous.csv": ("re,im,omega\n1.0,-0.1,1-0.1j\n", ["ambiguous"]),
    "text.csv": ("re,im\n1.0,-0.1\n2.0,abc\n3.0,-0.3\n", ["row 2", "'im'", "abc"]),
    "nan.csv": ("re,im\n1.0,-0.1\n2.0,nan\n", ["row 2", "'im'"]),
    "inf.csv": ("re,im\n1.0,-0.1\ninf,-0.2\n", ["row 2", "'re'"]),
    "fn.csv": ("f_n,zeta\n1.0,0.1\n-2.0,0.1\n", ["row 2", "'f_n'"]),
    "zeta.csv": ("f_n,zeta\n1.0,0.1\n2.0,-0.1\n", ["row 2", "'zeta'"]),
    "q.csv": ("f_n,Q\n1.0,10\n2.0,0\n", ["row 2", "'Q'"]),
    "sign.csv": ("# convention: exp(-iwt)\nre,im\n1.0,0.1\n2.0,0.2\n",
                 ["row 1", "'im'", "exp(+iwt)"]),
    "empty.csv": ("", ["empty"]),
    "few.csv": ("# unit: rad/s\nre,im\n1.0,-0.1\n", ["needs at least"]),
}


@pytest.mark.parametrize("name", sorted(BAD_INPUTS))
def test_bad_input_exits_2_with_one_line_and_leaves_nothing(capsys, tmp_path, name):
    text, needles = BAD_INPUTS[name]
    src = tmp_path / name
    src.write_text(text)
    out = tmp_path / "o"
    rc, stdout, err = _run(capsys, src, "--out", out, *FAST)
    assert rc == 2
    assert err.startswith("granular-dos invert: error: ") and err.count("\n") == 1, err
    assert name in err and "Traceback" not in err
    for needle in needles:
        assert needle in err, (needle, err)
    assert sorted(p.name for p in tmp_path.iterdir()) == [name]  # no DIR, no temp folder


def test_missing_file_exits_2(capsys, tmp_path):
    rc, stdout, err = _run(capsys, tmp_path / "nope.csv", "--out", tmp_path / "o")
    assert rc == 2 and "nope.csv" in err and "no such file" in err
    assert not (tmp_path / "o").exists()


# --------------------------------------------------------------------------- output folder


def test_non_empty_out_is_refused_and_untouched_then_replaced_with_force(capsys, tmp_path,
                                                                         truth_case):
    path = truth_case[0]
    out = tmp_path / "o"
    (out / "sub").mkdir(parents=True)
    (out / "keep.txt").write_text("mine")
    (out / "sub" / "data.bin").write_bytes(b"\x00\x01")
    before = _listing(out)
    rc, stdout, err = _run(capsys, path, "--out", out, *FAST)
    assert rc == 2 and "not empty" in err and "--force" in err
    assert _listing(out) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["o"]
    rc, stdout, err = _run(capsys, path, "--out", out, *FAST, "--force")
    assert rc == 0, err
    assert sorted(_listing(out)) == ["dos.csv", "modes.csv", "report.json"]
    assert (out / ".granular-dos").is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["o"]


def test_empty_out_is_used(capsys, tmp_path, truth_case):
    out = tmp_path / "o"
    out.mkdir()
    rc, _, err = _run(capsys, truth_case[0], "--out", out, *FAST)
    assert rc == 0, err and (out / "report.json").is_file()


def test_failure_midway_leaves_no_dir_and_keeps_the_old_one(capsys, tmp_path, truth_case,
                                                            monkeypatch):
    real = cli.table_csv

    def broken(df, columns):
        if "density_err" in columns:  # modes.csv is written, then dos.csv fails
            raise RuntimeError("disk on fire")
        return real(df, columns)

    monkeypatch.setattr(cli, "table_csv", broken)  # the name the command calls
    out = tmp_path / "o"
    rc, stdout, err = _run(capsys, truth_case[0], "--out", out, *FAST)
    assert rc == 1 and "disk on fire" in err and "Traceback" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == []
    out.mkdir()
    (out / "old.txt").write_text("old")
    rc, stdout, err = _run(capsys, truth_case[0], "--out", out, *FAST, "--force")
    assert rc == 1
    assert _listing(out) == {"old.txt": b"old"}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["o"]
    rc, stdout, err = _run(capsys, truth_case[0], "--out", tmp_path / "v", *FAST, "--verbose")
    assert rc == 1 and "Traceback" in err and "disk on fire" in err
    rc, stdout, err = _run(capsys, truth_case[0], "--out", tmp_path / "new" / "deep" / "o",
                           *FAST)
    assert rc == 1  # parent folders made for the output are removed again
    assert sorted(p.name for p in tmp_path.iterdir()) == ["o"]


# --------------------------------------------------------------------------- documents


FIGS = ("complex_plane", "dos", "deviation", "xi_per_mode")


def test_all_formats_are_valid_and_reruns_are_identical(capsys, tmp_path, truth_case):
    runs = []
    for k, formats in enumerate((["json,csv,md,html", "--format", "png,svg,pdf"],
                                 ["json,csv,md,html,png"])):
        out = tmp_path / f"run{k}"
        rc, stdout, err = _run(capsys, truth_case[0], "--out", out, "--n-boot", "20",
                               "--format", *formats)
        assert rc == 0, err
        runs.append(_listing(out))
    a, b = runs
    names = {f"{n}.{e}" for n in FIGS for e in ("png", "svg", "pdf")}
    assert set(a) == names | {"report.json", "modes.csv", "dos.csv", "report.md",
                              "report.html"}
    created = [json.loads(r["report.json"])["created"] for r in runs]
    for name in b:  # svg/pdf reproducibility: tests/test_figures.py
        x, y = a[name], b[name]
        if name.startswith("report."):  # the timestamp is the only allowed difference
            x = x.replace(created[0].encode(), b"T")
            y = y.replace(created[1].encode(), b"T")
        assert x == y, f"{name} differs between identical runs"
    out = tmp_path / "run0"
    for n in FIGS:
        assert (out / f"{n}.png").read_bytes().startswith(b"\x89PNG\r\n\x1a\n")
        img = mpimg.imread(out / f"{n}.png")
        assert img.ndim == 3 and img.shape[0] > 400 and img.shape[1] > 400
        assert ET.parse(out / f"{n}.svg").getroot().tag.endswith("svg")
        assert (out / f"{n}.pdf").read_bytes()[:5] == b"%PDF-"
    md = a["report.md"].decode()
    assert all(f"]({n}.png)" in md for n in FIGS)


def test_sample_html_holds_figures_and_key_numbers(capsys, tmp_path):
    out = tmp_path / "o"
    rc, stdout, err = _run(capsys, SAMPLE, "--out", out, "--n-boot", "20")
    assert rc == 0, err
    files = _listing(out)
    assert set(files) == {"report.json", "modes.csv", "dos.csv", "report.md", "report.html",
                          *(f"{n}.png" for n in FIGS)}
    page = files["report.html"].decode()
    assert not re.search(r"""(src|href)=["']?(https?:)?//""", page)  # self-contained
    embedded = re.findall(r'src="data:image/png;base64,([A-Za-z0-9+/=]+)"', page)
    assert len(embedded) == 4
    assert {base64.b64decode(e) for e in embedded} == {files[f"{n}.png"] for n in FIGS}
    rep = json.loads(files["report.json"])
    for d in rep["datasets"]:
        assert f"<h3>{d['name']}</h3>" in page
        section = page.split(f"<h3>{d['name']}</h3>")[1]
        row = re.search(r"<td>(\w+)</td><td>circle, Eq\. 17[^<]*</td><td>([\d.]+) \[",
                        section)
        assert row.group(1) == d["xi"]["estimator"]
        assert float(row.group(2)) == pytest.approx(2 * math.pi * 1e3 * d["xi"]["value"],
                                                    rel=2e-4)  # 2πξ in ms (kHz input)
        word = "consistent" if d["proportional_damping"]["consistent"] else "NOT consistent"
        assert f"Proportional damping: {word}." in page
        from invert.common.units import DisplayUnits
        from invert.report import localise_reason

        local = localise_reason(d["proportional_damping"]["reason"],
                                DisplayUnits("kHz", "f"))
        assert html.escape(local) in page          # the verdict in the input's units
        assert " 1/s" not in local and " rad/s" not in local
    assert "spring_network.csv" in page and "kHz" in page
    assert page.count("<tr>") > 861  # the per-mode table
    for n in FIGS:
        assert f'id="fig-{n}"' in page


def test_several_files_are_several_datasets_with_a_collapse(capsys, tmp_path):
    k, m, w0 = _proportional_system(seed=5)
    files = []
    for two_pi_xi in (0.02e-3, 0.2e-3):  # s, as 2πξ (input in Hz)
        files.append(_write_modes(tmp_path / f"lvl{two_pi_xi * 1e3:g}.csv",
                                  _damped(k, m, two_pi_xi / (2 * math.pi))))
    out = tmp_path / "o"
    rc, stdout, err = _run(capsys, *files, "--out", out, *FAST)
    assert rc == 0, err
    rep = json.loads((out / "report.json").read_text())
    assert [d["name"] for d in rep["datasets"]] == ["lvl0.02", "lvl0.2"]
    for d, two_pi_xi in zip(rep["datasets"], (0.02e-3, 0.2e-3), strict=True):
        assert d["xi"]["value"] == pytest.approx(two_pi_xi / (2 * math.pi), rel=1e-8)
    assert len(rep["inputs"]) == 2
    # the undamped modes are the same: the DOS collapse to the KS resolution 1/n (values
    # equal to ~1e-12 but not bit-identical step the two ECDFs at neighbouring points)
    assert rep["collapse"]["ks"] <= 1.0 / w0.size + 1e-12
    assert sorted(rep["collapse"]["pair"]) == ["lvl0.02", "lvl0.2"]
    rc, stdout, err = _run(capsys, *files, "--out", tmp_path / "p", *FAST,
                           "--dataset", "lvl0.2")
    assert rc == 0, err
    rep = json.loads((tmp_path / "p" / "report.json").read_text())
    assert [d["name"] for d in rep["datasets"]] == ["lvl0.2"] and rep["collapse"] is None


def test_files_with_the_same_name_get_distinct_datasets(capsys, tmp_path, truth_case):
    for d in ("a", "b"):
        (tmp_path / d).mkdir()
        (tmp_path / d / "prop.csv").write_bytes(truth_case[0].read_bytes())
    files = [tmp_path / "a" / "prop.csv", tmp_path / "b" / "prop.csv"]
    rc, stdout, err = _run(capsys, *files, "--out", tmp_path / "o", *FAST)
    assert rc == 0, err
    rep = json.loads((tmp_path / "o" / "report.json").read_text())
    assert [d["name"] for d in rep["datasets"]] == [str(f) for f in files]
    assert rep["datasets"][0]["xi"] == rep["datasets"][1]["xi"]
    assert rep["collapse"]["ks"] == 0.0  # bit-identical inputs


def test_mirrored_modes_warn_on_stderr_and_count_once(capsys, tmp_path, truth_case):
    path, xi, w0 = truth_case
    lines = path.read_text().splitlines()
    extra = []
    for line in lines[3:]:  # mirror three underdamped modes into the 3rd quadrant
        re_, im_ = (float(v) for v in line.split(","))
        if re_ > 0 and len(extra) < 3:
            extra.append(f"{-re_!r},{im_!r}")
    assert len(extra) == 3
    src = tmp_path / "mirrored.csv"
    src.write_text("\n".join(lines + extra) + "\n")
    out = tmp_path / "o"
    rc, stdout, err = _run(capsys, src, "--out", out, *FAST, "--quiet")
    assert rc == 0 and stdout == ""
    assert "warning" in err and "mirror" in err.lower()
    rep = json.loads((out / "report.json").read_text())
    assert rep["warnings"] and "mirror" in rep["warnings"][0].lower()
    modes = pd.read_csv(out / "modes.csv")
    np.testing.assert_allclose(np.sort(modes["omega0"].dropna()), w0, rtol=1e-8)
