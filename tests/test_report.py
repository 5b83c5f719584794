"""Report writers: units for people, JSON/CSV exactness, Markdown/HTML content, summary."""

from __future__ import annotations

import base64
import json
import math
import re

import numpy as np
import pandas as pd
import pytest

from invert.common.files import write_text
from invert.common.jsonio import dumps_json, jsonable
from invert.common.units import DisplayUnits
from invert.io.columns import DOS_COLUMNS, MODES_COLUMNS
from invert.report import (
    SCHEMA,
    build_report,
    format_summary,
    render_html,
    render_markdown,
    table_csv,
    xi_text,
)

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def test_cyclic_khz_display_obeys_the_papers_circle():
    """With f in kHz and 2πξ in ms, Eq. 11 reads |f + i/(2πξ)| = 1/(2πξ) (paper, Fig. 1)."""
    u = DisplayUnits.from_input("kHz", "f")
    xi = 3.7e-5  # s
    theta = np.linspace(-np.pi / 2, np.pi / 2, 11)
    omega = -1j / xi + (1.0 / xi) * np.exp(1j * theta)  # on |ω + i/ξ| = 1/ξ, rad/s
    f = omega / (2 * np.pi * 1e3)  # kHz, computed independently of DisplayUnits
    two_pi_xi_ms = 2 * np.pi * xi * 1e3
    np.testing.assert_allclose(np.abs(f + 1j / two_pi_xi_ms), 1 / two_pi_xi_ms, rtol=1e-12)
    np.testing.assert_allclose(u.freq(omega), f, rtol=1e-15)
    assert u.xi(xi) == pytest.approx(two_pi_xi_ms, rel=1e-15)
    assert (u.xi_symbol, u.xi_unit, u.freq_unit, u.freq_symbol) == ("2πξ", "ms", "kHz", "f")


@pytest.mark.parametrize(("unit", "quantity", "per_rad_s", "xi_per_s", "xi_unit"), [
    ("Hz", "f", 1 / (2 * np.pi), 2 * np.pi, "s"),
    ("MHz", "f", 1 / (2 * np.pi * 1e6), 2 * np.pi * 1e6, "µs"),
    ("rad/s", None, 1.0, 1.0, "s"),
    ("rad/s", "f", 1.0, 1.0, "s"),  # rad/s is always angular
])
def test_display_unit_factors(unit, quantity, per_rad_s, xi_per_s, xi_unit):
    u = DisplayUnits.from_input(unit, quantity)
    assert u.freq_factor == pytest.approx(per_rad_s, rel=1e-15)
    assert u.xi_factor == pytest.approx(xi_per_s, rel=1e-15)
    assert u.xi_unit == xi_unit
    # ΔB̃ has the unit of ω²
    assert u.db_factor == pytest.approx(per_rad_s**2, rel=1e-15)


def test_display_units_reject_unknown():
    with pytest.raises(ValueError, match="unit"):
        DisplayUnits.from_input("furlongs", "f")
    with pytest.raises(ValueError, match="quantity"):
        DisplayUnits.from_input("kHz", "period")


def test_jsonable_keeps_order_and_maps_nonfinite_to_null():
    obj = {"b": np.float64(np.nan), "a": [np.int64(3), np.inf, (1.5, -np.inf)],
           "c": np.array([0.1, 2.0]), "d": np.bool_(True), "e": 1 + 2j}
    out = jsonable(obj)
    assert list(out) == ["b", "a", "c", "d", "e"]
    assert out == {"b": None, "a": [3, None, [1.5, None]], "c": [0.1, 2.0], "d": True,
                   "e": [1.0, 2.0]}
    assert type(out["a"][0]) is int and type(out["d"]) is bool


def test_dumps_json_round_trips_floats_exactly():
    rng = np.random.default_rng(5)
    xs = rng.standard_normal(200) * 10.0 ** rng.integers(-30, 30, 200)
    back = json.loads(dumps_json({"x": xs}))["x"]
    assert back == xs.tolist()  # bit-identical: repr precision


