"""The cells of a measured-frequencies CSV read as numbers: real and complex columns, checked
cell by cell only once something is known to be wrong (the error names the row and column).
"""

from __future__ import annotations

import math
import re

import numpy as np
import pandas as pd

from invert.common.errors import InputError
from invert.io.headers import _Context

_NA_TEXT = frozenset({"", "nan", "na", "n/a", "none", "null"})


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

# ---------------------------------------------------------------------------------------
# Numbers
# ---------------------------------------------------------------------------------------

def _cplx(re_part: np.ndarray, im_part: np.ndarray) -> np.ndarray:
    """Complex array from its parts, component by component (keeps −0.0, no 0·∞)."""
    out = np.empty(np.shape(re_part), dtype=complex)
    out.real = re_part
    out.imag = im_part
    return out


def _complex_argument(values: object, source: str, parameter: str, message: str) -> np.ndarray:
    """``values`` as a flat complex array, else an InputError naming the file and parameter."""
    try:
        return np.asarray(values, dtype=complex).ravel()
    except (TypeError, ValueError):
        raise InputError(message, file=source, parameter=parameter) from None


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


