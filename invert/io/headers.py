"""The ``# key: value`` header of a measured-frequencies CSV, the sign conventions, and the
settings (unit, quantity, convention, dataset) with the source each came from.

The contract is written in docs/csv_contract.md; the conventions (e^{-iωt}, Sec. II A of
Johnson, Hu & Makse, PRE 91, 062208 (2015)) in docs/conventions.md.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from invert.common.errors import InputError
from invert.common.units import frequency_factor, parse_quantity, parse_unit

#: Conventions of the complex values (canonical names).
CONVENTIONS = ("exp(-iwt)", "exp(+iwt)", "laplace")
_CONVENTION_ALIASES = {
    "exp(-iwt)": "exp(-iwt)", "exp-iwt": "exp(-iwt)", "-iwt": "exp(-iwt)",
    "exp(iwt)": "exp(+iwt)", "exp(+iwt)": "exp(+iwt)", "expiwt": "exp(+iwt)",
    "exp+iwt": "exp(+iwt)", "+iwt": "exp(+iwt)", "iwt": "exp(+iwt)",
    "laplace": "laplace", "exp(st)": "laplace", "expst": "laplace", "s": "laplace",
    "zeta": "zeta", "q": "Q",
}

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


