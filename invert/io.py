"""Reading and writing measured complex frequencies: the CSV contract, units, conventions.

Everything read here ends as a :class:`~invert.modes.ModeSet`: complex angular
frequencies ω in rad/s with time dependence e^{-iωt}, so that a decaying mode
has Im ω < 0 — the convention of Sec. II A of Johnson, Hu & Makse, Phys. Rev.
E 91, 062208 (2015), in which the circle of Eq. 11 is |ω + i/ξ| = 1/ξ (in
cyclic units f = ω/2π it reads |f + i/(2πξ)| = 1/(2πξ), which is why the paper
quotes 2πξ beside f). Underdamped modes come in pairs ω⁺ (4th quadrant) and
ω⁻ = −(ω⁺)* (3rd quadrant), Sec. II A.

The CSV contract
----------------
* Leading lines starting with ``#`` are header lines; ``# key: value`` sets a
  key (case-insensitive; a key is one short word or phrase of letters, digits,
  ``_ . -`` and spaces). Known keys: ``unit`` (``Hz``, ``kHz``, ``MHz``, ``GHz``,
  ``rad/s``; case-insensitive, so ``mhz`` is mega-hertz), ``quantity`` (``f``:
  cyclic, or ``omega``: angular), ``convention`` (``exp(-iwt)``, ``exp(+iwt)``,
  ``laplace``; spellings such as ``e^{-iωt}``, ``exp(jwt)``, ``exp(st)`` are
  understood), ``dataset`` (a label for the whole file). Any other key is kept
  in ``ModeSet.meta``; ``#`` lines that are not ``key: value`` are kept in
  ``meta["comments"]``. Blank lines are skipped.
* The first other line holds the column names (comma-separated; a line with
  no comma but tabs or semicolons uses that separator). Names are matched
  case-insensitively, surrounding spaces removed and inner spaces read as ``_``.
* Exactly one of these forms gives the modes:

  ==================  ===============================  =========================
  columns             meaning                          optional 1σ columns
  ==================  ===============================  =========================
  ``re``, ``im``      Re and Im of the frequency       ``re_err``, ``im_err``
  ``omega``           one complex string per row       ``re_err``, ``im_err`` or
                      (``1.2-0.3j``, ``1.2 - 0.3i``,   ``omega_err`` (one real σ
                      ``1.2+-0.3j``, ``-0``, ...)      for both parts)
  ``f_n``, ``zeta``   natural frequency, damping       ``f_n_err``, ``zeta_err``
                      ratio ζ
  ``f_n``, ``q``      natural frequency, quality       ``f_n_err``, ``q_err``
                      factor Q (ζ = 1/(2Q))
  ``s_re``, ``s_im``  Laplace pole s (e^{st})          ``s_re_err``, ``s_im_err``
  ==================  ===============================  =========================

  Aliases: ``real``/``imag`` for ``re``/``im``; ``fn``, and ``f``, ``freq``,
  ``frequency`` for ``f_n`` (only when exactly one of them is present);
  ``sigma_re``/``sigma_im`` for ``re_err``/``im_err``. Two columns for the
  same role, or two complete forms, are ambiguous and rejected. A σ column of
  another form is rejected (it would be silently ignored otherwise). An empty
  or ``nan`` σ cell means "no σ for that row" (NaN in the mode set).
* Optional ``dataset`` column (several damping levels in one file) and
  ``mode_id`` column (kept as text). Other columns are ignored.

Defaults and precedence
-----------------------
Explicit arguments win over header lines, which win over defaults. Defaults:
unit ``rad/s`` with quantity ``omega``; if only a unit is given, quantity is
``omega`` for ``rad/s`` and ``f`` for the hertz units; if only a quantity is
given, unit is ``rad/s`` for ``omega`` and ``Hz`` for ``f``. For the forms
with ``f_n`` and nothing given, the column name says cyclic: unit ``Hz``,
quantity ``f``. ``rad/s`` with quantity ``f`` is contradictory and rejected.
A hertz unit with quantity ``omega`` means ω in units of 10^k s⁻¹ (``kHz``
with ``omega``: ω in 10³ rad/s). Convention default ``exp(-iwt)``; the
``s_re``/``s_im`` columns are Laplace poles (another stated convention is a
contradiction); ζ and Q carry no sign, so a stated convention is not used for
them. Dataset label default: the file's stem (``"0"`` for frames and arrays).

Conversion to ω (rad/s, e^{-iωt})
---------------------------------
With c = 2π·scale for cyclic input and c = scale for angular input (scale =
1, 10³, 10⁶, 10⁹ for Hz/rad/s, kHz, MHz, GHz), z the value read:

* ``exp(-iwt)``: ω = c z;  ``exp(+iwt)``: ω = c z*;  ``laplace``: ω = i c s.
* (f_n, ζ), ζ ≤ 1: ω_n = c f_n, Re ω = ω_n √(1−ζ²), Im ω = −ζ ω_n (|ω| = ω_n).
* (f_n, ζ), ζ > 1 (overdamped: the pair of real poles s = −ω_n(ζ ∓ √(ζ²−1))):
  one row cannot say which root was measured; the − branch is returned,
  ω = −i ω_n (ζ + √(ζ²−1)), with |ω| > ω_n. It is the root the inversion
  counts (Eq. 25 of the paper maps it back to ω_n when ξ = 2ζ/ω_n), and the
  choice is continuous at ζ = 1.
* (f_n, Q): ζ = 1/(2Q).

1σ values are propagated to first order (the Re–Im correlation of the ζ and Q
forms is dropped, the mode set has no covariance). For ζ → 1⁻ the first-order
σ(Re ω) diverges (∞ at ζ = 1 with σ_ζ > 0); on the ζ > 1 branch Re ω ≡ 0 and
σ(Re ω) = 0.

Checks (each raises :class:`InputError` naming file, data row and column)
-----------------------------------------------------------------------
Missing or ambiguous columns; text where a number belongs; NaN or inf; f_n ≤ 0;
ζ < 0; Q ≤ 0; negative or infinite σ; an empty label; a growing mode — Im ω >
max(10⁻⁹·M, 3σ(Im ω)) after conversion, M = max(|Re ω|, |Im ω|) over the input
(≈ max |ω|, without overflow), (Im ω = 0 is allowed: undamped or
zero modes; smaller positive round-off is kept as given) — with the
convention that would fit named; a file without data rows; a bad header value
(naming the header line); a file that cannot be read. Data rows are counted
from 1 at the first line after the column names, blank lines not counted.

Mirrored partners
-----------------
An entry with Re ω < 0 whose mirror −ω* equals a listed entry with Re ω > 0
of the same dataset within max(``mirror_rtol``·max(|Re ω|, |Im ω|), 10⁻¹²·M)
(default ``mirror_rtol`` 10⁻⁹; distance in the complex plane) gets that
entry's index in ``ModeSet.partner`` and is counted once; one
:class:`MirroredModeWarning` says how many were found. The two poles of a
real system are exact mirrors (they come from one real response), so a
relative tolerance is used, not σ. Matching is one-to-one (degenerate modes
pair off in turn) and O(n log n) (sorting and binary search). A 3rd-quadrant
entry without a twin is kept; ``ModeSet.omega4`` folds it. Roots on the
imaginary axis (|Re ω| ≤ ``modes.AXIS_RTOL``·|ω|, overdamped) are never paired:
two nearly coincident overdamped roots are two modes.

Speed: one ``pandas.read_csv`` call with vectorised checks; the offending row
is located by a slower scan only once something is known to be wrong.
"""

from __future__ import annotations

import csv
import math
import os
import re
import warnings
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from invert.common.errors import InputError, InputWarning, MirroredModeWarning
from invert.common.files import write_csv
from invert.common.units import UNITS, frequency_factor, parse_quantity, parse_unit
from invert.modes import AXIS_RTOL, ModeSet

