"""The machine-readable outputs of an inversion: the ``report.json`` dict, the CSV text of
``modes.csv`` and ``dos.csv`` (SI units, e^{-iωt}; docs/outputs.md), and reading
``modes.csv`` back.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from typing import Any

import pandas as pd

from invert.common.jsonio import jsonable
from invert.common.text import csv_cell

SCHEMA = "granular-dos/report/1"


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


