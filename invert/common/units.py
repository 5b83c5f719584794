"""Every unit table and factor of granular-dos, once.

* frequency units of the measured-frequencies CSV (``# unit:``), their
  spellings and the factor c to angular frequency in rad/s (c = 2π·scale for a
  cyclic quantity f, c = scale for an angular one; docs/csv_contract.md);
* :data:`KHZ` = 2π·10³, rad/s per kHz of cyclic frequency;
* the display units of the human-readable outputs (:class:`DisplayUnits`: the
  input's frequency unit, ξ quoted as 2πξ in the reciprocal time unit);
* the units of a damping parameter ξ given on a command line (``--xi-unit``).

ξ is a time (s). With cyclic frequencies f = ω/2π the circle of Eq. 11 of
Johnson, Hu & Makse, PRE 91, 062208 (2015) reads |f + i/(2πξ)| = 1/(2πξ), so
the paper quotes 2πξ in ms beside f in kHz; that is the default of every command
(``--xi-unit 2pi-ms``). A unit ``2pi-X`` means the number is 2πξ in X. The
conventions are written in docs/conventions.md.

This module imports nothing of the project.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = [
    "DEFAULT_XI_UNIT",
    "DISPLAY_UNITS",
    "KHZ",
    "QUANTITY_ALIASES",
    "TIME_UNIT",
    "UNITS",
    "UNIT_ALIASES",
    "UNIT_MULTIPLIER",
    "XI_UNITS",
    "XI_UNIT_CHOICES",
    "DisplayUnits",
    "frequency_factor",
    "parse_quantity",
    "parse_unit",
    "xi_seconds",
]

# --------------------------------------------------------------------------- frequency

#: Frequency units and their scale to s⁻¹ (canonical spelling -> factor).
UNITS: dict[str, float] = {"Hz": 1.0, "kHz": 1e3, "MHz": 1e6, "GHz": 1e9, "rad/s": 1.0}
UNIT_ALIASES = {
    "hz": "Hz", "1/s": "Hz", "khz": "kHz", "mhz": "MHz", "ghz": "GHz",
    "rad/s": "rad/s", "rad/sec": "rad/s", "rad*s^-1": "rad/s", "rads^-1": "rad/s",
    "rad.s^-1": "rad/s", "radian/s": "rad/s", "radians/s": "rad/s",
}
QUANTITY_ALIASES = {
    "f": "f", "freq": "f", "frequency": "f", "cyclic": "f", "nu": "f",
    "omega": "omega", "w": "omega", "ω": "omega", "angular": "omega",
}
#: rad/s per kHz of cyclic frequency (f = ω/2π in kHz -> ω in rad/s).
KHZ = 2.0 * np.pi * 1e3


def parse_unit(text: str) -> str:
    """Canonical spelling of a frequency unit.

    Parameters
    ----------
    text : str
        ``Hz``, ``kHz``, ``MHz``, ``GHz`` or ``rad/s`` in any case (so ``mhz`` is MHz).

    Returns
    -------
    str
        The canonical spelling, a key of :data:`UNITS`.

    Raises
    ------
    ValueError
        For an unknown unit.
    """
    key = re.sub(r"\s+", "", str(text)).lower()
    if key not in UNIT_ALIASES:
        raise ValueError(f"unknown unit {text!r}; use one of Hz, kHz, MHz, GHz, rad/s")
    return UNIT_ALIASES[key]


def parse_quantity(text: str) -> str:
    """``"f"`` (cyclic frequency) or ``"omega"`` (angular frequency).

    Parameters
    ----------
    text : str
        ``f``/``freq``/``frequency``/``cyclic`` or ``omega``/``w``/``angular``.

    Returns
    -------
    str
        ``"f"`` or ``"omega"``.
    """
    key = re.sub(r"\s+", "", str(text)).lower()
    if key not in QUANTITY_ALIASES:
        raise ValueError(f"unknown quantity {text!r}; use 'f' (cyclic) or 'omega' (angular)")
    return QUANTITY_ALIASES[key]


def frequency_factor(unit: str, quantity: str) -> float:
    """Factor c taking a value in ``unit``/``quantity`` to angular frequency in rad/s.

    Parameters
    ----------
    unit : str
        A unit accepted by :func:`parse_unit`.
    quantity : str
        ``"f"`` (c = 2π·scale) or ``"omega"`` (c = scale).

    Returns
    -------
    float
        c in rad/s per input unit.
    """
    unit, quantity = parse_unit(unit), parse_quantity(quantity)
    if unit == "rad/s" and quantity == "f":
        raise ValueError("unit 'rad/s' is angular; it contradicts quantity 'f' (cyclic)")
    scale = UNITS[unit]
    return 2.0 * math.pi * scale if quantity == "f" else scale


# --------------------------------------------------------------------------- display

#: Frequency units of the human-readable outputs and their multiplier to Hz (cyclic) or
#: rad/s (angular): the input units and the scaled angular ones.
DISPLAY_UNITS: dict[str, float] = {**UNITS, "krad/s": 1e3, "Mrad/s": 1e6}
#: Frequency unit (lower case) -> multiplier to Hz (cyclic) or rad/s (angular).
UNIT_MULTIPLIER = {k.lower(): v for k, v in DISPLAY_UNITS.items()}
#: Multiplier of a frequency unit -> the reciprocal time unit (kHz -> ms).
TIME_UNIT = {1.0: "s", 1e3: "ms", 1e6: "µs", 1e9: "ns"}


@dataclass(frozen=True)
class DisplayUnits:
    """The input's units, used by every human-readable output.

    Attributes
    ----------
    unit : str
        Frequency unit of the input: ``Hz``, ``kHz``, ``MHz``, ``GHz``, ``rad/s``.
    quantity : str
        ``f`` (cyclic frequency, ω = 2πf) or ``omega`` (angular).

    Notes
    -----
    A value in SI (rad/s) times :attr:`freq_factor` is the value in the input's
    unit; ξ in s times :attr:`xi_factor` is 2πξ (cyclic input) or ξ (angular
    input) in the reciprocal time unit (kHz -> ms).
    """

    unit: str = "rad/s"
    quantity: str = "omega"

    @classmethod
    def from_input(cls, unit: str | None, quantity: str | None) -> DisplayUnits:
        """Normalise the unit and quantity an input declared.

        Parameters
        ----------
        unit : str or None
            ``Hz``, ``kHz``, ``MHz``, ``GHz``, ``rad/s`` (any case); None -> rad/s.
        quantity : str or None
            ``f`` or ``omega``; None -> ``omega`` for rad/s, ``f`` otherwise.
        """
        u = (unit or "rad/s").strip()
        key = u.lower()
        if key not in UNIT_MULTIPLIER:
            raise ValueError(f"unknown frequency unit {unit!r}")
        canonical = {k.lower(): k for k in DISPLAY_UNITS}[key]
        q = (quantity or ("omega" if "rad" in key else "f")).strip().lower()
        if q in ("omega", "w", "angular"):
            q = "omega"
        elif q in ("f", "cyclic", "freq", "frequency"):
            q = "f"
        else:
            raise ValueError(f"unknown quantity {quantity!r} (use f or omega)")
        if "rad" in key:
            q = "omega"
        return cls(unit=canonical, quantity=q)

    @property
    def multiplier(self) -> float:
        """The unit's multiplier (kHz -> 1e3)."""
        return UNIT_MULTIPLIER[self.unit.lower()]

    @property
    def cyclic(self) -> bool:
        """True when the input gave cyclic frequencies f = ω/2π."""
        return self.quantity == "f"

    @property
    def freq_factor(self) -> float:
        """Multiply rad/s by this to get the input's unit (1/(2π·1e3) for kHz)."""
        return 1.0 / ((2.0 * np.pi if self.cyclic else 1.0) * self.multiplier)

    @property
    def freq_symbol(self) -> str:
        """``f`` or ``ω``."""
        return "f" if self.cyclic else "ω"

    @property
    def freq_unit(self) -> str:
        """The frequency unit label (``kHz``, ``rad/s``)."""
        if self.cyclic and "rad" in self.unit:
            return "Hz"
        return self.unit

    @property
    def xi_factor(self) -> float:
        """Multiply ξ in s by this to get :attr:`xi_symbol` in :attr:`xi_unit`."""
        return (2.0 * np.pi if self.cyclic else 1.0) * self.multiplier

    @property
    def xi_symbol(self) -> str:
        """``2πξ`` (cyclic input) or ``ξ`` (angular input)."""
        return "2πξ" if self.cyclic else "ξ"

    @property
    def xi_unit(self) -> str:
        """Reciprocal of the frequency unit (kHz -> ms, rad/s -> s)."""
        return TIME_UNIT.get(self.multiplier, f"{1 / self.multiplier:g} s")

    @property
    def db_factor(self) -> float:
        """Multiply ΔB̃_nn in (rad/s)² by this for the unit of :attr:`db_label`."""
        return self.freq_factor ** 2

    @property
    def db_label(self) -> str:
        """Axis label of ΔB̃_nn in the input's unit."""
        if self.cyclic:
            return f"ΔB̃ₙₙ/(2π)²  ({self.freq_unit}²)"
        return f"ΔB̃ₙₙ  (({self.freq_unit})²)"

    def freq(self, omega: Any) -> Any:
        """Angular frequency in rad/s -> the input's unit."""
        return np.asarray(omega) * self.freq_factor if np.ndim(omega) else omega * self.freq_factor

    def xi(self, xi_s: Any) -> Any:
        """ξ in s -> 2πξ (or ξ) in :attr:`xi_unit`."""
        return xi_s * self.xi_factor


# --------------------------------------------------------------------------- ξ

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