__all__ = [
    "InputError",
    "MirroredModeWarning",
    "InputWarning",
    "read_header",
    "ERR_SUFFIXES",
    "read_modes",
    "modes_from_frame",
    "modes_from_array",
    "write_modes_csv",
    "parse_unit",
    "parse_quantity",
    "parse_convention",
    "frequency_factor",
    "UNITS",
    "CONVENTIONS",
    "IM_RTOL",
    "IM_NSIGMA",
    "MIRROR_RTOL",
]

#: Conventions of the complex values (canonical names).
CONVENTIONS = ("exp(-iwt)", "exp(+iwt)", "laplace")
_CONVENTION_ALIASES = {
    "exp(-iwt)": "exp(-iwt)", "exp-iwt": "exp(-iwt)", "-iwt": "exp(-iwt)",
    "exp(iwt)": "exp(+iwt)", "exp(+iwt)": "exp(+iwt)", "expiwt": "exp(+iwt)",
    "exp+iwt": "exp(+iwt)", "+iwt": "exp(+iwt)", "iwt": "exp(+iwt)",
    "laplace": "laplace", "exp(st)": "laplace", "expst": "laplace", "s": "laplace",
    "zeta": "zeta", "q": "Q",
}

#: A mode is "growing" (wrong sign) when Im ω > max(IM_RTOL·max|ω|, IM_NSIGMA·σ(Im ω)).
IM_RTOL = 1e-9
IM_NSIGMA = 3.0
#: Relative tolerance of mirror recognition (−ω* against a listed entry), and its floor
#: relative to the largest |ω| of the input.
MIRROR_RTOL = 1e-9
MIRROR_ATOL_REL = 1e-12

_NA_TEXT = frozenset({"", "nan", "na", "n/a", "none", "null"})


# ---------------------------------------------------------------------------------------
# Units, quantities, conventions
# ---------------------------------------------------------------------------------------

def parse_convention(text: str) -> str:
    """Canonical name of a sign convention.

    Parameters
    ----------
    text : str
        ``exp(-iwt)`` (also ``e^{-iωt}``, ``exp(-jwt)``), ``exp(+iwt)`` (also
        ``exp(iwt)``, ``e^{jωt}``), ``laplace`` (also ``exp(st)``), or ``zeta``/``Q``
        for the natural-frequency forms.

    Returns
    -------
    str
        One of :data:`CONVENTIONS`, ``"zeta"`` or ``"Q"``.
    """
    key = re.sub(r"\s+", "", str(text)).lower()
    key = key.replace("omega", "w").replace("ω", "w").replace("{", "(").replace("}", ")")
    key = key.replace("[", "(").replace("]", ")").replace("j", "i").replace("*", "")
    key = re.sub(r"^e\^?", "exp", key) if not key.startswith("exp") else key
    key = key.replace("exp^", "exp")
    if key not in _CONVENTION_ALIASES:
        raise ValueError(
            f"unknown convention {text!r}; use 'exp(-iwt)', 'exp(+iwt)' or 'laplace'")
    return _CONVENTION_ALIASES[key]


# ---------------------------------------------------------------------------------------
# Columns
# ---------------------------------------------------------------------------------------

_BASE_ALIASES: dict[str, tuple[str, ...]] = {
    "re": ("re", "real"),
    "im": ("im", "imag"),
    "omega": ("omega", "ω"),
    "f_n": ("f_n", "fn", "f", "freq", "frequency"),
    "zeta": ("zeta", "ζ"),
    "q": ("q",),
    "s_re": ("s_re",),
    "s_im": ("s_im",),
}
#: Spellings of a 1σ column: ``<name><suffix>`` (lmfit writes ``_stderr``) or ``sigma_<name>``.
ERR_SUFFIXES = ("_err", "_stderr", "_sigma", "_unc", "_error", "_uncertainty", "_std")


def _err_aliases(role: str) -> tuple[str, ...]:
    names = _BASE_ALIASES[role]
    return tuple([n + sfx for sfx in ERR_SUFFIXES for n in names]
                 + [f"sigma_{n}" for n in names])


_ALIASES: dict[str, tuple[str, ...]] = {
    **_BASE_ALIASES,
    **{f"{role}_err": _err_aliases(role) for role in _BASE_ALIASES},
    "dataset": ("dataset",),
    "mode_id": ("mode_id",),
}
_FORMS: tuple[tuple[str, tuple[str, ...], tuple[str, ...]], ...] = (
    ("re/im", ("re", "im"), ("re_err", "im_err")),
    ("omega", ("omega",), ("re_err", "im_err", "omega_err")),
    ("f_n/zeta", ("f_n", "zeta"), ("f_n_err", "zeta_err")),
    ("f_n/Q", ("f_n", "q"), ("f_n_err", "q_err")),
    ("laplace", ("s_re", "s_im"), ("s_re_err", "s_im_err")),
)
_ERR_ROLES = ("re_err", "im_err", "omega_err", "f_n_err", "zeta_err", "q_err",
              "s_re_err", "s_im_err")


def _norm_name(name: object) -> str:
    return re.sub(r"\s+", "_", str(name).strip().lower())


_UNIT_IN_NAME = re.compile(r"^(.*?)\s*[\[(]\s*([^\])]*?)\s*[\])]\s*$")


def _unit_hint(names: list) -> str:
    """' (...)' hint for an Excel ``sep=;`` line or a column named like ``Re [Hz]``, else ''."""
    if names and re.match(r"^\s*sep=.?\s*$", str(names[0]), re.IGNORECASE):
        return (f" (the first line {str(names[0])!r} is Excel's separator line: delete it; "
                "tab and semicolon separators are recognised without it)")
    known = {a for aliases in _ALIASES.values() for a in aliases}
    for name in names:
        mt = _UNIT_IN_NAME.match(str(name))
        if mt and _norm_name(mt.group(1)) in known:
            return (f" (column names carry no unit: rename {str(name)!r} to "
                    f"{_norm_name(mt.group(1))!r} and give the unit in a header line "
                    f"'# unit: {mt.group(2)}' or with --unit)")
    return ""


def _number_hint(v: object) -> str:
    """' (...)' hint for a cell that is a number in another notation, else ''."""
    if not isinstance(v, str):
        return ""
    t = v.strip()
    for fixed, why in ((t.replace(",", "."), "a decimal comma? write"),
                       (t.replace(",", ""), "a thousands separator? write"),
                       (t.replace("\u2212", "-"), "a Unicode minus sign? write")):
        if fixed != t and not _not_float(fixed):
            return f" ({why} {fixed!r})"
    return ""


def _resolve_columns(names: list, err) -> tuple[str, dict[str, object]]:
    """The form and the column of each role (role -> original column name)."""
    normed = [_norm_name(n) for n in names]
    roles: dict[str, object] = {}
    for role, aliases in _ALIASES.items():
        hits = [names[i] for i, n in enumerate(normed) if n in aliases]
        if len(hits) > 1:
            raise err("ambiguous columns: " + ", ".join(repr(str(h)) for h in hits)
                      + f" all give {role!r}; keep one")
        if hits:
            roles[role] = hits[0]
    complete = [f for f in _FORMS if all(r in roles for r in f[1])]
    found = ", ".join(repr(str(n)) for n in names) or "none"
    if len(complete) > 1:
        forms = " and ".join("(" + ", ".join(str(roles[r]) for r in f[1]) + ")"
                             for f in complete)
        raise err(f"ambiguous columns: both {forms} give the modes; keep one form "
                  f"(columns found: {found})")
    if not complete:
        raise err("no columns giving the modes: need (re, im), omega, (f_n, zeta), "
                  f"(f_n, Q) or (s_re, s_im); columns found: {found}" + _unit_hint(names))
    form, _, errs = complete[0]
    for role in _ERR_ROLES:
        if role in roles and role not in errs:
            raise err(f"column {str(roles[role])!r} does not belong to the {form} form; "
                      f"its uncertainties are {', '.join(errs)}")
    if "omega_err" in roles and ("re_err" in roles or "im_err" in roles):
        raise err("ambiguous columns: omega_err and re_err/im_err both give σ; keep one")
    return form, roles


