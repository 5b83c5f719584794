"""Reports of an inversion: report.json, modes.csv, dos.csv, report.md, report.html, summary.

Machine-readable files (``report.json``, ``modes.csv``, ``dos.csv``) are in SI
units and the e^{-iωt} convention (DESIGN.md, "Files a program reads");
human-readable ones (Markdown, HTML, the terminal summary) are in the input's
units: with cyclic frequency f in kHz, ξ is quoted as 2πξ in ms, so that the
circle of Eq. 11 of Johnson, Hu & Makse, PRE 91, 062208 (2015) reads
|f + i/(2πξ)| = 1/(2πξ).

Everything here works on plain data: the report dict (what ``report.json``
holds) and the per-mode and DOS tables; no fitting happens in this module.
"""

from __future__ import annotations

import base64
import math
import os
import textwrap
from collections.abc import Mapping, Sequence
from typing import Any

import pandas as pd

from invert.common.jsonio import jsonable
from invert.common.render import CSS, digits_for, fmt, html_table, interval_text, md_table
from invert.common.text import clean, csv_cell, html_escape, md_escape
from invert.common.units import DisplayUnits

SCHEMA = "granular-dos/report/1"

#: Columns of modes.csv and dos.csv, in order (DESIGN.md).
MODES_COLUMNS = ("dataset", "row", "mode_id", "re", "im", "class", "branch", "omega0",
                 "omega0_err", "delta_theta", "dB_nn", "dB_nn_err", "dB_nn_lo", "dB_nn_hi",
                 "mode_flags")
DOS_COLUMNS = ("dataset", "part", "omega0_lo", "omega0_hi", "count", "density", "density_err",
               "density_lo", "density_hi")

