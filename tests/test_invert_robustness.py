"""``granular-dos invert`` on inputs it never saw: one test per bug found by probing.

Each test builds its input here, from an independent truth (modes on the circle of
Eq. 11 from Eq. 9 of Johnson, Hu & Makse, Phys. Rev. E 91, 062208 (2015)), runs the
command in-process and checks the exit status, the one-line message (file, row,
column or flag) or the number.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from invert import xi as circle
from invert.cli import invert as cli

FAST = ["--n-boot", "20", "--format", "json,csv", "--quiet"]


def _eq9(xi: float, w0: np.ndarray) -> np.ndarray:
    """ω⁺ of Eq. 9 (e^{-iωt}): −iξω0²/2 + ω0 √(1 − (ξω0/2)²), rad/s, for ξω0 < 2."""
    return -0.5j * xi * w0**2 + w0 * np.sqrt(1.0 - (0.5 * xi * w0) ** 2)


def _csv(path: Path, omega: np.ndarray, head: str = "re,im") -> Path:
    lines = [head] + [f"{float(z.real)!r},{float(z.imag)!r}" for z in omega]
    path.write_text("\n".join(lines) + "\n")
    return path


def _run(capsys, *argv) -> tuple[int, str, str]:
    rc = cli.main([str(a) for a in argv])
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


def _xi(out: Path) -> dict:
    return json.loads((out / "report.json").read_text())["datasets"][0]["xi"]


# --------------------------------------------------------------------------- numbers


@pytest.mark.parametrize("xi", [1e-4, 1e-10, 1e-13, 1e-18])
def test_wls_xi_is_right_at_any_frequency_scale(capsys, tmp_path, xi):
    # ω0 = 0.05/ξ ... 1.5/ξ: the same circle in units of 1/ξ. Before: lmfit's bound ξ >= 0
    # (transform √(u²+1) − 1) and its 1e-15 cutoff gave ξ̂/ξ − 1 = 8e-8 at ξ = 1e-9 s,
    # 9e-5 at 1e-12 s, −8e-4 at 1e-14 s, and ξ̂ = 0 with exit 0 below 1e-15 s.
    rng = np.random.default_rng(5)
    w0 = np.sort(rng.uniform(0.05, 1.5, 40)) / xi
    path = _csv(tmp_path / "m.csv", _eq9(xi, w0))
    rc, _, err = _run(capsys, path, "--out", tmp_path / "o", "--estimator", "wls", *FAST)
    assert rc == 0, err
    got = _xi(tmp_path / "o")
    assert got["estimator"] == "wls"
    assert got["value"] == pytest.approx(xi, rel=1e-9)
    assert got["ci68"][0] <= xi * (1 + 1e-9) and got["ci68"][1] >= xi * (1 - 1e-9)


def test_trend_slope_scales_as_a_physical_quantity():
    # ξ_n = ξ0 (1 + |ω0|/W) (a trend of ξ_n with |ω|): with ω -> s ω the fitted slope
    # (s/(rad/s)) scales as 1/s², its significance not at all. Before: at s = 1e12 the
    # slope (~1e-33) was below lmfit's 1e-15 cutoff and came out 0 (0σ: no trend seen).
    xi0, w_ref = 1e-4, 1e4
    w0 = np.linspace(1e3, 8e3, 30)
    xin = xi0 * (1 + w0 / w_ref)
    omega = -0.5j * xin * w0**2 + w0 * np.sqrt(1 - (0.5 * xin * w0) ** 2)   # Eq. 9 per mode
    noise = np.random.default_rng(3).normal(size=30) * (1 + 1j)             # 1 rad/s
    base = circle.xi_trend(omega + noise)
    assert base.slope == pytest.approx(xi0 / w_ref, rel=0.02)   # dξ_n/d|ω| = ξ0/W
    assert base.significance > 10
    for s in (1e12, 1e-8):
        tr = circle.xi_trend((omega + noise) * s)
        assert tr.slope * s**2 == pytest.approx(base.slope, rel=1e-6)
        assert tr.significance == pytest.approx(base.significance, rel=1e-6)


def test_free_circle_with_an_unresolvable_centre_is_skipped_not_a_crash(capsys, tmp_path):
    # |ω| ~ 1e-26 rad/s: lmfit set the centre to 0 and the Jacobian divided by |c| = 0
    # (exit 1, ZeroDivisionError). Now the free circle is skipped with its reason and ξ
    # is still right.
    xi = 1e26
    w0 = np.linspace(0.05, 1.5, 30) / xi
    path = _csv(tmp_path / "tiny.csv", _eq9(xi, w0))
    rc, _, err = _run(capsys, path, "--out", tmp_path / "o", *FAST)
    assert rc == 0, err
    ds = json.loads((tmp_path / "o" / "report.json").read_text())["datasets"][0]
    assert ds["xi"]["value"] == pytest.approx(xi, rel=1e-9)
    assert "free_circle" in ds["proportional_damping"]["reason"]
    assert "lmfit resolves" in ds["proportional_damping"]["reason"]


# --------------------------------------------------------------------------- flags


@pytest.fixture()
def good_csv(tmp_path) -> Path:
    w0 = np.linspace(1e3, 1.5e4, 30)
    return _csv(tmp_path / "good.csv", _eq9(1e-4, w0))


def _nothing_left(folder: Path, keep: set[str]) -> None:
    assert {p.name for p in folder.iterdir()} == keep


def test_out_below_a_file_exits_2_naming_out(capsys, tmp_path, good_csv):
    # before: exit 1, "failed: NotADirectoryError: ... .sub.tmp-..." (no flag named)
    (tmp_path / "afile").write_text("x")
    rc, _, err = _run(capsys, good_csv, "--out", tmp_path / "afile" / "sub", *FAST)
    assert rc == 2
    assert err.startswith("granular-dos invert: error: --out:") and "afile" in err
    assert "is a file, not a folder" in err and err.count("\n") == 1
    _nothing_left(tmp_path, {"good.csv", "afile"})


def test_negative_seed_exits_2_naming_seed(capsys, tmp_path, good_csv):
    # before: "dataset 'good': expected non-negative integer" (numpy's words, no flag)
    rc, _, err = _run(capsys, good_csv, "--seed", "-3", "--out", tmp_path / "o", *FAST)
    assert rc == 2 and "--seed: must be an integer >= 0, got -3" in err
    _nothing_left(tmp_path, {"good.csv"})


@pytest.mark.parametrize("argv, needle", [
    (["--bins", str(cli.MAX_BINS + 1)], "--bins: must be between 1 and"),      # was: ran on
    (["--bin-width", "1e-7"], "--bin-width: 1e-7 gives more than"),            # was: exit 1
    (["--bin-width", "0.01"], "--bin-width: 0.01 gives"),                      # 1.5e6 bins
])
def test_too_many_bins_exit_2_naming_the_flag(capsys, tmp_path, good_csv, argv, needle):
    # --bins 10^8 ran out of memory (killed); a width for > 10^7 bins exited 1 with the
    # library's "bins: width ... gives more than 10^7 bins" and no flag named.
    rc, _, err = _run(capsys, good_csv, *argv, "--out", tmp_path / "o", *FAST)
    assert rc == 2 and needle in err, err
    _nothing_left(tmp_path, {"good.csv"})


@pytest.mark.parametrize("flag", ["--zero-rtol", "--axis-rtol"])
def test_classification_tolerance_of_one_or_more_exits_2(capsys, tmp_path, good_csv, flag):
    # R >= 1 makes every mode near-zero (|ω| <= R max|ω|) or overdamped (|Re ω| <= R |ω|);
    # before: "dataset 'good' has 0 usable underdamped mode(s)", no flag named
    rc, _, err = _run(capsys, good_csv, flag, "1", "--out", tmp_path / "o", *FAST)
    assert rc == 2 and f"{flag}: must be < 1" in err
    rc, _, err = _run(capsys, good_csv, flag, "0.5", "--out", tmp_path / "o", *FAST)
    assert rc == 0, err


# --------------------------------------------------------------------------- messages


def test_zero_sigma_names_the_data_row_of_the_file(capsys, tmp_path):
    # before: "dataset 'a': sigma_re[3] = sigma_im[3] = 0: ..." — an index into the
    # dataset's underdamped modes, not the file's data row (7 here)
    lines = ["# unit: rad/s", "dataset,re,im,re_err,im_err"]
    lines += [f"b,{1e3 * k},{-10.0 * k},1,1" for k in range(1, 4)]
    lines += [f"a,{1e3 * k},{-10.0 * k},1,1" for k in range(1, 4)] + ["a,3000.5,-20,0,0"]
    path = tmp_path / "s.csv"
    path.write_text("\n".join(lines) + "\n")
    rc, _, err = _run(capsys, path, "--out", tmp_path / "o", *FAST)
    assert rc == 2 and err.count("\n") == 1
    assert f"{path}, row 7: dataset 'a': σ(Re ω) = σ(Im ω) = 0" in err
    _nothing_left(tmp_path, {"s.csv"})


@pytest.mark.parametrize("text, needle", [
    ("re;im\n998,75;-50,0\n", "'998,75' is not a number (a decimal comma? write '998.75')"),
    ("re\tim\n1,234.5\t-5\n", "(a thousands separator? write '1234.5')"),
    ("re,im\n998.75,\u221250.0\n", "'−50.0' is not a number (a Unicode minus sign? write "
                                    "'-50.0')"),
])
def test_numbers_in_another_notation_get_a_hint(capsys, tmp_path, text, needle):
    # before: "'998,75' is not a number" and nothing on how to fix it
    path = tmp_path / "n.csv"
    path.write_text(text + (text.splitlines()[1] + "\n") * 3)
    rc, _, err = _run(capsys, path, "--out", tmp_path / "o", *FAST)
    assert rc == 2 and f"{path}, row 1, column " in err and needle in err, err


def test_a_unit_in_a_column_name_gets_a_hint(capsys, tmp_path):
    # before: "no columns giving the modes ... columns found: 'Re [kHz]', 'Im [kHz]'" only
    path = tmp_path / "u.csv"
    path.write_text("Re [kHz],Im [kHz]\n1.0,-0.01\n2.0,-0.04\n3.0,-0.09\n")
    rc, _, err = _run(capsys, path, "--out", tmp_path / "o", *FAST)
    assert rc == 2 and str(path) in err
    assert "rename 'Re [kHz]' to 're'" in err and "'# unit: kHz'" in err


def test_an_excel_separator_line_gets_a_hint(capsys, tmp_path):
    # before: "... columns found: 'sep=', ''" only
    path = tmp_path / "x.csv"
    path.write_text("sep=;\nre;im\n1.0;-0.01\n2.0;-0.04\n")
    rc, _, err = _run(capsys, path, "--out", tmp_path / "o", *FAST)
    assert rc == 2 and str(path) in err and "Excel's separator line: delete it" in err


def test_a_boolean_cell_is_named_as_written(capsys, tmp_path):
    # before: "np.True_ is not a number" (numpy's repr)
    path = tmp_path / "b.csv"
    path.write_text("re,im\nTrue,False\nFalse,True\n")
    rc, _, err = _run(capsys, path, "--out", tmp_path / "o", *FAST)
    assert rc == 2 and f"{path}, row 1, column 're': 'True' is not a number" in err, err


# --------------------------------------------------------------------------- several files


def test_the_same_file_twice_exits_2(capsys, tmp_path, good_csv):
    # before: exit 0 with ONE dataset of 60 modes (both copies got the same label, the
    # path): every mode of the DOS counted twice
    (tmp_path / "sub").mkdir()
    twin = tmp_path / "sub" / ".." / "good.csv"
    rc, _, err = _run(capsys, good_csv, twin, "--out", tmp_path / "o", *FAST)
    assert rc == 2 and f"{twin}: cannot read input: the same file as {good_csv}" in err
    _nothing_left(tmp_path, {"good.csv", "sub"})


def test_an_analysis_error_names_the_file_that_holds_the_dataset(capsys, tmp_path, good_csv):
    # before: "<a>; <b>, row 7: dataset 'a': ..." — the row of which file?
    bad = tmp_path / "bad.csv"
    bad.write_text("dataset,re,im,re_err,im_err\n" + "".join(
        f"a,{1e3 * k},{-10.0 * k},{0 if k == 2 else 1},{0 if k == 2 else 1}\n"
        for k in range(1, 5)))
    rc, _, err = _run(capsys, good_csv, bad, "--out", tmp_path / "o", *FAST)
    *notes, last = err.strip().splitlines()      # warnings (e.g. an assumed unit) come first
    assert all(n.startswith("granular-dos invert: warning: ") for n in notes)
    assert rc == 2 and last.startswith(f"granular-dos invert: error: {bad}, row 2: dataset 'a':")


# --------------------------------------------------------------------------- output folder


def test_force_never_deletes_the_input_or_the_current_folder(capsys, tmp_path, good_csv,
                                                            monkeypatch):
    # before: exit 0, and the folder holding good.csv (and everything else in it) was
    # replaced by the report: the input was deleted
    (tmp_path / "notes.txt").write_text("keep me")
    rc, _, err = _run(capsys, good_csv, "--out", tmp_path, "--force", *FAST)
    assert rc == 2 and f"--out: folder {tmp_path} holds {good_csv}" in err
    _nothing_left(tmp_path, {"good.csv", "notes.txt"})
    inner = tmp_path / "work"
    inner.mkdir()
    monkeypatch.chdir(inner)
    rc, _, err = _run(capsys, good_csv.rename(tmp_path / "work" / "g.csv").resolve(), "--out",
                      "..", "--force", *FAST)
    assert rc == 2 and "--out: folder .. holds" in err and "would delete" in err
    _nothing_left(tmp_path, {"work", "notes.txt"})
    rc, _, err = _run(capsys, "g.csv", "--out", tmp_path / "o", *FAST)   # a new folder: fine
    assert rc == 0, err


# --------------------------------------------------------------------------- warnings


def _overdamped_pairs(xi: float, w0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The two overdamped roots of Eq. 9 for ξω0 > 2: ω⁺ (slow, |ω| < 2/ξ) and ω⁻ (fast)."""
    b = xi * w0**2
    d = np.sqrt(b * b - 4 * w0**2)
    return -0.5j * (b - d), -0.5j * (b + d)


