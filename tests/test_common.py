"""The shared layer invert.common and the command layer's one error handler."""

from __future__ import annotations

import json
import math

import matplotlib

matplotlib.use("Agg")
import matplotlib.image as mpimg  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from invert.cli.common import guarded, parse_formats  # noqa: E402
from invert.common.errors import InputError, OutputError, UsageError  # noqa: E402
from invert.common.figure_files import figure_bytes, save_figure  # noqa: E402
from invert.common.files import file_sha256, write_csv  # noqa: E402
from invert.common.jsonio import dumps_json, jsonable  # noqa: E402
from invert.common.units import KHZ, DisplayUnits, frequency_factor, xi_seconds  # noqa: E402


def test_units_agree_with_each_other():
    """f in kHz -> ω in rad/s is 2π·10³ everywhere: the reader's factor, KHZ, the display."""
    assert frequency_factor("kHz", "f") == KHZ == 2 * math.pi * 1e3
    u = DisplayUnits.from_input("khz", None)
    assert (u.unit, u.quantity) == ("kHz", "f") and math.isclose(u.freq_factor * KHZ, 1.0)
    # ξ = 2πξ_ms / (2π·10³): the paper's 2πξ = 0.2 ms is ξ = 3.183e-5 s
    assert xi_seconds(0.2, "2pi-ms")[0] == pytest.approx(0.2e-3 / (2 * math.pi), rel=1e-15)
    assert DisplayUnits.from_input("mrad/s", None).unit == "Mrad/s"


def test_jsonable_one_way_for_every_output():
    doc = {"z": 1 - 2j, "a": np.arange(3), "x": np.float32(0.5), "nan": float("nan"),
           "b": np.bool_(True), "t": (1, np.int64(2))}
    assert jsonable(doc) == {"z": [1.0, -2.0], "a": [0, 1, 2], "x": 0.5, "nan": None,
                             "b": True, "t": [1, 2]}
    xs = [0.1 + 0.2, 1e-300, 2.0 ** 0.5]
    assert json.loads(dumps_json({"x": xs}))["x"] == xs        # repr precision: exact


def test_write_csv_and_its_hash(tmp_path):
    import hashlib

    import pandas as pd

    path = write_csv(tmp_path / "t.csv", pd.DataFrame({"a": [1, 2]}), header_lines=["# u: x"])
    text = "# u: x\na\n1\n2\n"
    assert path.read_text() == text
    assert file_sha256(path) == hashlib.sha256(text.encode()).hexdigest()
    assert [p.name for p in tmp_path.iterdir()] == ["t.csv"]       # no temporary left


def test_save_figure_both_kinds(tmp_path):
    fig = plt.figure(figsize=(4, 3))
    fig.add_subplot().plot([0, 1], [1, 0])
    quick = save_figure(fig, tmp_path / "q.png", reproducible=False, dpi=50, close=True)
    assert mpimg.imread(quick).shape[:2] == (3 * 50, 4 * 50)     # figsize × dpi pixels
    assert not plt.fignum_exists(fig.number)                       # closed
    fig2 = plt.figure(figsize=(4, 3))
    fig2.add_subplot().plot([0, 1], [1, 0])
    rep = save_figure(fig2, tmp_path / "r.png")
    assert rep.read_bytes() == figure_bytes(fig2, "png")            # the same bytes each time
    assert b"Software" not in rep.read_bytes()                      # no software stamp
    assert mpimg.imread(rep).shape[:2] == (3 * 150, 4 * 150)       # the reports' 150 dpi
    plt.close(fig2)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["q.png", "r.png"]


def test_parse_formats():
    assert parse_formats(None) == ("json", "csv", "md", "html", "png")
    assert parse_formats(["SVG,json", ".png"]) == ("json", "png", "svg")
    with pytest.raises(UsageError, match="unknown format 'all'"):
        parse_formats(["all"])


@pytest.mark.parametrize("exc, status, head", [
    (UsageError("--bins: must be > 0"), 2, "prog: error: --bins: must be > 0"),
    (OutputError("--out: x is a file"), 2, "prog: error: --out: x is a file"),
    (InputError("not a number", file="a.csv", row=3, column="re"), 2,
     "prog: error: a.csv, row 3, column 're': not a number"),
    (RuntimeError("disk\non fire"), 1,
     "prog: failed: RuntimeError: disk on fire (run with --verbose for details)"),
])
def test_the_one_error_handler(capsys, exc, status, head):
    def run() -> int:
        raise exc

    assert guarded("prog", run) == status
    err = capsys.readouterr().err
    assert err == head + "\n"                                      # one line, no traceback