# ---------------------------------------------------------------------------------------
# Settings (unit, quantity, convention) with their sources
# ---------------------------------------------------------------------------------------

@dataclass(frozen=True)
class _Setting:
    value: str | None
    source: str  # "argument", "header" or "default"
    line: int | None = None

    def describe(self, name: str) -> str:
        if self.source == "header":
            return f"{name} {self.value!r} (header line {self.line})"
        return f"{name} {self.value!r} ({self.source})"


class _Context:
    """Where we are reading from, to build errors."""

    def __init__(self, source: str) -> None:
        self.source = source
        self.stated: tuple[np.ndarray, np.ndarray] | None = None

    def err(self, reason: str, **where) -> InputError:
        return InputError(reason, file=self.source, **where)

    def setting_err(self, reason: str, *settings: tuple[str, _Setting]) -> InputError:
        line = next((s.line for _, s in settings if s.source == "header"), None)
        param = next((n for n, s in settings if s.source == "argument"), None)
        return InputError(reason, file=self.source, line=line, parameter=param)


def _pick(name: str, arg: str | None, header: dict, parser, ctx: _Context) -> _Setting:
    if arg is not None:
        try:
            return _Setting(parser(arg), "argument")
        except ValueError as exc:
            raise InputError(str(exc), file=ctx.source, parameter=name) from None
    if name in header:
        text, line = header[name]
        try:
            return _Setting(parser(text), "header", line)
        except ValueError as exc:
            raise InputError(f"header '# {name}: {text}': {exc}", file=ctx.source,
                             line=line) from None
    return _Setting(None, "default")


def _settings(form: str, unit: _Setting, quantity: _Setting, convention: _Setting,
              ctx: _Context) -> tuple[str, str, str, float]:
    """Resolve unit, quantity and convention; return them and the factor c to rad/s."""
    u, q = unit.value, quantity.value
    if u is None and q is None:
        u, q = ("Hz", "f") if form.startswith("f_n") else ("rad/s", "omega")
    elif u is None:
        u = "Hz" if q == "f" else "rad/s"
    elif q is None:
        q = "omega" if u == "rad/s" else "f"
    if u == "rad/s" and q == "f":
        raise ctx.setting_err(
            f"{unit.describe('unit')} contradicts {quantity.describe('quantity')}: rad/s is "
            "an angular unit; give a hertz unit for cyclic frequency",
            ("unit", unit), ("quantity", quantity))
    c = frequency_factor(u, q)
    conv = convention.value
    if form == "laplace":
        if conv not in (None, "laplace"):
            raise ctx.setting_err(
                f"columns s_re, s_im are Laplace poles; {convention.describe('convention')} "
                "contradicts them", ("convention", convention))
        conv = "laplace"
    elif form == "f_n/zeta":
        if conv == "Q":
            raise ctx.setting_err("convention 'Q' needs columns f_n and Q; the file has "
                                  "f_n and zeta", ("convention", convention))
        conv = "zeta"
    elif form == "f_n/Q":
        if conv == "zeta":
            raise ctx.setting_err("convention 'zeta' needs columns f_n and zeta; the file "
                                  "has f_n and Q", ("convention", convention))
        conv = "Q"
    else:
        if conv in ("zeta", "Q"):
            need = "zeta" if conv == "zeta" else "Q"
            raise ctx.setting_err(f"convention {conv!r} needs columns f_n and {need}",
                                  ("convention", convention))
        conv = conv or "exp(-iwt)"
    return u, q, conv, c


# ---------------------------------------------------------------------------------------
# Numbers
# ---------------------------------------------------------------------------------------

def _cplx(re_part: np.ndarray, im_part: np.ndarray) -> np.ndarray:
    """Complex array from its parts, component by component (keeps −0.0, no 0·∞)."""
    out = np.empty(np.shape(re_part), dtype=complex)
    out.real = re_part
    out.imag = im_part
    return out


def _filled(n: int, value: object) -> np.ndarray:
    """Read-only object array of n references to ``value`` (a broadcast view: no n-element
    copy; the arrays of a ModeSet are not modified in place)."""
    return np.broadcast_to(np.array(value, dtype=object), (n,))


def _first(mask: np.ndarray) -> int:
    return int(np.flatnonzero(mask)[0])


def _is_text_na(v: object) -> bool:
    if v is None:
        return True
    if isinstance(v, float) and math.isnan(v):
        return True
    return isinstance(v, str) and v.strip().lower() in _NA_TEXT


def _real_column(series: pd.Series, column: object, ctx: _Context, *,
                 na_ok: bool = False) -> np.ndarray:
    """Float values of a column; InputError at the first cell that is not a finite number.

    With ``na_ok`` empty or ``nan`` cells give NaN (σ columns: "no σ given").
    """
    dt = series.dtype
    if pd.api.types.is_bool_dtype(dt):
        raise ctx.err(f"{str(series.iloc[0])!r} is not a number", row=1, column=column)
    if pd.api.types.is_complex_dtype(dt):
        vals = series.to_numpy()
        bad = vals.imag != 0
        if bad.any():
            i = _first(bad)
            raise ctx.err(f"{complex(vals[i])!r} is complex; a real number belongs here",
                          row=i + 1, column=column)
        arr = vals.real.astype(float)
    elif dt == np.float64:
        arr = series.to_numpy()             # no NA placeholder to fill: no copy
    elif pd.api.types.is_numeric_dtype(dt):
        arr = series.to_numpy(dtype=float, na_value=np.nan)
    else:
        obj = series.to_numpy(dtype=object)
        if na_ok:
            na = series.isna().to_numpy() | series.astype(str).str.strip().str.lower() \
                .isin(_NA_TEXT).to_numpy()
            if na.any():
                obj = obj.copy()
                obj[na] = np.nan
        try:
            arr = np.asarray(obj, dtype=float)
        except (ValueError, TypeError):
            for i, v in enumerate(obj):
                if _not_float(v):
                    if _is_text_na(v):
                        raise ctx.err("an empty cell has no number", row=i + 1,
                                      column=column) from None
                    raise ctx.err(f"{v!r} is not a number{_number_hint(v)}", row=i + 1,
                                  column=column) from None
            raise  # pragma: no cover - every failure above is located
    bad = ~np.isfinite(arr)
    if na_ok:
        bad &= ~np.isnan(arr)
    if bad.any():
        i = _first(bad)
        raise ctx.err(f"{_cell_text(series, i)} is not a finite number", row=i + 1,
                      column=column)
    return arr


def _not_float(v: object) -> bool:
    if v is None or isinstance(v, (bool, np.bool_)):
        return True
    try:
        float(v)
    except (ValueError, TypeError):
        return True
    return False


def _cell_text(series: pd.Series, i: int) -> str:
    v = series.iloc[i]
    if isinstance(v, str) or v is None:
        return repr(v)
    try:
        return repr(float(v))
    except (TypeError, ValueError):
        return repr(v)


_COMPLEX_SPACES = re.compile(r"\s+")
_COMPLEX_I = re.compile(r"(?<![a-z])i(?![a-z])")
_COMPLEX_MINUS = re.compile(r"\+-|-\+")
_COMPLEX_PLUS = re.compile(r"\+\+|--")


def _normalise_complex_text(s: str) -> str:
    """``' 1.2 +- 0.3i '`` -> ``'1.2-0.3j'`` (Python's complex() syntax)."""
    s = _COMPLEX_SPACES.sub("", s).lower()
    s = _COMPLEX_I.sub("j", s)
    s = _COMPLEX_MINUS.sub("-", s)
    return _COMPLEX_PLUS.sub("+", s)


