"""Measured effective-mass spectra M̃(ω): the :class:`Spectrum` data and its CSV reader.

An effective-mass experiment (a grain-filled cup shaken vertically) measures
M̃(ω) = F/(−ω²U) on a grid of real frequencies; with the time dependence
e^{-iωt} of the whole project (Johnson, Hu & Makse, PRE 91, 062208 (2015),
Sec. II A) a passive medium has Im M̃ ≥ 0 for ω > 0 and its poles are the damped
frequencies ω_n (Im ω_n < 0) that ``granular-dos invert`` takes as input.

The CSV contract (the same ``# key: value`` header lines as the modes CSV of
:mod:`invert.io`; column names case-insensitive, spaces read as ``_``)
--------------------------------------------------------------------------
* frequency: one of ``f``/``freq``/``frequency`` (unit and quantity from
  ``# unit:``/``# quantity:`` or the flags; default Hz, cyclic), ``omega``/``w``
  (default rad/s, angular), or a column that names its unit: ``frequency_hz``,
  ``f_hz``, ``f_khz``, ``f_mhz``, ``omega_rad_s`` (the unit is then fixed; a
  contradicting ``# unit:`` is an error).
* M̃ as real and imaginary part: ``re``/``im`` (also ``real``/``imag``,
  ``m_re``/``m_im``), ``re_kg``/``im_kg`` (kg) or ``re_norm``/``im_norm``
  (M̃/M_grains); or as magnitude and phase: ``abs``/``mag``/``magnitude``
  (``abs_kg``) with ``phase``/``arg`` (unit from ``# phase_unit: deg|rad`` or
  the flag) or ``phase_deg``/``phase_rad``.
* optional 1σ: ``re_err``/``im_err`` (σ of Re and Im M̃), ``err``/``sigma``
  (the same σ for both parts), or ``abs_err``/``phase_err`` for the
  magnitude/phase form (propagated to first order to σ of Re and Im, the
  Re–Im correlation dropped).
* optional ``dataset`` column (several spectra in one file); the simulator's
  ``xi_s`` column plays that role (label ``xi=<value> s``).
* ``# convention:`` ``exp(-iwt)`` (default) or ``exp(+iwt)``/``laplace``
  (H(s) on s = iω, i.e. e^{+iωt}): the latter are conjugated into e^{-iωt}
  with a note. Only the first word of the value is read, so the simulator's
  ``# convention: exp(-iwt) (Im M~ >= 0 for passive damping)`` parses. Without
  a stated convention, data with Im M̃ < 0 at most frequencies are taken as
  e^{+iωt} and converted, with a note; with ``exp(-iwt)`` stated, such data are
  an error (a passive medium has Im M̃ ≥ 0).
* ``# grain_mass_kg:`` (written by the simulator) gives the grain mass, the
  scale of "visible" modal masses; ``# mass_unit:`` names the unit of M̃ for
  the generic columns (default: the columns' own, else "arbitrary").

Several frequency or M̃ columns (the simulator writes ``frequency_hz`` and
``omega_rad_s``, ``re_kg``/``im_kg`` and ``re_norm``/``im_norm``, ``abs_kg``):
the first of the lists above is used and the others are named in a note as
redundant; any other column not used is named in a warning. Rows are sorted by
frequency within each dataset. Bad input raises :class:`invert.io.InputError`
naming the file, the data row (1 = first line after the column names) and the
column: text where a number belongs, NaN, a negative frequency, a frequency
given twice in one dataset, a negative σ, fewer than :data:`MIN_POINTS` rows.
"""

from __future__ import annotations

import csv
import math
import os
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from invert.common.errors import InputError
from invert.common.units import frequency_factor, parse_quantity, parse_unit
from invert.io.cells import _real_column
from invert.io.columns import _norm_name
from invert.io.headers import _Context, _read_header, _separator, parse_convention

__all__ = ["Spectrum", "SpectrumWarning", "read_spectrum", "spectrum_from_arrays",
           "looks_like_spectrum", "MIN_POINTS"]

#: Fewest frequencies a spectrum may have (a pole pair and a constant need 5 real numbers).
MIN_POINTS = 8


class SpectrumWarning(UserWarning):
    """A note about how a spectrum file was read (unused column, converted convention)."""


