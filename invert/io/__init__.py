"""Reading and writing measured complex frequencies: the CSV contract, units, conventions.

The package by role: :mod:`invert.io.headers` (the ``# key: value`` lines, conventions,
settings), :mod:`invert.io.columns` (column names read and written), :mod:`invert.io.cells`
(numbers from cells), :mod:`invert.io.forms` (each form to ω), :mod:`invert.io.pairing`
(signs, mirrored partners), :mod:`invert.io.reader` and :mod:`invert.io.writer`. Units are
:mod:`invert.common.units`; errors :mod:`invert.common.errors`. The contract is written in
docs/csv_contract.md, the conventions in docs/conventions.md.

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

from invert.common.errors import InputError, InputWarning, MirroredModeWarning
from invert.common.units import UNITS, frequency_factor, parse_quantity, parse_unit
from invert.io.columns import DOS_COLUMNS, ERR_SUFFIXES, MODES_COLUMNS, OLD_FLAGS_COLUMN
from invert.io.headers import CONVENTIONS, parse_convention, read_header
from invert.io.pairing import IM_NSIGMA, IM_RTOL, MIRROR_RTOL
from invert.io.reader import modes_from_array, modes_from_frame, read_modes
from invert.io.writer import write_modes_csv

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
    "MODES_COLUMNS",
    "DOS_COLUMNS",
    "OLD_FLAGS_COLUMN",
]