def test_build_report_shape_and_key_order():
    rep = build_report([{"name": "a"}], inputs=[{"path": "p.csv"}], settings={"seed": 0},
                       software={"name": "granular-dos"}, collapse=None, warnings=["w"],
                       created="2020-01-01T00:00:00+00:00")
    assert list(rep) == ["schema", "software", "created", "inputs", "settings", "datasets",
                         "collapse", "warnings"]
    assert rep["schema"] == SCHEMA == "granular-dos/report/1"


def test_table_csv_is_exact_with_empty_nan_and_contract_columns_first():
    rng = np.random.default_rng(1)
    n = 7
    df = pd.DataFrame({c: rng.standard_normal(n) * 1e4 for c in MODES_COLUMNS})
    df["dataset"] = "a"
    df["row"] = np.arange(1, n + 1)
    df["class"] = "underdamped"
    df["branch"] = ""
    df["mode_flags"] = ""
    df.loc[2, "omega0"] = np.nan
    df.insert(0, "extra", 1.0)
    text = table_csv(df, MODES_COLUMNS)
    header = text.splitlines()[0].split(",")
    assert header == [*MODES_COLUMNS, "extra"]
    back = pd.read_csv(pd.io.common.StringIO(text), keep_default_na=True)
    for c in ("re", "im", "dB_nn", "omega0"):
        np.testing.assert_array_equal(back[c].to_numpy(), df[c].to_numpy())
    row3 = text.splitlines()[3].split(",")
    assert row3[header.index("omega0")] == ""
    with pytest.raises(KeyError, match="density_err"):
        table_csv(df, DOS_COLUMNS)


def test_write_text_leaves_no_temp_file(tmp_path):
    p = write_text(tmp_path / "a.txt", "héllo\n")
    assert p.read_text(encoding="utf-8") == "héllo\n"
    assert sorted(x.name for x in tmp_path.iterdir()) == ["a.txt"]


def _dataset(name, xi, consistent=False):
    est = {"value": xi, "stderr": xi * 1e-3, "ci68": [xi * 0.999, xi * 1.001],
           "ci95": [xi * 0.998, xi * 1.002], "estimator": "wls", "unit": "s", "n_modes": 9}
    rob = dict(est, estimator="robust", value=xi * 1.01, ci68=[xi * 1.0, xi * 1.02])
    return {"name": name, "n_modes": 12,
            "counts": {"underdamped": 9, "overdamped": 2, "zero": 1},
            "xi": est, "xi_estimators": {"wls": est, "robust": rob},
            "rayleigh": {"alpha": 3.0, "alpha_err": 0.5, "beta": xi, "beta_err": 1e-9},
            "proportional_damping": {"consistent": consistent,
                                     "reason": "Rayleigh alpha is 6.0 sigma from 0"}}


def _table(n=4):
    return pd.DataFrame({
        "dataset": ["<a&b>"] * n, "row": np.arange(1, n + 1),
        "re": np.linspace(1e3, 4e3, n), "im": -np.linspace(1, 4, n), "class": "underdamped",
        "branch": "", "omega0": np.linspace(1e3, 4e3, n), "omega0_err": np.nan,
        "delta_theta": 1e-3, "dB_nn": 10.0, "dB_nn_err": 1.0, "dB_nn_lo": -5e4,
        "dB_nn_hi": 5e4, "mode_flags": "no_sigma"})


def _report():
    return build_report([_dataset("<a&b>", 3.2e-5), _dataset("lvl2", 6.4e-5, True)],
                        inputs=[{"path": "in.csv", "sha256": "ab" * 32, "unit": "kHz",
                                 "quantity": "f", "convention": "exp(-iwt)", "n_rows": 24}],
                        settings={"estimator": "auto", "seed": 0}, software={"name": "g"},
                        collapse={"ks": 0.125, "pair": ["<a&b>", "lvl2"]},
                        warnings=["2 mirrored modes"], created="now")