@dataclass(frozen=True)
class Spectrum:
    """One measured spectrum M̃(ω) in the project's convention e^{-iωt}.

    Attributes
    ----------
    omega : ndarray of float, shape (k,)
        Angular frequency in rad/s, ascending, ≥ 0.
    mass : ndarray of complex, shape (k,)
        M̃(ω) in :attr:`mass_unit` (Im M̃ ≥ 0 for a passive medium).
    sigma_re, sigma_im : ndarray of float, shape (k,)
        1σ of Re M̃ and Im M̃ in :attr:`mass_unit` (NaN: not given).
    name : str
        Dataset label.
    source : str
        File the spectrum came from.
    unit, quantity : str
        Frequency unit and quantity of the input (for reports and ``poles.csv``).
    mass_unit : str
        Unit of M̃ (``kg``, ``M_grains`` or what the header says).
    grain_mass : float or None
        Grain mass M_grains in :attr:`mass_unit`, when known.
    rows : ndarray of int
        1-based data rows of the file, in the order of :attr:`omega`.
    notes : list of str
        How the file was read (conversions, redundant columns).
    """

    omega: np.ndarray
    mass: np.ndarray
    sigma_re: np.ndarray
    sigma_im: np.ndarray
    name: str = "0"
    source: str = "<array>"
    unit: str = "rad/s"
    quantity: str = "omega"
    mass_unit: str = "arbitrary"
    grain_mass: float | None = None
    rows: np.ndarray | None = None
    notes: list = field(default_factory=list)

    def __len__(self) -> int:
        return int(self.omega.size)

    @property
    def has_sigma(self) -> bool:
        """True when every point has a finite σ of both parts."""
        return bool(np.all(np.isfinite(self.sigma_re)) and np.all(np.isfinite(self.sigma_im)))

    @property
    def band(self) -> tuple[float, float]:
        """(lowest, highest) angular frequency in rad/s."""
        return float(self.omega[0]), float(self.omega[-1])


# ------------------------------------------------------------------------------ columns

_FREQ_COLUMNS: tuple[tuple[str, str | None, str | None], ...] = (
    # name, fixed unit, fixed quantity
    ("f", None, "f"), ("freq", None, "f"), ("frequency", None, "f"),
    ("omega", None, "omega"), ("w", None, "omega"),
    ("frequency_hz", "Hz", "f"), ("f_hz", "Hz", "f"), ("freq_hz", "Hz", "f"),
    ("f_khz", "kHz", "f"), ("frequency_khz", "kHz", "f"), ("f_mhz", "MHz", "f"),
    ("omega_rad_s", "rad/s", "omega"), ("omega_rad/s", "rad/s", "omega"),
)
_REIM_COLUMNS: tuple[tuple[str, str, str | None], ...] = (
    ("re", "im", None), ("real", "imag", None), ("m_re", "m_im", None),
    ("re_kg", "im_kg", "kg"), ("re_norm", "im_norm", "M_grains"),
)
_MAG_COLUMNS = (("abs", None), ("mag", None), ("magnitude", None), ("abs_kg", "kg"))
_PHASE_COLUMNS = (("phase", None), ("arg", None), ("phase_deg", "deg"), ("phase_rad", "rad"))
_SIGMA_COLUMNS = ("re_err", "im_err", "err", "sigma", "abs_err", "mag_err", "phase_err")
_DATASET_COLUMNS = ("dataset", "xi_s")
_PHASE_UNITS = {"deg": "deg", "degree": "deg", "degrees": "deg", "°": "deg",
                "rad": "rad", "radian": "rad", "radians": "rad"}


def _first_present(names: dict[str, str], options) -> list:
    return [opt for opt in options if opt[0] in names]


def looks_like_spectrum(path: str | os.PathLike) -> bool:
    """Whether a CSV file is an effective-mass spectrum rather than a list of modes.

    True for the simulator's schema (``# schema: granular-dos/effective-mass/1``),
    a ``# quantity_measured: effective mass`` line, or column names only a
    spectrum has (``re_kg``, ``abs``, ``mag``, ``phase``, ``frequency_hz``,
    ``omega_rad_s``, ``re_norm``); a file with ``f``, ``re``, ``im`` is ambiguous
    and needs ``--spectrum``.

    Parameters
    ----------
    path : path-like
        The file.

    Returns
    -------
    bool
    """
    ctx = _Context(str(path))
    try:
        header, _, _, column_line = _read_header(Path(path), ctx)
    except InputError:
        return False
    schema = header.get("schema", ("", 0))[0]
    if "effective-mass" in schema:
        return True
    if "effective mass" in header.get("quantity_measured", ("", 0))[0].lower():
        return True
    if column_line is None:
        return False
    names = {_norm_name(n) for n in next(csv.reader([column_line.rstrip("\r\n")],
                                                    delimiter=_separator(column_line)))}
    only_spectrum = {"re_kg", "im_kg", "abs", "mag", "magnitude", "phase", "phase_deg",
                     "phase_rad", "abs_kg", "frequency_hz", "omega_rad_s", "re_norm"}
    return bool(names & only_spectrum)