def _complex_column(series: pd.Series, column: object, ctx: _Context) -> np.ndarray:
    """Complex values of a column of complex strings (or numbers); errors name the row."""
    dt = series.dtype
    if pd.api.types.is_complex_dtype(dt):
        arr = series.to_numpy(dtype=complex)
    elif pd.api.types.is_numeric_dtype(dt) and not pd.api.types.is_bool_dtype(dt):
        arr = series.to_numpy(dtype=float, na_value=np.nan).astype(complex)
    else:
        obj = series.to_numpy(dtype=object)
        try:
            arr = np.asarray(obj, dtype=complex)
        except (ValueError, TypeError):
            try:
                text = series.astype(str)
                text = text.str.replace(_COMPLEX_SPACES, "", regex=True).str.lower()
                text = text.str.replace(_COMPLEX_I, "j", regex=True)
                text = text.str.replace(_COMPLEX_MINUS, "-", regex=True)
                text = text.str.replace(_COMPLEX_PLUS, "+", regex=True)
                arr = np.asarray(text.to_numpy(dtype=object), dtype=complex)
            except (ValueError, TypeError):
                for i, v in enumerate(obj):
                    try:
                        if isinstance(v, (bool, np.bool_)) or v is None:
                            raise ValueError
                        complex(_normalise_complex_text(v) if isinstance(v, str) else v)
                    except (ValueError, TypeError):
                        what = "has no number" if _is_text_na(v) else "is not a complex number"
                        shown = "an empty cell" if _is_text_na(v) else repr(v)
                        raise ctx.err(f"{shown} {what} (write e.g. 1.2-0.3j)", row=i + 1,
                                      column=column) from None
                raise  # pragma: no cover - every failure above is located
    bad = ~np.isfinite(arr)
    if bad.any():
        i = _first(bad)
        v = series.iloc[i]
        shown = repr(v) if isinstance(v, str) else repr(complex(v))
        raise ctx.err(f"{shown} is not a finite number", row=i + 1, column=column)
    return arr


# ---------------------------------------------------------------------------------------
# Conversion of each form to ω (rad/s, e^{-iωt})
# ---------------------------------------------------------------------------------------

def _sigma(df: pd.DataFrame, roles: dict, role: str, ctx: _Context, n: int) -> np.ndarray:
    if role not in roles:
        return np.full(n, np.nan)
    col = roles[role]
    s = _real_column(df[col], col, ctx, na_ok=True)
    if s.base is not None:
        s = s.copy()        # kept by the ModeSet: not a view that holds the whole frame
    neg = s < 0
    if neg.any():
        i = _first(neg)
        raise ctx.err(f"{float(s[i])!r} is a negative uncertainty", row=i + 1, column=col)
    return s


def _zeta_to_omega(wn: np.ndarray, zeta: np.ndarray, s_wn: np.ndarray, s_zeta: np.ndarray):
    """(ω_n, ζ) -> ω, σ(Re ω), σ(Im ω) (module docstring; ζ > 1: the − branch)."""
    under = zeta <= 1.0
    r = np.sqrt(np.where(under, (1.0 - zeta) * (1.0 + zeta), 0.0))
    g = np.sqrt(np.where(under, 0.0, (zeta - 1.0) * (zeta + 1.0)))
    re_w = np.where(under, wn * r, 0.0)
    im_w = np.where(under, -zeta * wn, -wn * (zeta + g))
    with np.errstate(divide="ignore", invalid="ignore"):
        # ∂Re/∂ω_n = r, ∂Re/∂ζ = −ω_n ζ / r (ζ ≤ 1); Re ≡ 0 for ζ > 1.
        d_re_zeta = np.where(s_zeta == 0, 0.0, wn * zeta * s_zeta / r)
        s_re = np.where(under, np.hypot(r * s_wn, d_re_zeta), 0.0)
        s_re = np.where(np.isnan(s_wn) | np.isnan(s_zeta), np.nan, s_re)
        # ∂Im/∂ω_n = −ζ, ∂Im/∂ζ = −ω_n (ζ ≤ 1);  −(ζ + g), −ω_n (1 + ζ/g) (ζ > 1).
        d_im_wn = np.where(under, zeta, zeta + g) * s_wn
        d_im_zeta = np.where(s_zeta == 0, 0.0,
                             np.where(under, wn, wn * (1.0 + zeta / g)) * s_zeta)
        s_im = np.hypot(d_im_wn, d_im_zeta)
    return _cplx(re_w, im_w), s_re, s_im


def _convert(df: pd.DataFrame, form: str, roles: dict, conv: str, c: float,
             ctx: _Context) -> tuple:
    """ω in rad/s e^{-iωt}, σ(Re ω), σ(Im ω) in rad/s, and for the complex forms the raw
    value z with its σ and the column that carries Im ω (for sign messages); for the
    ζ and Q forms these three are None."""
    n = len(df)
    if form in ("f_n/zeta", "f_n/Q"):
        fcol = roles["f_n"]
        fn = _real_column(df[fcol], fcol, ctx)
        if (fn <= 0).any():
            i = _first(fn <= 0)
            raise ctx.err(f"natural frequency {float(fn[i])!r} must be > 0", row=i + 1, column=fcol)
        s_fn = _sigma(df, roles, "f_n_err", ctx, n)
        if form == "f_n/zeta":
            zcol = roles["zeta"]
            zeta = _real_column(df[zcol], zcol, ctx)
            if (zeta < 0).any():
                i = _first(zeta < 0)
                raise ctx.err(f"damping ratio {float(zeta[i])!r} must be >= 0", row=i + 1,
                              column=zcol)
            s_zeta = _sigma(df, roles, "zeta_err", ctx, n)
        else:
            qcol = roles["q"]
            q = _real_column(df[qcol], qcol, ctx)
            if (q <= 0).any():
                i = _first(q <= 0)
                raise ctx.err(f"quality factor {float(q[i])!r} must be > 0", row=i + 1, column=qcol)
            zeta = 0.5 / q
            s_zeta = _sigma(df, roles, "q_err", ctx, n) * 0.5 / (q * q)
        omega, s_re, s_im = _zeta_to_omega(c * fn, zeta, c * s_fn, s_zeta)
        ctx.stated = (c * fn, c * s_fn)   # the stated natural frequencies (ModeSet.omega_n)
        return omega, s_re, s_im, None, None, None, None
    if form == "omega":
        col = roles["omega"]
        z = _complex_column(df[col], col, ctx)
        if "omega_err" in roles:
            s_zre = s_zim = _sigma(df, roles, "omega_err", ctx, n)
        else:
            s_zre = _sigma(df, roles, "re_err", ctx, n)
            s_zim = _sigma(df, roles, "im_err", ctx, n)
        re_col = im_col = col
    else:
        re_role, im_role = ("re", "im") if form == "re/im" else ("s_re", "s_im")
        re_col, im_col = roles[re_role], roles[im_role]
        zr = _real_column(df[re_col], re_col, ctx)
        zi = _real_column(df[im_col], im_col, ctx)
        z = _cplx(zr, zi)
        s_zre = _sigma(df, roles, re_role + "_err", ctx, n)
        s_zim = _sigma(df, roles, im_role + "_err", ctx, n)
    omega, s_re, s_im = _apply_convention(z, s_zre, s_zim, conv, c)
    return omega, s_re, s_im, z, s_zre, s_zim, (re_col if conv == "laplace" else im_col)