def test_summary_gives_xi_in_the_papers_units_counts_and_verdict():
    u = DisplayUnits.from_input("kHz", "f")
    text = format_summary(_report(), u, out="outdir", written=["report.json"])
    two_pi_xi_ms = 2 * np.pi * 3.2e-5 * 1e3  # 0.2011 ms, computed here independently
    assert f"{two_pi_xi_ms:.4g}"[:5] in text
    assert "9 underdamped, 2 overdamped, 1 zero" in text
    assert "NOT consistent — Rayleigh alpha is 6.0 sigma from 0" in text
    assert "wls*" in text and "robust " in text  # recommended one marked
    assert "0.125" in text and "outdir/" in text
    lines = text.splitlines()
    assert len(lines) <= 1 + 2 * 5 + 2 and max(map(len, lines)) <= 100  # compact


def test_xi_text_interval_digits_resolve_the_interval():
    u = DisplayUnits.from_input("kHz", "f")
    s = xi_text({"value": 1e-4, "ci68": [0.99999e-4, 1.00001e-4]}, u)
    v, lo, hi = (float(x) for x in re.findall(r"[-\d.e]+", s))
    assert lo < v < hi


def test_html_is_self_contained_with_figures_and_numbers():
    u = DisplayUnits.from_input("kHz", "f")
    png = PNG_SIGNATURE + b"fake"
    page = render_html(_report(), _table(), u, {"complex_plane": png,
                                                "dos": "<?xml ?><svg xmlns='x'></svg>"})
    assert page.startswith("<!DOCTYPE html>")
    assert not re.search(r"""(src|href)=["']?(https?:)?//""", page)  # no external resources
    b64 = re.findall(r"data:image/png;base64,([A-Za-z0-9+/=]+)", page)
    assert len(b64) == 1 and base64.b64decode(b64[0]) == png
    assert "<svg xmlns='x'></svg>" in page and "<?xml" not in page
    assert "&lt;a&amp;b&gt;" in page and "<a&b>" not in page  # names escaped
    assert f"{2 * np.pi * 6.4e-5 * 1e3:.4g}"[:5] in page
    assert "NOT consistent" in page and "2 mirrored modes" in page
    assert page.count("<tr>") >= 4 + 2  # the per-mode table is there


def test_markdown_tables_are_rectangular_and_reference_figures():
    u = DisplayUnits.from_input("kHz", "f")
    md = render_markdown(_report(), _table(), u, {"dos": "dos.png"})
    assert "![dos](dos.png)" in md
    for block in re.findall(r"((?:^\|.*\|$\n?)+)", md, flags=re.M):
        counts = {len(re.findall(r"(?<!\\)\|", line)) for line in block.strip().splitlines()}
        assert len(counts) == 1, block
    assert "Re f (kHz)" in md and "2πξ [68 %] (ms)" in md
    assert math.isclose(float(re.search(r"\| 1 \| underdamped \|  \| ([\d.]+)", md).group(1)),
                        1e3 / (2 * np.pi * 1e3), rel_tol=1e-6)


def test_untested_verdict_reads_not_tested_not_consistent():
    """Two modes allow a ξ but no diagnostic: the summary must not claim consistency."""
    from invert.analysis import analyze
    from invert.modes import ModeSet

    xi = 0.02
    omega0 = np.array([3.0, 7.0])
    omega = omega0 * np.sqrt(1 - (xi * omega0 / 2) ** 2) - 0.5j * xi * omega0**2  # Eq. 9
    ds = analyze(ModeSet.from_omega(omega), n_boot=0).to_dict()["datasets"][0]
    assert ds["proportional_damping"]["tested"] is False
    text = format_summary({"datasets": [ds], "inputs": []},
                          DisplayUnits.from_input("rad/s", "omega"), out="o", written=[])
    assert "not tested" in text and "— NOT TESTED" in text
    assert "consistent —" not in text