def _fixed_convention(text: str) -> str:
    """The first word of a ``# convention:`` value, parsed (``exp(-iwt) (Im M~ ...)``)."""
    word = str(text).strip().split()[0] if str(text).strip() else ""
    conv = parse_convention(word)
    if conv not in ("exp(-iwt)", "exp(+iwt)", "laplace"):
        raise ValueError(f"convention {text!r} is not one of exp(-iwt), exp(+iwt), laplace "
                         "for a spectrum")
    return conv


def read_spectrum(
    path: str | os.PathLike,
    *,
    unit: str | None = None,
    quantity: str | None = None,
    convention: str | None = None,
    phase_unit: str | None = None,
    mass_unit: str | None = None,
) -> list[Spectrum]:
    """Read one or several spectra M̃(ω) from a CSV file (contract: module docstring).

    Parameters
    ----------
    path : path-like
        The CSV file.
    unit : str, optional
        Frequency unit (Hz, kHz, MHz, rad/s) of a generic frequency column; wins
        over ``# unit:``.
    quantity : str, optional
        ``f`` (cyclic) or ``omega`` (angular); wins over ``# quantity:``.
    convention : str, optional
        ``exp(-iwt)``, ``exp(+iwt)`` or ``laplace``; wins over ``# convention:``.
    phase_unit : {"deg", "rad"}, optional
        Unit of a ``phase`` column; wins over ``# phase_unit:``.
    mass_unit : str, optional
        Unit of M̃ for the generic columns; wins over ``# mass_unit:``.

    Returns
    -------
    list of Spectrum
        One per dataset, in order of first appearance; ω in rad/s, e^{-iωt}.

    Raises
    ------
    InputError
        Naming file, row and column (or the header line / parameter).

    Warns
    -----
    SpectrumWarning
        For columns left unused, a converted convention, redundant columns.
    """
    path = Path(path)
    ctx = _Context(str(path))
    if path.is_dir():
        raise ctx.err("is a directory, not a CSV file")
    if not path.exists():
        raise ctx.err("no such file")
    header, _comments, skip, column_line = _read_header(path, ctx)
    if column_line is None:
        raise ctx.err("empty file: no column names and no data rows")

    def pick(name, arg, parser):
        if arg is not None:
            try:
                return parser(arg), "argument", None
            except ValueError as exc:
                raise InputError(str(exc), file=ctx.source, parameter=name) from None
        if name in header:
            text, line = header[name]
            try:
                return parser(text), "header", line
            except ValueError as exc:
                raise InputError(f"header '# {name}: {text}': {exc}", file=ctx.source,
                                 line=line) from None
        return None, "default", None

    unit_s = pick("unit", unit, parse_unit)
    quantity_s = pick("quantity", quantity, parse_quantity)
    conv_s = pick("convention", convention, _fixed_convention)
    phase_s = pick("phase_unit", phase_unit, _parse_phase_unit)
    mass_unit_s = pick("mass_unit", mass_unit, lambda t: str(t).strip() or "arbitrary")
    grain = None
    if "grain_mass_kg" in header:
        text, line = header["grain_mass_kg"]
        try:
            grain = float(text)
            if not (math.isfinite(grain) and grain > 0):
                raise ValueError
        except ValueError:
            raise InputError(f"header '# grain_mass_kg: {text}' is not a positive number",
                             file=ctx.source, line=line) from None
    sep = _separator(column_line)
    raw_names = next(csv.reader([column_line.rstrip("\r\n")], delimiter=sep))
    names = {}
    for n in raw_names:
        key = _norm_name(n)
        if key in names:
            raise ctx.err(f"column {n!r} given twice")
        names[key] = n
    try:
        df = pd.read_csv(path, sep=sep, skiprows=skip, na_filter=False, encoding="utf-8-sig",
                         dtype={names[k]: str for k in _DATASET_COLUMNS if k in names} or None)
    except pd.errors.ParserError as exc:
        raise ctx.err(f"cannot parse the CSV: {' '.join(str(exc).split())}") from None
    except (pd.errors.EmptyDataError, UnicodeDecodeError, OSError, ValueError) as exc:
        raise ctx.err(f"cannot parse the CSV: {exc}") from None
    if len(df) == 0:
        raise ctx.err("no data rows (only the column names)")
    notes: list[str] = []
    used: set[str] = set()

    # frequency
    freq = _first_present(names, _FREQ_COLUMNS)
    if not freq:
        raise ctx.err("no frequency column: need f (or freq, frequency, frequency_hz, "
                      "f_khz, ...) or omega (omega_rad_s); columns found: "
                      + ", ".join(repr(n) for n in raw_names))
    fname, funit, fqty = freq[0]
    if len(freq) > 1:
        notes.append("frequency from column " + repr(names[fname]) + "; "
                     + ", ".join(repr(names[f[0]]) for f in freq[1:]) + " not used (redundant)")
        used.update(f[0] for f in freq[1:])
    used.add(fname)
    if funit is not None:
        for label, (val, src, line), fixed in (("unit", unit_s, funit),
                                               ("quantity", quantity_s, fqty)):
            if val is not None and val != fixed:
                raise InputError(f"{label} {val!r} ({src}) contradicts column "
                                 f"{names[fname]!r}, which is in {fixed}", file=ctx.source,
                                 line=line, parameter=label if src == "argument" else None)
        u, q = funit, fqty
    else:
        u, q = unit_s[0], quantity_s[0]
        if u is None and q is None:
            u, q = ("Hz", "f") if fqty == "f" else ("rad/s", "omega")
            if fqty == "f":
                notes.append(f"frequency column {names[fname]!r} read as cyclic f in Hz "
                             "(no '# unit:' given)")
        elif u is None:
            u = "Hz" if q == "f" else "rad/s"
        elif q is None:
            q = "omega" if u == "rad/s" else "f"
    try:
        c = frequency_factor(u, q)
    except ValueError as exc:
        raise InputError(str(exc), file=ctx.source, line=unit_s[2]) from None
    fcol = names[fname]
    fval = _real_column(df[fcol], fcol, ctx)
    if (fval < 0).any():
        i = int(np.flatnonzero(fval < 0)[0])
        raise ctx.err(f"frequency {float(fval[i])!r} is negative", row=i + 1, column=fcol)
    omega = c * fval

    # M~
    reim = _first_present(names, _REIM_COLUMNS)
    mags = _first_present(names, _MAG_COLUMNS)
    phases = _first_present(names, _PHASE_COLUMNS)
    col_unit = None
    sig_re = sig_im = None
    if reim:
        rname, iname, col_unit = reim[0]
        rcol, icol = names[rname], names[iname]
        mass = _real_column(df[rcol], rcol, ctx) + 1j * _real_column(df[icol], icol, ctx)
        used.update((rname, iname))
        extra = [r[0] for r in reim[1:]] + [r[1] for r in reim[1:]] + [m[0] for m in mags]
        extra += [p[0] for p in phases]
        if extra:
            notes.append(f"M~ from columns {rcol!r}, {icol!r}; "
                         + ", ".join(repr(names[e]) for e in extra) + " not used (redundant)")
            used.update(extra)
        mcol_for_sign = icol
        form = "re/im"
    elif mags and phases:
        mname, col_unit = mags[0]
        pname, punit = phases[0]
        mcol, pcol = names[mname], names[pname]
        mag = _real_column(df[mcol], mcol, ctx)
        if (mag < 0).any():
            i = int(np.flatnonzero(mag < 0)[0])
            raise ctx.err(f"magnitude {float(mag[i])!r} is negative", row=i + 1, column=mcol)
        ph = _real_column(df[pcol], pcol, ctx)
        if punit is None:
            punit = phase_s[0]
            if punit is None:
                raise ctx.err("the phase unit is not stated: give '# phase_unit: deg' or "
                              "'rad' (or --phase-unit), or name the column phase_deg or "
                              "phase_rad", column=pcol)
        elif phase_s[0] is not None and phase_s[0] != punit:
            raise InputError(f"phase unit {phase_s[0]!r} contradicts column {pcol!r}",
                             file=ctx.source, line=phase_s[2])
        phi = np.deg2rad(ph) if punit == "deg" else ph
        mass = mag * np.exp(1j * phi)
        used.update((mname, pname))
        mcol_for_sign = pcol
        form = "mag/phase"
        if "abs_err" in names or "mag_err" in names or "phase_err" in names:
            ename = "abs_err" if "abs_err" in names else "mag_err"
            s_a = (_sigma(df, names, ename, ctx) if ename in names
                   else np.zeros(mag.size))
            s_p = _sigma(df, names, "phase_err", ctx) if "phase_err" in names \
                else np.zeros(mag.size)
            if punit == "deg":
                s_p = np.deg2rad(s_p)
            sig_re = np.hypot(np.cos(phi) * s_a, mag * np.sin(phi) * s_p)
            sig_im = np.hypot(np.sin(phi) * s_a, mag * np.cos(phi) * s_p)
            used.update(k for k in ("abs_err", "mag_err", "phase_err") if k in names)
    else:
        raise ctx.err("no columns giving M~: need re, im (re_kg, im_kg or re_norm, im_norm) "
                      "or abs with phase; columns found: "
                      + ", ".join(repr(n) for n in raw_names))
    n = mass.size
    if sig_re is None:
        if "re_err" in names or "im_err" in names:
            if form != "re/im":
                raise ctx.err("re_err/im_err belong to the re/im form; the magnitude/phase "
                              "form takes abs_err and phase_err",
                              column=names.get("re_err", names.get("im_err")))
            if not ("re_err" in names and "im_err" in names):
                raise ctx.err("give both re_err and im_err (or one err column)",
                              column=names.get("re_err", names.get("im_err")))
            sig_re = _sigma(df, names, "re_err", ctx)
            sig_im = _sigma(df, names, "im_err", ctx)
            used.update(("re_err", "im_err"))
        elif "err" in names or "sigma" in names:
            key = "err" if "err" in names else "sigma"
            sig_re = sig_im = _sigma(df, names, key, ctx)
            used.add(key)
        else:
            sig_re = sig_im = np.full(n, np.nan)
    for k in ("abs_err", "mag_err", "phase_err"):
        if k in names and k not in used:
            raise ctx.err(f"column {names[k]!r} belongs to the magnitude/phase form",
                          column=names[k])

    # convention
    conv, csrc, cline = conv_s
    if conv in ("exp(+iwt)", "laplace"):
        mass = np.conj(mass)
        notes.append(f"M~ converted from {conv} ({csrc}) to exp(-iwt) (complex conjugate)")
    pos = omega > 0
    neg_frac = float(np.mean(mass.imag[pos] < 0)) if pos.any() else 0.0
    if neg_frac > 0.5:
        if conv is None:
            mass = np.conj(mass)
            notes.append(f"Im M~ < 0 at {100 * neg_frac:.0f} % of the frequencies and no "
                         "'# convention:' given: read as exp(+iwt) and converted to "
                         "exp(-iwt) (a passive medium has Im M~ >= 0 under exp(-iwt))")
        else:
            i = int(np.flatnonzero(pos & (mass.imag < 0))[0])
            raise ctx.err(f"Im M~ < 0 at {100 * neg_frac:.0f} % of the frequencies under "
                          f"the stated convention {conv!r}: an active medium, or the other "
                          "sign convention (give '# convention: exp(+iwt)' or --convention)",
                          row=i + 1, column=mcol_for_sign)

    # datasets
    dname = next((d for d in _DATASET_COLUMNS if d in names), None)
    if dname is not None:
        dcol = names[dname]
        labels = df[dcol].astype(str).str.strip().to_numpy(dtype=object)
        empty = labels == ""
        if empty.any():
            raise ctx.err("an empty dataset label", row=int(np.flatnonzero(empty)[0]) + 1,
                          column=dcol)
        if dname == "xi_s":
            labels = np.array([f"xi={float(v):.6g} s" if not _bad_float(v) else v
                               for v in labels], dtype=object)
        used.add(dname)
    else:
        labels = np.full(n, str(header.get("dataset", (path.stem, 0))[0]), dtype=object)
    for k in _DATASET_COLUMNS:
        if k in names and k not in used:
            notes.append(f"column {names[k]!r} not used (the dataset is given by "
                         f"{names[dname]!r})")
            used.add(k)
    unused = [names[k] for k in names if k not in used]
    if unused:
        warnings.warn(SpectrumWarning(f"{ctx.source}: column(s) "
                                      + ", ".join(repr(x) for x in unused) + " not used"),
                      stacklevel=2)
    munit = mass_unit_s[0] or col_unit or "arbitrary"
    if col_unit is not None and mass_unit_s[0] is not None and mass_unit_s[0] != col_unit:
        raise InputError(f"mass unit {mass_unit_s[0]!r} contradicts the columns' {col_unit}",
                         file=ctx.source, line=mass_unit_s[2])
    gm = grain
    if gm is not None and munit == "M_grains":
        gm = 1.0
    elif gm is not None and munit not in ("kg",):
        gm = None
    out = []
    rows_all = np.arange(1, n + 1)
    for label in dict.fromkeys(labels.tolist()):
        sel = np.flatnonzero(labels == label)
        order = sel[np.argsort(omega[sel], kind="stable")]
        w = omega[order]
        dup = np.flatnonzero(np.diff(w) == 0)
        if dup.size:
            i = int(order[dup[0] + 1])
            raise ctx.err(f"frequency {float(fval[i])!r} given twice in dataset {label!r}",
                          row=i + 1, column=fcol)
        if w.size < MIN_POINTS:
            raise ctx.err(f"dataset {label!r} has {w.size} frequencies; at least "
                          f"{MIN_POINTS} are needed", row=int(sel[-1]) + 1)
        if not np.all(order[:-1] < order[1:]):
            notes_ds = notes + [f"rows of dataset {label!r} sorted by frequency"]
        else:
            notes_ds = list(notes)
        out.append(Spectrum(omega=w, mass=mass[order], sigma_re=np.asarray(sig_re)[order],
                            sigma_im=np.asarray(sig_im)[order], name=str(label),
                            source=ctx.source, unit=u, quantity=q, mass_unit=munit,
                            grain_mass=gm, rows=rows_all[order], notes=notes_ds))
    for note in notes:
        warnings.warn(SpectrumWarning(f"{ctx.source}: {note}"), stacklevel=2)
    return out


