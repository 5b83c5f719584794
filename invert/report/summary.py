"""Numbers and sentences for people: ξ in the input's units (2πξ in ms beside f in kHz, so
that Eq. 11 of Johnson, Hu & Makse, PRE 91, 062208 (2015) reads |f + i/(2πξ)| = 1/(2πξ)),
the verdict's reason localised, and the terminal summary.
"""

from __future__ import annotations

import re
import textwrap
from collections.abc import Mapping, Sequence
from typing import Any

from invert.common.render import digits_for, fmt, interval_text
from invert.common.text import clean
from invert.common.units import DisplayUnits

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
    """A verdict's reason (written in SI by :mod:`invert.xi`) in the input's units.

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


