"""Writing modes in the measured-frequencies CSV contract (docs/csv_contract.md), atomically,
so that :func:`~invert.io.read_modes` reads back the same doubles.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import pandas as pd

from invert.common.errors import InputError
from invert.common.files import write_csv
from invert.common.units import frequency_factor, parse_quantity, parse_unit
from invert.io.cells import _complex_argument, _first
from invert.io.headers import _KEY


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
    w = _complex_argument(omega, src, "omega", "must be an array of complex numbers")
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