def _apply_convention(z: np.ndarray, s_zre: np.ndarray, s_zim: np.ndarray, conv: str,
                      c: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    if conv == "exp(-iwt)":
        if c == 1.0:
            return z, s_zre, s_zim
        return _cplx(c * z.real, c * z.imag), c * s_zre, c * s_zim
    if conv == "exp(+iwt)":
        return _cplx(c * z.real, -c * z.imag), c * s_zre, c * s_zim
    # Laplace: e^{st} = e^{-iωt} with ω = i s: Re ω = −Im s, Im ω = Re s.
    return _cplx(-c * z.imag, c * z.real), c * s_zim, c * s_zre


def _scale(omega: np.ndarray) -> float:
    """max(|Re ω|, |Im ω|) over the input: ≈ max |ω| without overflow."""
    if omega.size == 0:
        return 0.0
    re_w, im_w = omega.real, omega.imag
    return float(max(re_w.max(), -re_w.min(), im_w.max(), -im_w.min()))


def _sign_tolerance(omega: np.ndarray, s_im: np.ndarray) -> np.ndarray:
    scale = _scale(omega)
    return np.fmax(IM_RTOL * scale, IM_NSIGMA * s_im)  # fmax: NaN σ (none given) ignored


def _check_sign(omega: np.ndarray, s_im: np.ndarray, z: np.ndarray, s_zre: np.ndarray,
                s_zim: np.ndarray, conv: str, c: float, column: object,
                ctx: _Context) -> None:
    """Reject growing modes (Im ω > tolerance) and name the convention that would fit."""
    bad = omega.imag > IM_RTOL * _scale(omega)
    if not bad.any():
        return
    bad &= ~(omega.imag <= IM_NSIGMA * s_im)  # within 3σ of 0 is no sign error
    if not bad.any():
        return
    i = _first(bad)
    nbad = int(np.count_nonzero(bad))
    fits = []
    if conv in CONVENTIONS:
        for other in CONVENTIONS:
            if other == conv:
                continue
            w2, _, s2 = _apply_convention(z, s_zre, s_zim, other, c)
            if not (w2.imag > _sign_tolerance(w2, s2)).any():
                fits.append(other)
    if conv == "laplace":
        head = (f"Re s = {float(z[i].real)!r} > 0 is a growing pole under 'laplace' (e^(st)); "
                f"{nbad} of {omega.size} rows grow")
    else:
        head = (f"positive imaginary part {float(z[i].imag)!r} under {conv!r} is a growing mode; "
                f"{nbad} of {omega.size} rows grow")
    if fits:
        hint = (f": the data look like {fits[0]}; pass convention={fits[0]!r} "
                f"(or write '# convention: {fits[0]}')")
    else:
        hint = ": no convention makes every mode decay; check the signs"
    raise ctx.err(head + hint, row=i + 1, column=column)


# ---------------------------------------------------------------------------------------
# Labels
# ---------------------------------------------------------------------------------------

def _labels(series: pd.Series, column: object,
            ctx: _Context) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """Dataset labels (text, surrounding spaces removed) as an object array, their
    integer codes (0, 1, ... in order of first appearance) and the distinct labels."""
    codes, uniques = pd.factorize(series, use_na_sentinel=True)
    if (codes < 0).any():
        i = _first(codes < 0)
        raise ctx.err("an empty dataset label", row=i + 1, column=column)
    clean = np.array([str(u).strip() for u in uniques], dtype=object)
    empty = clean == ""
    if empty.any():
        i = _first(np.isin(codes, np.flatnonzero(empty)))
        raise ctx.err("an empty dataset label", row=i + 1, column=column)
    merged, names = pd.factorize(clean)  # labels equal once stripped are one dataset
    if names.size < clean.size:
        codes, clean = merged[codes], np.asarray(names, dtype=object)
    return clean[codes], codes, [str(v) for v in clean]


def _mode_ids(series: pd.Series) -> np.ndarray:
    ids = series.to_numpy(dtype=object).copy()
    na = series.isna().to_numpy()
    if pd.api.types.is_string_dtype(series.dtype) or series.dtype == object:
        na = na | series.astype(str).str.strip().eq("").to_numpy()
    ids[na] = None
    return ids


# ---------------------------------------------------------------------------------------
# Mirrored partners
# ---------------------------------------------------------------------------------------

def _match_mirrors(omega: np.ndarray, codes: np.ndarray | None, rtol: float) -> np.ndarray:
    """partner[q] = p where Re ω_q < 0 and −ω_q* matches ω_p (Re ω_p > 0), same code.

    Entries on the imaginary axis (|Re ω| ≤ ``modes.AXIS_RTOL``·|ω|) are never paired.

    Sort and binary search, O(n log n): the targets (Re ω > 0) are sorted by
    (code, Re ω); each query −ω_q* takes the window of targets whose Re lies within
    its tolerance, and the window's candidates are compared in the complex plane.
    One-to-one by rounds: each target takes its closest query, the others try again
    with that target gone (degenerate modes pair off in turn). ``codes`` None means
    one dataset.
    """
    n = omega.size
    partner = np.full(n, -1, dtype=np.intp)
    re_w = omega.real
    # Roots on the imaginary axis (overdamped, within the classification's tolerance) are
    # their own mirrors: two nearly coincident overdamped roots are two modes, not a pair.
    qmask = re_w < 0
    if not qmask.any():          # no 3rd-quadrant entries (the usual case): nothing to pair
        return partner
    off_axis = np.abs(re_w) > AXIS_RTOL * np.abs(omega)
    qmask &= off_axis
    if not qmask.any():
        return partner
    pmask = (re_w > 0) & off_axis
    if not pmask.any():
        return partner
    q_idx, p_idx = np.flatnonzero(qmask), np.flatnonzero(pmask)
    absmax = _scale(omega)
    m = _cplx(-re_w[q_idx], omega.imag[q_idx])  # the mirrors −ω*, Re > 0
    if codes is None or not codes.any():
        p_sorted = p_idx[np.argsort(re_w[p_idx])]
        qo = np.argsort(m.real)  # sorted queries: cache-friendly binary search
        q_idx, m = q_idx[qo], m[qo]
        tol = np.maximum(rtol * np.maximum(m.real, np.abs(m.imag)), MIRROR_ATOL_REL * absmax)
        w_sorted = omega[p_sorted]
        re_sorted = w_sorted.real
        lo = np.searchsorted(re_sorted, m.real - tol, "left")
        hi = np.searchsorted(re_sorted, m.real + tol, "right")
    else:
        # Exact composite keys: code·(N+1) + rank of Re among the targets.
        o = np.argsort(re_w[p_idx], kind="stable")
        o = o[np.argsort(codes[p_idx][o], kind="stable")]
        p_sorted = p_idx[o]
        w_sorted = omega[p_sorted]
        re_sorted = np.sort(re_w[p_idx])
        big = np.int64(p_idx.size + 1)
        p_key = codes[p_sorted].astype(np.int64) * big + np.searchsorted(
            re_sorted, w_sorted.real, "left")
        qo = np.argsort(m.real, kind="stable")
        qo = qo[np.argsort(codes[q_idx][qo], kind="stable")]
        q_idx, m = q_idx[qo], m[qo]
        tol = np.maximum(rtol * np.maximum(m.real, np.abs(m.imag)), MIRROR_ATOL_REL * absmax)
        q_code = codes[q_idx].astype(np.int64) * big
        lo = np.searchsorted(
            p_key, q_code + np.searchsorted(re_sorted, m.real - tol, "left"), "left")
        hi = np.searchsorted(
            p_key, q_code + np.searchsorted(re_sorted, m.real + tol, "right"), "left")
    width = hi - lo
    taken = np.zeros(p_sorted.size, dtype=bool)
    free = np.flatnonzero(width > 0)  # positions into the query arrays
    while free.size:
        wf = width[free]
        if wf.max() > 1:
            order = np.argsort(-wf, kind="stable")
            free, wf = free[order], wf[order]
        best = np.full(free.size, -1, dtype=np.intp)
        best_d = np.full(free.size, np.inf)
        for k in range(int(wf.max())):
            act = np.flatnonzero(wf > k) if k else np.arange(free.size)
            fa = free[act]
            cand = lo[fa] + k
            d = np.abs(m[fa] - w_sorted[cand])
            ok = ~taken[cand] & (d <= tol[fa]) & (d < best_d[act])
            best[act[ok]] = cand[ok]
            best_d[act[ok]] = d[ok]
        prop = np.flatnonzero(best >= 0)
        if not prop.size:
            break
        pc = best[prop]
        if pc.size < 2 or bool(np.all(pc[1:] > pc[:-1])):
            win = prop  # each target proposed to once (the usual case: sorted, exact)
        else:
            order = np.lexsort((free[prop], best_d[prop], pc))
            pc_s = pc[order]
            first = np.r_[True, pc_s[1:] != pc_s[:-1]]
            win = prop[order[first]]
        partner[q_idx[free[win]]] = p_sorted[best[win]]
        taken[best[win]] = True
        again = np.zeros(free.size, dtype=bool)
        again[prop] = True
        again[win] = False
        free = free[again]  # losers retry; queries without any candidate are done
    return partner


# ---------------------------------------------------------------------------------------
# Building a ModeSet from a frame
# ---------------------------------------------------------------------------------------

def _build(df: pd.DataFrame, ctx: _Context, *, unit: _Setting, quantity: _Setting,
           convention: _Setting, label: _Setting, default_label: str, meta: dict,
           mirror_rtol: float) -> ModeSet:
    names = list(df.columns)
    form, roles = _resolve_columns(names, ctx.err)
    if len(df) == 0:
        raise ctx.err("no data rows (only the column names)")
    u, q, conv, c = _settings(form, unit, quantity, convention, ctx)
    omega, s_re, s_im, z, s_zre, s_zim, im_col = _convert(df, form, roles, conv, c, ctx)
    if z is not None:
        _check_sign(omega, s_im, z, s_zre, s_zim, conv, c, im_col, ctx)
    n = omega.size
    if "dataset" in roles:
        if label.value is not None:
            raise ctx.setting_err(
                f"the input has a dataset column {str(roles['dataset'])!r}; "
                f"{label.describe('dataset')} would override it", ("dataset", label))
        dataset, codes, names = _labels(df[roles["dataset"]], roles["dataset"], ctx)
    else:
        text = label.value if label.value is not None else default_label
        dataset, codes, names = _filled(n, text), None, [str(text)]
    mode_id = _mode_ids(df[roles["mode_id"]]) if "mode_id" in roles else _filled(n, None)
    with np.errstate(over="ignore"):  # bounds near the largest double may overflow to ∞
        partner = _match_mirrors(omega, codes, mirror_rtol)
    k = int(np.count_nonzero(partner >= 0))
    if k:
        warnings.warn(MirroredModeWarning(
            f"{ctx.source}: {k} 3rd-quadrant entr{'y is a mirror' if k == 1 else 'ies are mirrors'}"
            f" -ω* of listed 4th-quadrant entries (same dataset); each pair is counted once"),
            stacklevel=3)
    meta = dict(meta)
    meta.setdefault("form", form)
    _input_warnings(df, list(df.columns), roles, form, unit, quantity, u, q, ctx, meta)
    stated = ctx.stated if ctx.stated is not None else (None, None)
    modes = ModeSet(omega=omega, sigma_re=s_re, sigma_im=s_im, dataset=dataset,
                    row=np.arange(1, n + 1), mode_id=mode_id, partner=partner,
                    source=ctx.source, unit=u, quantity=q, convention=conv, meta=meta,
                    omega_n=stated[0], omega_n_err=stated[1])
    # the dataset codes are known here: save ModeSet.dataset_codes() a factorisation
    modes._cache["codes"] = (np.zeros(n, dtype=np.intp) if codes is None
                             else np.asarray(codes, dtype=np.intp), names)
    return modes


_LOOKS_LIKE_SIGMA = re.compile(r"(err|sigma|unc|std|dev|error)", re.IGNORECASE)


def _input_warnings(df: pd.DataFrame, names: list, roles: dict, form: str, unit: _Setting,
                    quantity: _Setting, u: str, q: str, ctx: _Context, meta: dict) -> None:
    """Warn (:class:`InputWarning`) about what of the input is not used or was assumed.

    * every column that gives no role (an uncertainty-like name gets the spelling to use);
    * the unit and quantity taken by default (no ``# unit:``/``# quantity:`` line, no
      argument) — also recorded as ``meta["unit_assumed"] = True``;
    * σ columns with empty (``nan``, ``n/a``) cells: those rows have no σ.
    """
    used = set(map(str, roles.values()))
    unused = [str(c) for c in names if str(c) not in used]
    if unused:
        _, keys, errs = next(f for f in _FORMS if f[0] == form)
        hints = []
        for c in unused:
            if _LOOKS_LIKE_SIGMA.search(c):
                hints.append(f"{c!r} looks like an uncertainty: name it one of "
                             f"{', '.join(errs)} (suffixes {', '.join(ERR_SUFFIXES)} are read)")
        warnings.warn(InputWarning(
            f"{ctx.source}: column{'s' if len(unused) > 1 else ''} "
            f"{', '.join(repr(c) for c in unused)} not used (the modes are read from "
            f"{', '.join(str(roles[k]) for k in keys)}"
            + (f"; σ from {', '.join(str(roles[e]) for e in errs if e in roles)}"
               if any(e in roles for e in errs) else "; no σ column")
            + ")" + ("; " + "; ".join(hints) if hints else "")), stacklevel=4)
    if unit.source == "default" and quantity.source == "default":
        meta["unit_assumed"] = True
        what = "cyclic f in Hz (f_n columns)" if q == "f" else "angular ω in rad/s"
        warnings.warn(InputWarning(
            f"{ctx.source}: no '# unit:' line and no unit given: read as {what}; write "
            f"'# unit: kHz' (or Hz, MHz, rad/s) at the top of the file or pass --unit"),
            stacklevel=4)
    for role in _ERR_ROLES:
        if role not in roles:
            continue
        col = df[roles[role]]
        if col.dtype == object or pd.api.types.is_string_dtype(col.dtype):
            na = col.isna() | col.astype(str).str.strip().str.lower().isin(_NA_TEXT)
        else:
            na = col.isna()
        k = int(na.sum())
        if k:
            warnings.warn(InputWarning(
                f"{ctx.source}: {k} of {len(col)} rows have no uncertainty in column "
                f"{str(roles[role])!r} (empty, nan or n/a): those rows carry no σ"),
                stacklevel=4)


def _check_rtol(mirror_rtol: float, source: str) -> float:
    try:
        val = float(mirror_rtol)
    except (TypeError, ValueError):
        val = float("nan")
    if not math.isfinite(val) or val < 0:
        raise InputError(f"must be a finite number >= 0, got {mirror_rtol!r}", file=source,
                         parameter="mirror_rtol")
    return val


def _label_setting(dataset: object, header: dict, ctx: _Context) -> _Setting:
    if dataset is not None:
        text = str(dataset).strip()
        if not text:
            raise InputError("an empty dataset label", file=ctx.source, parameter="dataset")
        return _Setting(text, "argument")
    if "dataset" in header:
        text, line = header["dataset"]
        if not text.strip():
            raise InputError("header '# dataset:' gives an empty label", file=ctx.source,
                             line=line)
        return _Setting(text.strip(), "header", line)
    return _Setting(None, "default")


# ---------------------------------------------------------------------------------------
# Public API
# ---------------------------------------------------------------------------------------

_KEY = re.compile(r"^#\s*([A-Za-z][A-Za-z0-9_.\- ]{0,39}?)\s*:\s*(.*?)\s*$")
_KNOWN_KEYS = ("unit", "quantity", "convention", "dataset")
#: Longest header or column-name line read (characters); a longer one is refused.
MAX_LINE_CHARS = 1_000_000


def _read_header(path: Path, ctx: _Context):
    """Leading ``#`` lines: (keys -> (value, line), comments, lines to skip, column line)."""
    header: dict[str, tuple[str, int]] = {}
    comments: list[str] = []
    try:
        with open(path, encoding="utf-8-sig", newline="") as fh:
            skip = 0
            column_line = None
            for lineno, line in enumerate(iter(lambda: fh.readline(MAX_LINE_CHARS + 1), ""), 1):
                if len(line) > MAX_LINE_CHARS:
                    raise ctx.err(f"longer than {MAX_LINE_CHARS} characters "
                                  "(a file without line breaks?)", line=lineno)
                text = line.strip()
                if not text:
                    skip += 1
                    continue
                if not text.startswith("#"):
                    column_line = line
                    break
                skip += 1
                mt = _KEY.match(text)
                if mt is None:
                    comments.append(text.lstrip("#").strip())
                    continue
                key, value = mt.group(1).strip().lower(), mt.group(2)
                if key in _KNOWN_KEYS and key in header and header[key][0] != value:
                    raise ctx.err(f"header key {key!r} given twice ({header[key][0]!r} on line "
                                  f"{header[key][1]}, {value!r} here)", line=lineno)
                header[key] = (value, lineno)
    except OSError as exc:
        raise InputError(f"cannot read the file ({exc.strerror or exc})", file=ctx.source) \
            from None
    except UnicodeDecodeError as exc:
        raise InputError(f"not a UTF-8 text file ({exc.reason} at byte {exc.start})",
                         file=ctx.source) from None
    return header, comments, skip, column_line


def read_header(path: str | os.PathLike) -> dict[str, str]:
    """The ``# key: value`` lines at the top of a CSV file, checked as :func:`read_modes` does.

    Every CSV the project writes (measured frequencies, ``effective_mass.csv``) starts with
    such lines; this is the one reader of them. The known keys ``unit``, ``quantity``,
    ``convention`` must hold a value :func:`parse_unit`, :func:`parse_quantity` or
    :func:`parse_convention` accepts; a key given twice with two values is an error.

    Parameters
    ----------
    path : str or path-like
        The CSV file.

    Returns
    -------
    dict of str to str
        Lower-case key -> value as written (the known keys canonicalised), in file order;
        ``#`` lines that are not ``key: value`` are left out.

    Raises
    ------
    InputError
        A known key with a value the reader does not understand (names the line).
    """
    path = Path(path)
    ctx = _Context(str(path))
    header, _, _, _ = _read_header(path, ctx)
    out: dict[str, str] = {}
    parsers = {"unit": parse_unit, "quantity": parse_quantity, "convention": parse_convention}
    for key, (value, _line) in header.items():
        if key in parsers:
            out[key] = str(_pick(key, None, header, parsers[key], ctx).value)
        else:
            out[key] = value
    return out


def _separator(column_line: str) -> str:
    for sep in (",", "\t", ";"):
        if sep in column_line:
            return sep
    return ","


def read_modes(
    path: str | os.PathLike,
    *,
    unit: str | None = None,
    quantity: str | None = None,
    convention: str | None = None,
    dataset: str | None = None,
    mirror_rtol: float = MIRROR_RTOL,
) -> ModeSet:
    """Read measured modes from a CSV file (the contract of the module docstring).

    Parameters
    ----------
    path : str or path-like
        The CSV file.
    unit : str, optional
        ``Hz``, ``kHz``, ``MHz``, ``GHz`` or ``rad/s``; wins over ``# unit:``.
    quantity : str, optional
        ``f`` (cyclic) or ``omega`` (angular); wins over ``# quantity:``.
    convention : str, optional
        ``exp(-iwt)``, ``exp(+iwt)`` or ``laplace``; wins over ``# convention:``.
    dataset : str, optional
        Label for every row (files without a ``dataset`` column); wins over
        ``# dataset:``. Default: the file's stem.
    mirror_rtol : float
        Relative tolerance for recognising 3rd-quadrant mirrors (dimensionless).

    Returns
    -------
    ModeSet
        ω in rad/s (e^{-iωt}), σ(Re ω), σ(Im ω) in rad/s (NaN where not given),
        labels, 1-based data rows, ``unit``/``quantity``/``convention`` of the
        input and the other header keys in ``meta``.

    Raises
    ------
    InputError
        For anything the file cannot say unambiguously (names file, row, column).

    Warns
    -----
    MirroredModeWarning
        Once, when 3rd-quadrant mirrors of listed modes were found.
    """
    path = Path(path)
    ctx = _Context(str(path))
    mirror_rtol = _check_rtol(mirror_rtol, ctx.source)
    if path.is_dir():
        raise ctx.err("is a directory, not a CSV file")
    header, comments, skip, column_line = _read_header(path, ctx)
    if column_line is None:
        raise ctx.err("empty file: no column names and no data rows")
    settings = dict(
        unit=_pick("unit", unit, header, parse_unit, ctx),
        quantity=_pick("quantity", quantity, header, parse_quantity, ctx),
        convention=_pick("convention", convention, header, parse_convention, ctx),
    )
    label = _label_setting(dataset, header, ctx)
    sep = _separator(column_line)
    try:
        names = next(csv.reader([column_line.rstrip("\r\n")], delimiter=sep))
    except csv.Error as exc:
        raise ctx.err(f"cannot read the column names: {exc}", line=skip + 1) from None
    form, roles = _resolve_columns([n for n in names], ctx.err)
    text_cols = [roles[r] for r in ("dataset", "mode_id") if r in roles]
    try:
        df = pd.read_csv(path, sep=sep, skiprows=skip, na_filter=False,
                         encoding="utf-8-sig",
                         dtype={c: str for c in text_cols} or None)
    except pd.errors.ParserError as exc:
        raise _parser_error(exc, path, skip, ctx) from None
    except (pd.errors.EmptyDataError, UnicodeDecodeError, OSError, ValueError) as exc:
        raise ctx.err(f"cannot parse the CSV: {exc}") from None
    meta = {k: v for k, (v, _) in header.items() if k not in _KNOWN_KEYS}
    if comments:
        meta["comments"] = comments
    return _build(df, ctx, default_label=path.stem, meta=meta, label=label,
                  mirror_rtol=mirror_rtol, **settings)


def _parser_error(exc: Exception, path: Path, skip: int, ctx: _Context) -> InputError:
    msg = str(exc)
    mt = re.search(r"Expected (\d+) fields in line (\d+), saw (\d+)", msg)
    if not mt:
        return ctx.err(f"cannot parse the CSV: {msg}")
    expected, line, saw = (int(g) for g in mt.groups())
    row = None
    try:
        with open(path, encoding="utf-8-sig", newline="") as fh:
            count = -1  # the column-name line is not a data row
            for lineno, text in enumerate(fh, 1):
                if lineno > skip and text.strip():
                    count += 1
                if lineno == line:
                    row = count
                    break
    except OSError:  # pragma: no cover - the file was just read
        pass
    return InputError(f"expected {expected} fields, saw {saw}", file=ctx.source, line=line,
                      row=row)


def modes_from_frame(
    df: pd.DataFrame,
    *,
    source: str = "<DataFrame>",
    unit: str | None = None,
    quantity: str | None = None,
    convention: str | None = None,
    dataset: str | None = None,
    mirror_rtol: float = MIRROR_RTOL,
) -> ModeSet:
    """Modes from a DataFrame with the columns of the CSV contract.

    Parameters
    ----------
    df : pandas.DataFrame
        Columns as in a CSV file (``re``/``im``, ``omega``, ``f_n``/``zeta``, ...);
        row n of the frame (in frame order, whatever its index) is data row n + 1.
    source : str
        Name used in messages and in ``ModeSet.source``.
    unit, quantity, convention : str, optional
        As for :func:`read_modes` (there is no header; defaults as documented).
    dataset : str, optional
        Label for every row (frames without a ``dataset`` column); default ``"0"``.
    mirror_rtol : float
        Relative tolerance for recognising 3rd-quadrant mirrors.

    Returns
    -------
    ModeSet
        ω in rad/s (e^{-iωt}) and σ in rad/s.
    """
    ctx = _Context(source)
    mirror_rtol = _check_rtol(mirror_rtol, source)
    if not isinstance(df, pd.DataFrame):
        raise InputError(f"expected a pandas DataFrame, got {type(df).__name__}",
                         file=source, parameter="df")
    settings = dict(
        unit=_pick("unit", unit, {}, parse_unit, ctx),
        quantity=_pick("quantity", quantity, {}, parse_quantity, ctx),
        convention=_pick("convention", convention, {}, parse_convention, ctx),
    )
    label = _label_setting(dataset, {}, ctx)
    return _build(df.reset_index(drop=True), ctx, default_label="0", meta={}, label=label,
                  mirror_rtol=mirror_rtol, **settings)


def modes_from_array(
    values: np.ndarray,
    *,
    unit: str = "rad/s",
    quantity: str | None = None,
    convention: str = "exp(-iwt)",
    sigma_re: np.ndarray | float | None = None,
    sigma_im: np.ndarray | float | None = None,
    dataset: np.ndarray | str | None = None,
    source: str = "<array>",
    mirror_rtol: float = MIRROR_RTOL,
) -> ModeSet:
    """Modes from an array of complex frequencies.

    Parameters
    ----------
    values : array_like of complex
        The complex values z in ``unit``/``quantity``/``convention`` (Laplace: s).
    unit : str
        ``Hz``, ``kHz``, ``MHz``, ``GHz`` or ``rad/s`` (default).
    quantity : str, optional
        ``f`` or ``omega``; default ``omega`` for rad/s, ``f`` for hertz units.
    convention : str
        ``exp(-iwt)`` (default), ``exp(+iwt)`` or ``laplace``.
    sigma_re, sigma_im : array_like or float, optional
        1σ of Re z and Im z, in the unit of the values (NaN: not given).
    dataset : array_like of str or str, optional
        Labels (default ``"0"``).
    source : str
        Name used in messages.
    mirror_rtol : float
        Relative tolerance for recognising 3rd-quadrant mirrors.

    Returns
    -------
    ModeSet
        ω in rad/s (e^{-iωt}) and σ in rad/s; ``row`` numbers the values from 1.
    """
    ctx = _Context(source)
    try:
        z = np.asarray(values, dtype=complex).ravel()
    except (TypeError, ValueError):
        raise InputError("values must be an array of complex numbers", file=source,
                         parameter="values") from None
    n = z.size
    frame = {"re": z.real, "im": z.imag}
    for name, sig in (("re_err", sigma_re), ("im_err", sigma_im)):
        if sig is not None:
            try:
                frame[name] = np.broadcast_to(np.asarray(sig, dtype=float), (n,))
            except (TypeError, ValueError):
                raise InputError(f"must be a number or an array of {n} numbers", file=source,
                                 parameter=name.replace("re_err", "sigma_re")
                                 .replace("im_err", "sigma_im")) from None
    label = None
    if dataset is not None and np.ndim(dataset) > 0:
        labels = np.asarray(dataset, dtype=object).ravel()
        if labels.size != n:
            raise InputError(f"has {labels.size} labels for {n} values", file=source,
                             parameter="dataset")
        frame["dataset"] = labels.astype(str)
    else:
        label = dataset
    df = pd.DataFrame(frame)
    conv = _pick("convention", convention, {}, parse_convention, ctx)
    if conv.value not in CONVENTIONS:
        raise InputError(f"must be one of {', '.join(CONVENTIONS)} for complex values",
                         file=source, parameter="convention")
    return _build(df, ctx, unit=_pick("unit", unit, {}, parse_unit, ctx),
                  quantity=_pick("quantity", quantity, {}, parse_quantity, ctx),
                  convention=conv, label=_label_setting(label, {}, ctx), default_label="0",
                  meta={}, mirror_rtol=_check_rtol(mirror_rtol, source))


def _divide_exactly(v: np.ndarray, c: float) -> np.ndarray:
    """x with fl(x·c) == v where such a neighbour of v/c exists (the reader multiplies by c)."""
    x = v / c
    if c == 1.0:
        return x
    for cand in (np.nextafter(x, np.inf), np.nextafter(x, -np.inf)):
        off = x * c != v
        if not off.any():
            break
        x = np.where(off & (cand * c == v), cand, x)
    return x


def write_modes_csv(
    path: str | os.PathLike,
    omega: np.ndarray,
    *,
    unit: str = "rad/s",
    quantity: str = "omega",
    sigma_re: np.ndarray | float | None = None,
    sigma_im: np.ndarray | float | None = None,
    dataset: np.ndarray | str | None = None,
    mode_id: np.ndarray | None = None,
    header: Mapping[str, object] | None = None,
) -> Path:
    """Write modes in the CSV contract, atomically (temp file + ``os.replace``).

    Parameters
    ----------
    path : str or path-like
        Output file.
    omega : array_like of complex
        Angular frequencies in rad/s, e^{-iωt} (Im ω ≤ 0).
    unit, quantity : str
        Unit and quantity of the written numbers (``rad/s``/``omega`` by default;
        e.g. ``kHz``/``f`` writes f = ω/2π in kHz).
    sigma_re, sigma_im : array_like or float, optional
        1σ of Re ω and Im ω in rad/s; written as ``re_err``, ``im_err``.
    dataset : array_like of str or str, optional
        Labels, written as a ``dataset`` column.
    mode_id : array_like, optional
        Written as a ``mode_id`` column.
    header : mapping, optional
        Extra ``# key: value`` lines (keys other than unit, quantity, convention).

    Returns
    -------
    Path
        The written file. Numbers are written as the shortest text that reads
        back to the same double; with ``rad/s`` the ω read back by
        :func:`read_modes` is bit-for-bit identical, with other units the written
        value is chosen so that it is wherever a double allows (else within 1 ulp).
    """
    path = Path(path)
    src = str(path)
    try:
        w = np.asarray(omega, dtype=complex).ravel()
    except (TypeError, ValueError):
        raise InputError("must be an array of complex numbers", file=src,
                         parameter="omega") from None
    if not np.isfinite(w).all():
        raise InputError(f"entry {_first(~np.isfinite(w))} is not finite", file=src,
                         parameter="omega")
    n = w.size
    try:
        u, q = parse_unit(unit), parse_quantity(quantity)
        c = frequency_factor(u, q)
    except ValueError as exc:
        raise InputError(str(exc), file=src, parameter="unit") from None
    cols: dict[str, np.ndarray] = {"re": _divide_exactly(w.real, c),
                                   "im": _divide_exactly(w.imag, c)}
    for name, sig in (("re_err", sigma_re), ("im_err", sigma_im)):
        if sig is None:
            continue
        try:
            s = np.broadcast_to(np.asarray(sig, dtype=float), (n,))
        except (TypeError, ValueError):
            raise InputError(f"must be a number or {n} numbers", file=src,
                             parameter=name) from None
        if (s < 0).any() or np.isinf(s).any():
            raise InputError("uncertainties must be >= 0 and finite (NaN: none)", file=src,
                             parameter=name)
        cols[name] = s / c
    if dataset is not None:
        labels = np.broadcast_to(np.asarray(dataset, dtype=object), (n,)).astype(str)
        if (np.char.strip(labels.astype(str)) == "").any():
            raise InputError("an empty dataset label", file=src, parameter="dataset")
        cols["dataset"] = labels
    if mode_id is not None:
        ids = np.asarray(mode_id, dtype=object).ravel()
        if ids.size != n:
            raise InputError(f"has {ids.size} entries for {n} modes", file=src,
                             parameter="mode_id")
        cols["mode_id"] = ids
    lines = [f"# unit: {u}", f"# quantity: {q}", "# convention: exp(-iwt)"]
    for key, value in (header or {}).items():
        k, v = str(key).strip(), str(value)
        if k.lower() in ("unit", "quantity", "convention") or not _KEY.match(f"# {k}: x"):
            raise InputError(f"header key {key!r} is reserved or not a simple name", file=src,
                             parameter="header")
        if k.lower() == "dataset" and dataset is not None:
            raise InputError("header key 'dataset' with a dataset column", file=src,
                             parameter="header")
        if "\n" in v or "\r" in v:
            raise InputError(f"header value for {key!r} spans lines", file=src,
                             parameter="header")
        lines.append(f"# {k}: {v}")
    return write_csv(path, pd.DataFrame(cols), header_lines=lines)
