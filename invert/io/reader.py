"""Reading measured modes into a :class:`~invert.modes.ModeSet`: :func:`read_modes` (a CSV
file), :func:`modes_from_frame`, :func:`modes_from_array`.

The contract (docs/csv_contract.md) is summarised in :mod:`invert.io`.
"""

from __future__ import annotations

import csv
import math
import os
import re
import warnings
from pathlib import Path

import numpy as np
import pandas as pd

from invert.common.errors import InputError, InputWarning, MirroredModeWarning
from invert.common.units import parse_quantity, parse_unit
from invert.io.cells import _NA_TEXT, _complex_argument, _filled, _first
from invert.io.columns import _ERR_ROLES, _FORMS, ERR_SUFFIXES, _resolve_columns
from invert.io.forms import _convert
from invert.io.headers import (
    _KNOWN_KEYS,
    CONVENTIONS,
    _Context,
    _label_setting,
    _pick,
    _read_header,
    _separator,
    _Setting,
    _settings,
    parse_convention,
)
from invert.io.pairing import MIRROR_RTOL, _check_sign, _match_mirrors
from invert.modes import ModeSet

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


#: ``# schema:`` of the files ``granular-dos poles`` writes (poles.csv, docs/outputs.md).
POLES_SCHEMA_PREFIX = "granular-dos/poles/"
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
        # a poles.csv of `granular-dos poles`: its extra columns are the extraction's own
        ours = str(meta.get("schema", "")).startswith(POLES_SCHEMA_PREFIX)
        whose = "the pole extraction's " if ours else ""
        for c in unused:
            if not ours and _LOOKS_LIKE_SIGMA.search(c):
                hints.append(f"{c!r} looks like an uncertainty: name it one of "
                             f"{', '.join(errs)} (suffixes {', '.join(ERR_SUFFIXES)} are read)")
        warnings.warn(InputWarning(
            f"{ctx.source}: {whose}column{'s' if len(unused) > 1 else ''} "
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
    z = _complex_argument(values, source, "values", "values must be an array of complex numbers")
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