def test_overdamped_roots_without_their_counted_partner_warn(capsys, tmp_path):
    # A file listing only the slow root of each overdamped pair: the DOS silently lacked
    # every overdamped mode (exit 0, no word). Now one warning on stderr and in report.json;
    # the complete file (both roots) gives the modes back by Eq. 25 and no warning.
    xi = 1e-4
    w0u, w0o = np.linspace(1e3, 1.5e4, 30), np.linspace(2.2e4, 4e4, 20)
    slow, fast = _overdamped_pairs(xi, w0o)
    part = _csv(tmp_path / "slow.csv", np.concatenate([_eq9(xi, w0u), slow]))
    rc, _, err = _run(capsys, part, "--out", tmp_path / "o1", *FAST)
    assert rc == 0 and "20 overdamped roots on the + branch" in err and "0 on the - branch" in err
    rep = json.loads((tmp_path / "o1" / "report.json").read_text())
    assert any("+ branch" in w for w in rep["warnings"])
    full = _csv(tmp_path / "full.csv", np.concatenate([_eq9(xi, w0u), slow, fast]))
    rc, _, err = _run(capsys, full, "--out", tmp_path / "o2", *FAST)
    assert rc == 0 and "branch" not in err
    got = np.sort(np.genfromtxt(tmp_path / "o2" / "modes.csv", delimiter=",", names=True,
                                dtype=None, encoding="utf-8")["omega0"])
    got = got[np.isfinite(got)]
    np.testing.assert_allclose(got, np.sort(np.concatenate([w0u, w0o])), rtol=1e-10)
