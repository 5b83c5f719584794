"""The tables of ``report.md`` and ``report.html`` (ξ estimators, diagnostics, inputs,
counts, the per-mode table) in the input's units, and the figures' captions.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import pandas as pd

from invert.common.render import fmt
from invert.common.units import DisplayUnits
from invert.report.summary import _counts, _verdict, _xi_si_text, xi_text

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


