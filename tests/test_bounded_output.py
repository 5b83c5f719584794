"""Output stays bounded whatever the input's size (issue 15, "Bounded output").

Before: a 10 MB cell was echoed whole in the one-line error (a 10⁷-character
stderr line), a file with no line break failed with exit 1 and a message
without the file name, and every mode went into report.md/report.html.
"""

from __future__ import annotations

import numpy as np

import invert.report.pages
from invert.cli.invert import main


def _good(path, n=30):
    w0 = np.linspace(1e3, 8e3, n)
    xi = 1e-4
    w = np.sqrt(w0 ** 2 - (xi * w0 ** 2 / 2) ** 2) - 0.5j * xi * w0 ** 2
    path.write_text("re,im\n" + "".join(f"{z.real!r},{z.imag!r}\n" for z in w.tolist()))
    return path


def test_a_huge_cell_is_echoed_cut(tmp_path, capsys):
    src = tmp_path / "big.csv"
    src.write_text("re,im\n1.0,-" + "9" * 10_000_000 + "x\n")
    assert main([str(src), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and len(err) < 300, len(err)
    assert "big.csv, row 1, column 'im'" in err and "…" in err
    assert not (tmp_path / "o").exists()


def test_a_file_without_line_breaks_names_the_file(tmp_path, capsys):
    src = tmp_path / "one-line.csv"
    src.write_text("re,im" + ",1.0" * 1_000_000)
    assert main([str(src), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"granular-dos invert: error: {src}, line 1: longer than ")
    assert err.count("\n") == 1 and len(err) < 300


def test_reports_beyond_the_row_limit_point_to_modes_csv(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(invert.report.pages, "REPORT_MAX_ROWS", 10)
    src = _good(tmp_path / "m.csv", n=30)
    assert main([str(src), "--out", str(tmp_path / "o"), "--n-boot", "0",
                 "--format", "md,html,csv"]) == 0, capsys.readouterr().err
    for name in ("report.md", "report.html"):
        text = (tmp_path / "o" / name).read_text()
        assert "30 modes: more than the 10 rows a report shows" in text and "modes.csv" in text
        assert "Δθ (rad)" not in text                      # the per-mode table's header
    assert len((tmp_path / "o" / "modes.csv").read_text().splitlines()) == 31