def build_report(
    datasets: Sequence[Mapping[str, Any]],
    *,
    inputs: Sequence[Mapping[str, Any]],
    settings: Mapping[str, Any],
    software: Mapping[str, Any],
    collapse: Any = None,
    warnings: Sequence[str] = (),
    created: str = "",
    joint: Any = None,
    mode_ids: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """The report.json dict, in its stable key order (all numbers SI).

    Parameters
    ----------
    datasets : sequence of dict
        One entry per dataset (``Analysis.to_dict()``): name, n_modes, counts,
        xi (s), xi_estimators, rayleigh, proportional_damping, ...
    inputs : sequence of dict
        One entry per input file: path, sha256, unit, quantity, convention, ...
    settings : dict
        Estimator, bins, seed, n_boot, ... as used.
    software : dict
        Name and versions.
    collapse : dict or None
        Largest pairwise KS distance between the datasets' ω0 (None for one dataset).
    warnings : sequence of str
        Warnings raised while reading and analysing.
    created : str
        ISO 8601 timestamp; the only entry that differs between identical runs.
    joint : dict or None
        ``--joint``: the collapse test over every pair of levels and the label
        of the joint DOS (:func:`invert.joint.joint_summary`).
    mode_ids : dict, optional
        ``{"dataset": [...], "row": [...], "mode_id": [...]}``: the input's ``mode_id`` of
        every row of modes.csv (in its order), written as ``"modes"`` when any is given.

    Returns
    -------
    dict
    """
    extra = {}
    if mode_ids is not None and any(v is not None for v in mode_ids.get("mode_id", [])):
        extra["modes"] = {"file": "modes.csv", "order": "the rows of modes.csv",
                          **{k: list(v) for k, v in mode_ids.items()}}
    return jsonable({
        "schema": SCHEMA,
        "software": dict(software),
        "created": created,
        "inputs": list(inputs),
        "settings": dict(settings),
        "datasets": list(datasets),
        "collapse": collapse,
        **({"joint": joint} if joint else {}),
        "warnings": list(warnings),
        **extra,
    })


def read_modes_table(path: str | os.PathLike) -> pd.DataFrame:
    """Read a ``modes.csv`` back (any version): the flag words are in ``mode_flags``.

    Files written before 0.2 call that column ``flags`` (an attribute pandas' DataFrame
    shadows); it is renamed on reading.

    Parameters
    ----------
    path : path-like
        A ``modes.csv`` written by ``granular-dos invert`` (SI units).

    Returns
    -------
    pandas.DataFrame
        Its columns (:data:`MODES_COLUMNS`; ``mode_id`` as text).
    """
    df = pd.read_csv(path, dtype={"mode_id": str, "dataset": str}, keep_default_na=False,
                     na_values=[""])
    if "flags" in df.columns and "mode_flags" not in df.columns:
        df = df.rename(columns={"flags": "mode_flags"})
    return df


def table_csv(df: pd.DataFrame, columns: Sequence[str]) -> str:
    """CSV text of ``df`` with ``columns`` first (in order), then any others.

    Floats are written at repr precision (they read back bit-identical);
    NaN and None are empty fields.

    Parameters
    ----------
    df : DataFrame
        The table (SI units).
    columns : sequence of str
        Required leading columns; a missing one raises KeyError.

    Returns
    -------
    str
    """
    missing = [c for c in columns if c not in df.columns]
    if missing:
        raise KeyError(f"table lacks columns {missing}")
    order = list(columns) + [c for c in df.columns if c not in columns]
    out = df.loc[:, order].copy()
    for c in out.columns:
        if pd.api.types.is_float_dtype(out[c]):
            out[c] = [("" if not math.isfinite(v) else repr(float(v))) for v in out[c]]
        elif out[c].dtype == object:     # text cells: no spreadsheet formulas (OWASP)
            out[c] = [csv_cell(v) for v in out[c]]
    return out.to_csv(index=False, na_rep="", lineterminator="\n")


# --------------------------------------------------------------------------- numbers for people


def xi_text(est: Mapping[str, Any] | None, units: DisplayUnits, *, ci: str = "ci68") -> str:
    """``0.2112 [0.2104, 0.2120]`` — ξ as 2πξ (or ξ) in the input's time unit.

    Parameters
    ----------
    est : dict
        A report ``xi`` entry (value, ci68, ci95 in s).
    units : DisplayUnits
        The input's units.
    ci : {"ci68", "ci95"}
        Which interval to show.
    """
    if not est:
        return "–"
    v = est.get("value")
    lo, hi = (est.get(ci) or [None, None])[:2]
    if v is None:
        return "–"
    f = units.xi_factor
    if lo is None or hi is None:
        return fmt(v * f)
    return interval_text(v * f, lo * f, hi * f)


def _xi_si_text(est: Mapping[str, Any]) -> str:
    v = est.get("value")
    lo, hi = (est.get("ci68") or [None, None])[:2]
    d = digits_for(v, lo, hi) if lo is not None and hi is not None else 4
    return f"{fmt(v, d)} s"


def _counts(ds: Mapping[str, Any]) -> tuple[int, int, int]:
    c = ds.get("counts") or {}
    return int(c.get("underdamped", 0)), int(c.get("overdamped", 0)), int(c.get("zero", 0))


_NUM = r"([-+]?(?:\d+\.?\d*|\.\d+)(?:e[-+]?\d+)?)"


def localise_reason(text: str, units: DisplayUnits) -> str:
    """A verdict's reason (written in SI by :mod:`invert.circle`) in the input's units.

    With cyclic input in kHz: the Rayleigh fit −2 Im ω = α + β|ω|² reads
    −2 Im f = α/2π + 2πβ|f|², so α is shown as α/2π in kHz and β as 2πβ in ms (as ξ);
    free-circle offsets in rad/s as frequencies in kHz (the f plane); the slope of ξ_n
    with |ω| (s²) as d(2πξ_n)/d|f| in ms/kHz. Angular input in rad/s is left as it is.

    Parameters
    ----------
    text : str
        The reason, SI.
    units : DisplayUnits
        The input's units.

    Returns
    -------
    str
    """
    import re

    if units.freq_factor == 1.0 and units.xi_factor == 1.0:
        return text
    ff, fx, fu, tu = units.freq_factor, units.xi_factor, units.freq_unit, units.xi_unit
    sym = "α/2π" if units.cyclic else "α"
    bsym = units.xi_symbol.replace("ξ", "β")

    def freq(m: re.Match) -> str:
        return f"{float(m.group(1)) * ff:.4g} ± {float(m.group(2)) * ff:.2g} {fu}"

    text = re.sub(r"α = " + _NUM + r" ± " + _NUM + r" 1/s",
                  lambda m: f"{sym} = {float(m.group(1)) * ff:.4g} ± "
                            f"{float(m.group(2)) * ff:.2g} {fu}", text)
    text = re.sub(r"\(β = " + _NUM + r" s\)",
                  lambda m: f"({bsym} = {float(m.group(1)) * fx:.4g} {tu})", text)
    text = re.sub(_NUM + r" ± " + _NUM + r" rad/s", freq, text)
    text = re.sub(r"slope " + _NUM + r" ± " + _NUM + r" s²",
                  lambda m: f"slope {float(m.group(1)) * fx / ff:.4g} ± "
                            f"{float(m.group(2)) * fx / ff:.2g} {tu}/{fu}", text)
    return text


def _verdict(ds: Mapping[str, Any], units: DisplayUnits | None = None) -> tuple[str, str]:
    p = ds.get("proportional_damping") or {}
    consistent = p.get("consistent")
    reason = str(p.get("reason", ""))
    if units is not None:
        reason = localise_reason(reason, units)
    if p.get("tested") is False:
        return "not tested", reason
    word = {True: "consistent", False: "NOT consistent", None: "undecided"}.get(consistent,
                                                                               "undecided")
    return word, reason


def _joint_text(report: Mapping[str, Any]) -> str:
    """The --joint verdict in one sentence ("" without --joint)."""
    j = report.get("joint")
    if not j:
        return ""
    return (f"Levels inverted together ({len(j.get('levels', []))}): {j.get('verdict', '')}; "
            f"the joint DOS (mean of the levels' DOS) is dataset '{j.get('label')}' of dos.csv")


def _joint_rows(report: Mapping[str, Any]) -> list[list[str]]:
    return [[" vs ".join(map(str, q.get("pair", []))), fmt(q.get("ks"), 3),
             fmt(q.get("pvalue"), 2)] for q in (report.get("joint") or {}).get("pairs", [])]


def _collapse_text(collapse: Any, units: DisplayUnits) -> str:
    if not collapse:
        return ""
    if isinstance(collapse, Mapping):
        ks = collapse.get("ks", collapse.get("ks_distance", collapse.get("value")))
        pair = collapse.get("pair") or collapse.get("datasets")
        part = collapse.get("part")
        text = ("largest pairwise Kolmogorov–Smirnov distance between the datasets' ω0: "
                f"{fmt(ks, 3)}")
        if pair:
            text += f" ({' vs '.join(str(p) for p in pair)})"
        if part:
            text += f", {part} modes"
        return text
    return f"largest pairwise Kolmogorov–Smirnov distance between the datasets' ω0: {fmt(collapse)}"


def format_summary(report: Mapping[str, Any], units: DisplayUnits, *, out: str = "",
                   written: Sequence[str] = ()) -> str:
    """The compact terminal summary.

    Parameters
    ----------
    report : dict
        The report.json dict (SI).
    units : DisplayUnits
        Units of the input, for ξ (2πξ in ms beside kHz).
    out : str
        The output folder, named in the last line.
    written : sequence of str
        File names written there.

    Returns
    -------
    str
        Lines ending in ``\\n``: per dataset the counts by class, ξ with its
        68 % interval from every estimator (recommended one marked ``*``), and
        the verdict on proportional damping.
    """
    ds_list = report.get("datasets", [])
    inputs = report.get("inputs", [])
    sym = f"{units.xi_symbol} ({units.xi_unit})"
    lines = textwrap.wrap(f"granular-dos invert: {len(inputs)} file(s), {len(ds_list)} "
                          f"dataset(s); {units.freq_symbol} in {units.freq_unit}; {sym} "
                          "[68 % interval], * = recommended (circle, Eq. 17), † = used for "
                          "Eq. 25 (overdamped DOS)", width=100, subsequent_indent="    ")
    for ds in ds_list:
        under, over, zero = _counts(ds)
        lines.append(f"{clean(ds.get('name'))}: {ds.get('n_modes', under + over + zero)} modes "
                     f"({under} underdamped, {over} overdamped, {zero} zero)")
        rec = ds.get("xi") or {}
        ests = dict(ds.get("xi_estimators") or {})
        rec_name = rec.get("estimator")
        if rec_name not in ests:
            ests = {rec_name: rec, **ests}
        branch_name = ds.get("branch_estimator") or rec_name
        width = max(len(str(n)) for n in ests) + 2
        for k, (name, est) in enumerate(ests.items()):
            mark = ("*" if name == rec_name else "") + ("†" if name == branch_name else "")
            head = f"  {sym}" if k == 0 else " " * (len(sym) + 2)
            lines.append(f"{head}  {str(name) + mark:<{width}} {xi_text(est, units)}")
        word, reason = _verdict(ds, units)
        first = reason.split(";")[0].strip()
        more = " (…; all reasons in report.md)" if first != reason.strip() else ""
        text = f"  proportional damping: {word}" + (f" — {first}{more}" if first else "")
        lines += textwrap.wrap(text, width=100, subsequent_indent="    ")
    col = _collapse_text(report.get("collapse"), units)
    if col:
        lines += textwrap.wrap("DOS collapse: " + col, width=100, subsequent_indent="    ")
    if _joint_text(report):
        lines += textwrap.wrap(_joint_text(report), width=100, subsequent_indent="    ")
    if out:
        lines += textwrap.wrap(f"wrote {out}/: " + ", ".join(written), width=100,
                               subsequent_indent="    ")
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------- tables for people


def _xi_rows(ds: Mapping[str, Any], units: DisplayUnits) -> list[list[str]]:
    rows = []
    rec = ds.get("xi") or {}
    ests = dict(ds.get("xi_estimators") or {})
    if rec.get("estimator") not in ests:
        ests = {rec.get("estimator", "recommended"): rec, **ests}
    branch_name = ds.get("branch_estimator") or rec.get("estimator")
    for name, est in ests.items():
        mark = ", ".join(w for w, ok in (("circle, Eq. 17", name == rec.get("estimator")),
                                          ("Eq. 25, DOS", name == branch_name)) if ok)
        f = units.xi_factor
        stderr = est.get("stderr")
        rows.append([str(name), mark, xi_text(est, units, ci="ci68"),
                     xi_text(est, units, ci="ci95").split(" ", 1)[-1],
                     fmt(stderr * f if stderr is not None else None, 3),
                     _xi_si_text(est), str(est.get("n_modes", ""))])
    return rows


XI_HEADER = ("estimator", "used for", "{sym} [68 %] ({u})", "95 % ({u})", "1σ ({u})",
             "ξ (SI)", "modes used")


def _xi_header(units: DisplayUnits) -> list[str]:
    return [h.format(sym=units.xi_symbol, u=units.xi_unit) for h in XI_HEADER]


def _sig(x: Any) -> str:
    return f"{fmt(x, 3)} σ" if x is not None else "–"


def _diagnostic_rows(ds: Mapping[str, Any], units: DisplayUnits) -> list[list[str]]:
    """Rows (diagnostic, result) of the tests of the paper's proportional-damping assumption."""
    rows = []
    fx, sym, tu = units.xi_factor, units.xi_symbol, units.xi_unit
    r = ds.get("rayleigh") or {}
    if r:
        sig = r.get("alpha_significance", r.get("significance"))
        beta = r.get("beta")
        ff, fu = units.freq_factor, units.freq_unit
        a_sym = "α/2π" if units.cyclic else "α"
        b_sym = sym.replace("ξ", "β")
        alpha, a_err, b_err = r.get("alpha"), r.get("alpha_err"), r.get("beta_err")
        rows.append(["Rayleigh fit −2 Im ω = α + β|ω|² (α = 0 under the paper's circle)",
                     f"{a_sym} = {fmt(None if alpha is None else alpha * ff)} ± "
                     f"{fmt(None if a_err is None else a_err * ff, 2)} {fu} "
                     f"(|α|/σ = {fmt(sig, 3)}); {b_sym} = "
                     f"{fmt(None if beta is None else beta * fx)} ± "
                     f"{fmt(None if b_err is None else b_err * fx, 2)} {tu} "
                     f"(SI: α = {fmt(alpha)} 1/s, β = {fmt(beta)} s)"])
    fc = ds.get("free_circle") or {}
    if fc:
        bits = []
        off = fc.get("centre_offaxis_sigma", fc.get("centre_offset_sigma"))
        if off is not None:
            bits.append(f"centre off the imaginary axis by {_sig(off)}")
        org = fc.get("origin_offset_sigma")
        if org is not None:
            bits.append(f"origin off the circle by {_sig(org)}")
        xr = fc.get("xi_from_radius")
        if xr is not None:
            bits.append(f"{sym} from its radius {fmt(xr * fx)} {tu}")
        rows.append(["free circle fit (centre and radius free)", "; ".join(bits) or "–"])
    t = ds.get("trend") or {}
    if t:
        rel = t.get("relative_change")
        txt = (f"ξₙ changes by {fmt(100 * rel, 3)} % across the modes" if rel is not None
               else f"slope {fmt(t.get('slope'))} ± {fmt(t.get('slope_err'), 2)} s²")
        rows.append(["trend of ξₙ = −2 Im ω/|ω|² with |ω|",
                     f"{txt} (slope/σ = {fmt(t.get('significance'), 3)})"])
    return rows


def _modes_display(table: pd.DataFrame, units: DisplayUnits) -> tuple[list[str], list[list[str]]]:
    f = units.freq_factor
    s = units.freq_symbol
    u = units.freq_unit
    ids = "mode_id" in table.columns and table["mode_id"].notna().any()
    flag_col = "mode_flags" if "mode_flags" in table.columns else "flags"
    header = (["dataset", "row"] + (["mode_id"] if ids else [])
              + ["class", "branch", f"Re {s} ({u})", f"Im {s} ({u})", f"{s}0 ± 1σ ({u})",
                 "ω0 (rad/s, SI)", "Δθ (rad)", units.db_label + " ± 1σ", "flags"])
    rows = []
    for d in table.to_dict("records"):
        get = d.get
        rows.append([str(get("dataset", "")), str(get("row", ""))]
                    + ([_s(get("mode_id"))] if ids else [])
                    + [str(get("class", "")), _s(get("branch")),
                       fmt(_num(get("re")) * f, 7), fmt(_num(get("im")) * f, 7),
                       _pm(_num(get("omega0")) * f, _num(get("omega0_err")) * f, 7),
                       fmt(_num(get("omega0")), 7),
                       fmt(get("delta_theta"), 3),
                       _pm(_num(get("dB_nn")) * units.db_factor,
                           _num(get("dB_nn_err")) * units.db_factor, 3),
                       _s(get(flag_col)).replace(";", "; ")])
    return header, rows


def _pm(value: float, err: float, digits: int) -> str:
    """``1.234 ± 0.002``; the value alone without a finite σ; empty without a value."""
    if not math.isfinite(value):
        return ""
    if not math.isfinite(err):
        return fmt(value, digits)
    return f"{fmt(value, digits)} ± {fmt(err, 2)}"


def _num(x: Any) -> float:
    try:
        return float(x)
    except (TypeError, ValueError):
        return float("nan")


def _s(x: Any) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return ""
    return str(x)


FIGURE_CAPTIONS = {
    "complex_plane": "Measured complex frequencies, the fitted circle of Eq. 11 (band: 68 % "
                     "interval of ξ) and circles |ω| = const of Eq. 10 (dashed) for a few modes; "
                     "overdamped roots lie on the negative imaginary axis. Right: −Im on a "
                     "log scale, so that each damping level (and a handful of poles, with "
                     "their 1σ) can be read.",
    "dos": "Undamped density of states from the underdamped modes (Eq. 18), from the "
           "overdamped ones (Eq. 25, − branch) and their total, per dataset, with Poisson "
           "error bars; datasets of one medium should collapse (the paper's Figs. 2–4). "
           "With a few poles: each mode at its undamped frequency ± 1σ and the cumulative "
           "count. A cup shaken vertically sees only the modes that couple to vertical "
           "shaking: counts from a few poles are not the 3N-mode DOS of the grains.",
    "deviation": "Deviation from proportional damping ΔB̃ₙₙ (Eq. 17) against ω0, with the "
                 "largest values the method can deduce (dashed, the paper's Fig. 6).",
    "xi_per_mode": "Per-mode ξₙ = −2 Im ω/|ω|² against |ω| with the fitted ξ (line and 68 % "
                   "band) and the Rayleigh curve ξₙ = β + α/|ω|²; flat points mean "
                   "proportional damping.",
    "collapse": "--joint: the cumulative count of undamped modes (total DOS) of every level "
                "on top of each other with their mean (the joint DOS), and the Kolmogorov–"
                "Smirnov distance of every pair of levels (the paper's Fig. 4 collapse, "
                "tested).",
}


def _reading_rows(report: Mapping[str, Any]) -> tuple[list[str], list[list[str]]]:
    header = ["file", "sha256", "unit", "quantity", "convention", "rows"]
    rows = []
    for inp in report.get("inputs", []):
        unit = str(inp.get("unit", ""))
        if inp.get("unit_assumed"):
            unit += " (assumed: no '# unit:' line)"
        rows.append([str(inp.get("path", "")), str(inp.get("sha256", ""))[:16] + "…",
                     unit, str(inp.get("quantity", "")),
                     str(inp.get("convention", "")), str(inp.get("n_rows", ""))])
    return header, rows


def _count_rows(report: Mapping[str, Any]) -> tuple[list[str], list[list[str]]]:
    header = ["dataset", "modes", "underdamped", "overdamped", "zero"]
    rows = []
    for ds in report.get("datasets", []):
        u, o, z = _counts(ds)
        rows.append([str(ds.get("name")), str(ds.get("n_modes", u + o + z)), str(u), str(o),
                     str(z)])
    return header, rows


def _answer_rows(report: Mapping[str, Any], units: DisplayUnits
                 ) -> tuple[list[str], list[list[str]]]:
    """The answer, one row per dataset: ξ with its interval, modes counted, the verdict."""
    sym = f"{units.xi_symbol} [68 %] ({units.xi_unit})"
    header = ["dataset", sym, "estimator", f"{units.xi_symbol} of Eq. 25 (DOS)",
              "undamped modes counted", "proportional damping"]
    rows = []
    for ds in report.get("datasets", []):
        est = ds.get("xi") or {}
        br = ds.get("xi_branch") or est
        n = (ds.get("n_counted") or {}).get("total")
        word, _ = _verdict(ds, units)
        same = br.get("estimator") == est.get("estimator")
        rows.append([str(ds.get("name")), xi_text(est, units), str(est.get("estimator", "")),
                     "the same" if same else f"{xi_text(br, units)} ({br.get('estimator')})",
                     "" if n is None else str(n), word])
    return header, rows


def _settings_text(report: Mapping[str, Any]) -> str:
    s = report.get("settings") or {}
    return ", ".join(f"{k} = {v}" for k, v in s.items()
                     if v is not None and not isinstance(v, (dict, list)))


def _xi_intro(units: DisplayUnits) -> str:
    if units.cyclic:
        return (f"ξ (unit: time) is shown as {units.xi_symbol} in {units.xi_unit}, matching "
                f"{units.freq_symbol} in {units.freq_unit} as in the paper (the circle reads "
                f"|f + i/(2πξ)| = 1/(2πξ)), and in SI (s). " + _XI_USE)
    return (f"ξ is shown in {units.xi_unit}, matching ω in {units.freq_unit}, and in SI (s). "
            + _XI_USE)


_XI_USE = ("wls, robust, bootstrap and median fit the circle of Eq. 11 to the underdamped "
           "modes; overdamped reads ξ from the sum of the overdamped roots (the ξ of the modes "
           "that Eq. 25 maps), whole from the sum of all roots over Σ ω0² (trace of Eq. 23). "
           "The circle's recommended estimate is used for Eq. 17 (ΔB̃_nn); the overdamped "
           "one, where there are overdamped roots, for the branches and Eq. 25 — at heavy "
           "damping the underdamped modes that survive are the less damped ones, so the "
           "circle's ξ is too small for them.")


def render_markdown(report: Mapping[str, Any], table: pd.DataFrame, units: DisplayUnits,
                    figures: Mapping[str, str]) -> str:
    """report.md: the same content as report.html, figures referenced as files.

    Parameters
    ----------
    report : dict
        The report.json dict (SI).
    table : DataFrame
        The per-mode table (modes.csv columns, SI).
    units : DisplayUnits
        The input's units for every number shown.
    figures : dict
        Figure name -> file name relative to the report (e.g. ``complex_plane.png``).

    Returns
    -------
    str
    """
    sw = report.get("software") or {}
    out = ["# granular-dos invert report", "",
           f"{sw.get('name', 'granular-dos')} {sw.get('version', '')} · created "
           f"{report.get('created', '')} · method of Johnson, Hu & Makse, PRE 91, 062208 (2015)",
           "", "## Result", ""]
    h, r = _answer_rows(report, units)
    out += [md_table(h, r), ""]
    for ds in report.get("datasets", []):
        word, reason = _verdict(ds, units)
        out += [f"- **{md_escape(ds.get('name'))}: proportional damping {word}.** "
                f"{md_escape(reason)}"]
    out += [""]
    if "dos" in figures:
        out += [f"![dos]({figures['dos']})", "", FIGURE_CAPTIONS.get("dos", ""), ""]
    out += ["## What was read", ""]
    h, r = _reading_rows(report)
    out += [md_table(h, r), ""]
    h, r = _count_rows(report)
    out += [md_table(h, r), "", f"Settings: {_settings_text(report)}.", ""]
    if report.get("warnings"):
        out += ["Warnings:", ""] + [f"- {md_escape(w)}" for w in report["warnings"]] + [""]
    out += ["## Damping parameter ξ (the circle of Eq. 11 and the roots)", "", _xi_intro(units), ""]
    for ds in report.get("datasets", []):
        out += [f"### {md_escape(ds.get('name'))}", "",
                md_table(_xi_header(units), _xi_rows(ds, units)),
                ""]
        word, reason = _verdict(ds, units)
        out += [f"**Proportional damping: {word}.** {md_escape(reason)}", ""]
        diag = _diagnostic_rows(ds, units)
        if diag:
            out += [md_table(["diagnostic", "result"], diag), ""]
    col = _collapse_text(report.get("collapse"), units)
    if col:
        out += ["## DOS collapse", "", md_escape(col[0].upper() + col[1:]) + ".", ""]
    if _joint_text(report):
        out += [md_escape(_joint_text(report)) + ".", "",
                md_table(["levels", "KS D", "p"], _joint_rows(report)), ""]
    out += ["## Figures", ""]
    if figures:
        for name, path in figures.items():
            if name == "dos":
                continue          # shown with the result
            out += [f"![{name}]({path})", "", FIGURE_CAPTIONS.get(name, ""), ""]
    else:
        out += ["(no figure format was requested)", ""]
    if len(table) > REPORT_MAX_ROWS:
        out += ["## Modes", "", _too_many_rows(len(table)), ""]
        return "\n".join(out)
    h, r = _modes_display(table, units)
    out += ["## Modes", "",
            "One row per input row, in the input's units (SI values in modes.csv).", "",
            md_table(h, r), ""]
    return "\n".join(out)


#: Most per-mode rows a report shows; beyond, the table is in modes.csv only (said so).
REPORT_MAX_ROWS = 5000


def _too_many_rows(n: int) -> str:
    return (f"{n} modes: more than the {REPORT_MAX_ROWS} rows a report shows, so the per-mode "
            "table is in modes.csv only (SI units, one row per input row).")


def render_html(report: Mapping[str, Any], table: pd.DataFrame, units: DisplayUnits,
                figures: Mapping[str, bytes | str]) -> str:
    """report.html: one self-contained page (no external resources), read top to bottom.

    Parameters
    ----------
    report : dict
        The report.json dict (SI).
    table : DataFrame
        The per-mode table (modes.csv columns, SI).
    units : DisplayUnits
        The input's units for every number shown.
    figures : dict
        Figure name -> PNG bytes (embedded as base64) or SVG text (inlined).

    Returns
    -------
    str
    """
    esc = html_escape
    sw = report.get("software") or {}
    parts = ["<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
             "<title>granular-dos invert report</title>", f"<style>{CSS}</style>",
             "</head><body>", "<h1>granular-dos invert report</h1>",
             f'<p class="meta">{esc(str(sw.get("name", "granular-dos")))} '
             f'{esc(str(sw.get("version", "")))} · created {esc(str(report.get("created", "")))}'
             " · method of Johnson, Hu &amp; Makse, Phys. Rev. E 91, 062208 (2015)</p>",
             '<h2 id="result">Result</h2>']
    h, r = _answer_rows(report, units)
    parts.append(html_table(h, r, cls="answer"))
    for ds in report.get("datasets", []):
        word, reason = _verdict(ds, units)
        cls = {"consistent": "ok", "NOT consistent": "bad"}.get(word, "")
        parts.append(f'<p class="verdict {cls}"><b>{esc(str(ds.get("name")))}: proportional '
                     f"damping {esc(word)}.</b> {esc(reason)}</p>")
    if "dos" in figures:
        parts.append(_figure_html("dos", figures["dos"]))
    parts.append("<h2>What was read</h2>")
    h, r = _reading_rows(report)
    parts.append(html_table(h, r))
    h, r = _count_rows(report)
    parts.append(html_table(h, r))
    parts.append(f"<p>Settings: {esc(_settings_text(report))}.</p>")
    if report.get("warnings"):
        parts.append("<p>Warnings:</p><ul>" + "".join(f"<li>{esc(w)}</li>"
                                                      for w in report["warnings"]) + "</ul>")
    parts += ["<h2>Damping parameter ξ (the circle of Eq. 11 and the roots)</h2>",
              f"<p>{esc(_xi_intro(units))}</p>"]
    for ds in report.get("datasets", []):
        parts.append(f"<h3>{esc(str(ds.get('name')))}</h3>")
        parts.append(html_table(_xi_header(units), _xi_rows(ds, units)))
        word, reason = _verdict(ds, units)
        cls = {"consistent": "ok", "NOT consistent": "bad"}.get(word, "")
        parts.append(f'<p class="verdict {cls}"><b>Proportional damping: {esc(word)}.</b> '
                     f"{esc(reason)}</p>")
        diag = _diagnostic_rows(ds, units)
        if diag:
            parts.append(html_table(["diagnostic", "result"], diag))
    col = _collapse_text(report.get("collapse"), units)
    if col:
        parts += ["<h2>DOS collapse</h2>", f"<p>{esc(col[0].upper() + col[1:])}.</p>"]
    if _joint_text(report):
        parts += [f"<p>{esc(_joint_text(report))}.</p>",
                  html_table(["levels", "KS D", "p"], _joint_rows(report))]
    parts.append("<h2>Figures</h2>")
    for name, data in figures.items():
        if name != "dos":                # shown with the result
            parts.append(_figure_html(name, data))
    if len(table) > REPORT_MAX_ROWS:
        parts += ["<h2>Modes</h2>", f"<p>{esc(_too_many_rows(len(table)))}</p>", "</body></html>"]
        return "\n".join(parts) + "\n"
    h, r = _modes_display(table, units)
    parts += ["<h2>Modes</h2>",
              "<p>One row per input row, in the input's units (SI values in modes.csv).</p>",
              '<div class="scroll">' + html_table(h, r, cls="modes") + "</div>",
              "</body></html>"]
    return "\n".join(parts) + "\n"


def _figure_html(name: str, data: bytes | str) -> str:
    esc = html_escape
    cap = esc(FIGURE_CAPTIONS.get(name, name))
    if isinstance(data, bytes):
        b64 = base64.b64encode(data).decode("ascii")
        img = f'<img alt="{esc(name)}" src="data:image/png;base64,{b64}">'
    else:
        img = data[data.find("<svg"):] if "<svg" in data else data
    return f'<figure id="fig-{esc(name)}">{img}<figcaption>{cap}</figcaption></figure>'
