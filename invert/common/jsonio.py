"""JSON of every output: the one encoder (:func:`jsonable`) and writer.

Every JSON file granular-dos writes (``report.json`` of ``invert`` and
``poles``, ``validation.json``, ``ensemble.json``, the simulator's files) is made
of :func:`jsonable` output: numpy scalars and arrays become Python numbers and
lists, NaN and ±inf become ``null``, a complex number becomes ``[re, im]``. No
paper equation lives here; this module imports nothing of the project.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from invert.common.files import write_text

__all__ = ["dumps_json", "jsonable", "write_json"]


def jsonable(obj: Any) -> Any:
    """Convert to plain JSON types, keeping key order; NaN and ±inf become None.

    A complex number becomes ``[re, im]``; a path its text; any other object
    without a ``to_dict()`` its ``str``.

    Parameters
    ----------
    obj : any
        Nested dicts, lists, tuples, numpy scalars and arrays, objects with a
        ``to_dict()`` method, dataclasses.

    Returns
    -------
    Any
        The same structure with only dict, list, str, int, float, bool, None.
    """
    if obj is None or isinstance(obj, (bool, str)):
        return obj
    if isinstance(obj, (np.bool_,)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        x = float(obj)
        return x if math.isfinite(x) else None
    if isinstance(obj, (complex, np.complexfloating)):
        return [jsonable(obj.real), jsonable(obj.imag)]
    if isinstance(obj, Mapping):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, np.ndarray):
        return [jsonable(v) for v in obj.tolist()]
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if hasattr(obj, "to_dict") and not isinstance(obj, pd.DataFrame):
        return jsonable(obj.to_dict())
    if isinstance(obj, os.PathLike):
        return os.fspath(obj)
    return str(obj)


def dumps_json(obj: Any, *, indent: int = 2) -> str:
    """Serialise to JSON text: key order kept, floats at repr precision, UTF-8 as is.

    Parameters
    ----------
    obj : any
        Anything :func:`jsonable` takes.
    indent : int
        Spaces per level (report.json: 2).

    Returns
    -------
    str
        Ending with a newline.
    """
    return json.dumps(jsonable(obj), indent=indent, ensure_ascii=False, allow_nan=False) + "\n"


def write_json(path: str | os.PathLike, obj: Any, *, indent: int = 2) -> Path:
    """Write :func:`dumps_json` of ``obj`` atomically.

    Parameters
    ----------
    path : path-like
        Destination.
    obj : any
        Anything :func:`jsonable` takes.
    indent : int
        Spaces per level.

    Returns
    -------
    Path
    """
    return write_text(path, dumps_json(obj, indent=indent))