def _bad_float(v) -> bool:
    try:
        float(v)
    except (TypeError, ValueError):
        return True
    return False


def _parse_phase_unit(text: str) -> str:
    key = str(text).strip().lower()
    if key not in _PHASE_UNITS:
        raise ValueError(f"unknown phase unit {text!r}; use deg or rad")
    return _PHASE_UNITS[key]


def _sigma(df: pd.DataFrame, names: dict, key: str, ctx: _Context) -> np.ndarray:
    col = names[key]
    s = _real_column(df[col], col, ctx, na_ok=True)
    bad = s < 0
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise ctx.err(f"{float(s[i])!r} is a negative uncertainty", row=i + 1, column=col)
    return np.array(s, dtype=float)


def spectrum_from_arrays(omega: np.ndarray, mass: np.ndarray, *,
                         sigma: np.ndarray | float | None = None,
                         name: str = "0", unit: str = "rad/s", quantity: str = "omega",
                         mass_unit: str = "kg", grain_mass: float | None = None) -> Spectrum:
    """A :class:`Spectrum` from arrays already in rad/s and e^{-iωt}.

    Parameters
    ----------
    omega : array of float
        Angular frequencies in rad/s (≥ 0, distinct; sorted here).
    mass : array of complex
        M̃(ω) in ``mass_unit``, e^{-iωt}.
    sigma : array or float, optional
        1σ of each of Re M̃ and Im M̃ (the same for both parts).
    name, unit, quantity, mass_unit : str
        Label and the units reports use (``unit``/``quantity`` only for display).
    grain_mass : float, optional
        M_grains in ``mass_unit``.

    Returns
    -------
    Spectrum
    """
    w = np.asarray(omega, dtype=float).ravel()
    m = np.asarray(mass, dtype=complex).ravel()
    if w.size != m.size:
        raise InputError(f"omega has {w.size} values and mass {m.size}", parameter="mass")
    if not (np.all(np.isfinite(w)) and np.all(np.isfinite(m))):
        raise InputError("omega and mass must be finite", parameter="omega")
    if (w < 0).any():
        raise InputError("omega must be >= 0 rad/s", parameter="omega")
    o = np.argsort(w, kind="stable")
    if np.any(np.diff(w[o]) == 0):
        raise InputError("a frequency is given twice", parameter="omega")
    if w.size < MIN_POINTS:
        raise InputError(f"{w.size} frequencies; at least {MIN_POINTS} are needed",
                         parameter="omega")
    s = (np.full(w.size, np.nan) if sigma is None
         else np.broadcast_to(np.asarray(sigma, dtype=float), w.shape).copy())
    if (s < 0).any():
        raise InputError("sigma must be >= 0", parameter="sigma")
    return Spectrum(omega=w[o], mass=m[o], sigma_re=s[o], sigma_im=s[o], name=name,
                    unit=unit, quantity=quantity, mass_unit=mass_unit, grain_mass=grain_mass,
                    rows=np.arange(1, w.size + 1)[o])

