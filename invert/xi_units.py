"""How a damping parameter ξ is written: the units every command accepts.

ξ is a time (s). With cyclic frequencies f = ω/2π the circle of Eq. 11 of
Johnson, Hu & Makse, PRE 91, 062208 (2015) reads |f + i/(2πξ)| = 1/(2πξ), so
the paper quotes 2πξ in ms beside f in kHz; that is the default of every command
(``--xi-unit 2pi-ms``). A unit ``2pi-X`` means the number is 2πξ in X.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ["XI_UNITS", "DEFAULT_XI_UNIT", "XI_UNIT_CHOICES", "xi_seconds"]

#: unit of a given number -> seconds of ξ per unit (the 2π forms divide by 2π).
XI_UNITS: dict[str, float] = {
    "s": 1.0, "ms": 1e-3, "us": 1e-6, "µs": 1e-6, "ns": 1e-9,
    "2pi-s": 1.0 / (2 * np.pi), "2pi-ms": 1e-3 / (2 * np.pi),
    "2pi-us": 1e-6 / (2 * np.pi), "2pi-µs": 1e-6 / (2 * np.pi),
    "2pi-ns": 1e-9 / (2 * np.pi),
}
#: The default of every command's ``--xi-unit``: 2πξ in ms, as the paper quotes it.
DEFAULT_XI_UNIT = "2pi-ms"
#: The spellings offered in ``--help`` (ASCII; ``µs`` is accepted too).
XI_UNIT_CHOICES = ("s", "ms", "us", "ns", "2pi-s", "2pi-ms", "2pi-us", "2pi-ns")


def xi_seconds(values: float | Sequence[float] | np.ndarray, unit: str) -> np.ndarray:
    """ξ in s from numbers given in ``unit``.

    Parameters
    ----------
    values : float or array_like
        The numbers as given (e.g. 2πξ in ms for ``unit="2pi-ms"``).
    unit : str
        A key of :data:`XI_UNITS`.

    Returns
    -------
    ndarray of float
        ξ in s.

    Raises
    ------
    ValueError
        For an unknown unit.
    """
    if unit not in XI_UNITS:
        raise ValueError(f"unknown xi unit {unit!r}; use one of {', '.join(XI_UNIT_CHOICES)}")
    return np.atleast_1d(np.asarray(values, dtype=float)) * XI_UNITS[unit]
