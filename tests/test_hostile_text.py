"""Hostile user text (dataset names, file names) is inert in every output and on stderr.

Issue 15 measured before invert.common.text: raw HTML and ``[x](javascript:…)``
in report.md, a newline in a name injecting a Markdown heading, a cell starting
with ``=`` written as is to modes.csv, ``$…$`` in a name failing mathtext
(exit 1), ANSI escapes reaching the terminal raw, warnings with source paths
on stderr. Each assertion fails on that code.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from invert.cli.invert import main
from invert.common.text import csv_cell, error_line, md_escape, plain_text

HOSTILE = {
    "html": "<script>alert(1)</script>",
    "link": "[click](javascript:alert(1))",
    "formula": "=HYPERLINK(\"http://x\",\"y\")",
    "dde": "@SUM(1+1)*cmd|' /C calc'!A0",
    "math": "$\\undefinedcommand{1}$ and $x",
    "ansi": "\x1b[31mred\x1b[0m",
}


def _eq9(xi: float, w0: np.ndarray) -> np.ndarray:
    return np.sqrt(w0 ** 2 - (xi * w0 ** 2 / 2) ** 2) - 0.5j * xi * w0 ** 2


def _hostile_csv(path: Path) -> Path:
    rows = []
    for k, name in enumerate(HOSTILE.values()):
        w = _eq9(1e-4 * (1 + 0.1 * k), np.linspace(1e3, 8e3, 20))
        rows += [{"dataset": name, "re": float(z.real), "im": float(z.imag)} for z in w]
    pd.DataFrame(rows).to_csv(path, index=False)
    return path


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    import contextlib
    import io

    tmp = tmp_path_factory.mktemp("hostile")
    src = _hostile_csv(tmp / "in.csv")
    out = tmp / "out"
    o, e = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(o), contextlib.redirect_stderr(e):
        rc = main([str(src), "--out", str(out), "--n-boot", "0"])
    return rc, o.getvalue(), e.getvalue(), out


def test_the_run_succeeds_and_the_terminal_gets_no_control_characters(run):
    rc, stdout, stderr, _ = run
    assert rc == 0, stderr
    assert "\x1b" not in stdout and "\x1b" not in stderr
    assert not re.search(r"\.py:\d+: \w*Warning", stderr), stderr     # no source paths


def test_markdown_carries_no_html_no_link_no_injected_heading(run):
    md = (run[3] / "report.md").read_text()
    assert not re.search(r"(?<!\\)<", md)                # no raw HTML tag can open
    assert not re.search(r"(?<!\\)\]\(javascript:", md)   # no link
    assert "\\<script\\>" in md                        # shown, escaped
    assert "\x1b" not in md


def test_html_escapes_every_name(run):
    page = (run[3] / "report.html").read_text()
    assert "<script>alert" not in page and "&lt;script&gt;alert(1)&lt;/script&gt;" in page
    assert "\x1b" not in page


def test_modes_csv_neutralises_formulas_and_keeps_numbers(run):
    text = (run[3] / "modes.csv").read_text()
    m = pd.read_csv(run[3] / "modes.csv", keep_default_na=False)
    assert set(m["dataset"]) >= {"'" + HOSTILE["formula"], "'" + HOSTILE["dde"]}
    assert not re.search(r"(^|,)[=@]", text, flags=re.M)
    assert set(m["branch"]) <= {"", "+", "-"}          # the lone signs stay as they are
    assert np.issubdtype(m["omega0"].dtype, np.floating)


def test_a_newline_in_a_file_name_injects_no_heading(tmp_path, capsys):
    src = tmp_path / "a\n# injected heading.csv"
    w = _eq9(1e-4, np.linspace(1e3, 1.5e4, 20))
    src.write_text("re,im\n" + "".join(f"{z.real!r},{z.imag!r}\n" for z in w.tolist()))
    assert main([str(src), "--out", str(tmp_path / "o"), "--n-boot", "0",
                 "--format", "md,png"]) == 0
    md = (tmp_path / "o" / "report.md").read_text()
    assert not re.search(r"^# injected", md, flags=re.M)
    assert "a \\# injected heading" in md
    out = capsys.readouterr().out
    assert "a # injected heading: 20 modes" in out        # one line on the terminal


def test_the_helpers():
    assert md_escape("a|b\n# c") == "a\\|b \\# c"
    assert md_escape("[x](javascript:y)") == "\\[x\\](javascript:y)"
    assert csv_cell("=1+1") == "'=1+1" and csv_cell("-1.5e3") == "-1.5e3"
    assert csv_cell("-") == "-" and csv_cell("+cmd") == "'+cmd" and csv_cell(3.0) == 3.0
    assert plain_text("$x$") == "\\$x\\$" and plain_text("a\x1bb") == "a\ufffdb"
    long = error_line("f.csv, row 1: '" + "x" * 10 ** 6 + "' is not a number")
    assert len(long) < 200 and long.endswith("…' is not a number")


def test_a_long_name_gives_one_warning_a_user_can_act_on(tmp_path, capsys):
    # before: matplotlib's "constrained_layout not applied because axes sizes collapsed to
    # zero" with its source path and line, several times
    w = _eq9(1e-4, np.linspace(1e3, 8e3, 12))
    src = tmp_path / "long.csv"
    src.write_text("dataset,re,im\n" + "".join(f"{'n' * 300},{z.real!r},{z.imag!r}\n"
                                               for z in w.tolist()))
    assert main([str(src), "--out", str(tmp_path / "o"), "--n-boot", "0", "-q",
                 "--format", "png"]) == 0
    err = capsys.readouterr().err
    lines = [x for x in err.splitlines() if "figures:" in x]
    assert len(lines) == 1 and "the longest name 300 characters" in lines[0], err
    assert not re.search(r"\.py:\d+", err) and "collapsed" not in err
