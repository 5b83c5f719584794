"""Property tests of invert.io (hypothesis): permutations, unit scaling, round trips."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pandas as pd
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from invert.io import (
    MirroredModeWarning,
    modes_from_array,
    modes_from_frame,
    read_modes,
    write_modes_csv,
)
from invert.modes import AXIS_RTOL

SETTINGS = settings(max_examples=60, deadline=None,
                    suppress_health_check=[HealthCheck.function_scoped_fixture])

magnitude = st.floats(min_value=1e-3, max_value=1e7, allow_nan=False, allow_infinity=False)
angle = st.floats(min_value=0.0, max_value=math.pi / 2, allow_nan=False)
mode = st.tuples(magnitude, angle).map(lambda t: t[0] * complex(math.cos(t[1]), -math.sin(t[1])))


@st.composite
def mode_lists(draw):
    """4th-quadrant modes (distinct), some of them also listed as their mirror −ω*,
    in two datasets."""
    base = draw(st.lists(mode, min_size=1, max_size=25, unique=True))
    labels = draw(st.lists(st.sampled_from(["a", "b"]), min_size=len(base),
                           max_size=len(base)))
    mirror = draw(st.lists(st.booleans(), min_size=len(base), max_size=len(base)))
    w = list(base) + [-z.conjugate() for z, k in zip(base, mirror, strict=True) if k]
    lab = list(labels) + [b for b, k in zip(labels, mirror, strict=True) if k]
    return np.array(w, dtype=complex), np.array(lab, dtype=object)


def _read(df: pd.DataFrame, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MirroredModeWarning)
        return modes_from_frame(df, **kw)


def _pairs(m) -> list:
    """The recognised (mirror, partner) pairs as values, with their dataset."""
    has = m.partner >= 0
    q, p = np.flatnonzero(has), m.partner[has]
    return sorted(zip(m.dataset[q].astype(str), m.omega[q].tolist(), m.omega[p].tolist(),
                      strict=True), key=lambda t: (t[0], t[1].real, t[1].imag))


@SETTINGS
@given(data=mode_lists(), seed=st.integers(0, 2**32 - 1))
def test_permuting_rows_gives_the_same_set(data, seed):
    w, lab = data
    perm = np.random.default_rng(seed).permutation(w.size)
    df = pd.DataFrame({"dataset": lab, "re": w.real, "im": w.imag})
    m1, m2 = _read(df), _read(df.iloc[perm])
    key = lambda m: sorted(zip(m.dataset.astype(str), m.omega.real, m.omega.imag,  # noqa: E731
                               strict=True))
    assert key(m1) == key(m2)
    assert _pairs(m1) == _pairs(m2)
    # every listed mirror off the imaginary axis is recognised (the base modes are
    # distinct); roots on the axis (overdamped) are their own mirrors and never paired
    off_axis = np.abs(w.real) > AXIS_RTOL * np.abs(w)
    assert int((m1.partner >= 0).sum()) == int(((w.real < 0) & off_axis).sum())
    # the rows follow the input's order
    np.testing.assert_array_equal(m2.omega, w[perm])
    np.testing.assert_array_equal(m2.row, np.arange(1, w.size + 1))


@SETTINGS
@given(w=st.lists(mode, min_size=1, max_size=30),
       unit=st.sampled_from(["Hz", "kHz", "MHz"]),
       k=st.integers(-6, 6))
def test_scaling_units(w, unit, k):
    """Values ×10^k in the same unit give ω ×10^k; Hz·10³ in kHz equals Hz."""
    w = np.array(w)
    base = modes_from_array(w, unit=unit, quantity="f")
    scaled = modes_from_array(w * 10.0**k, unit=unit, quantity="f")
    np.testing.assert_allclose(scaled.omega, base.omega * 10.0**k, rtol=1e-14)
    np.testing.assert_allclose(base.omega, 2 * math.pi * {"Hz": 1, "kHz": 1e3, "MHz": 1e6}[unit]
                               * w, rtol=1e-15)
    hz = modes_from_array(w * 1e3, unit="Hz", quantity="f")
    khz = modes_from_array(w, unit="kHz", quantity="f")
    np.testing.assert_allclose(hz.omega, khz.omega, rtol=1e-15)
    ang = modes_from_array(2 * math.pi * w, unit="Hz", quantity="omega")
    np.testing.assert_allclose(ang.omega, hz.omega / 1e3, rtol=1e-15)


finite = st.floats(allow_nan=False, allow_infinity=False, width=64)


@settings(max_examples=40, deadline=None)
@given(re=st.lists(finite, min_size=1, max_size=40), data=st.data())
def test_round_trip_is_bit_exact(tmp_path_factory, re, data):
    im = data.draw(st.lists(st.floats(max_value=0.0, allow_nan=False, allow_infinity=False),
                            min_size=len(re), max_size=len(re)))
    w = np.empty(len(re), dtype=complex)
    w.real, w.imag = re, im
    path = tmp_path_factory.mktemp("rt") / "m.csv"
    write_modes_csv(path, w)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MirroredModeWarning)
        m = read_modes(path)
    assert m.omega.real.tobytes() == w.real.tobytes()
    assert m.omega.imag.tobytes() == w.imag.tobytes()


@SETTINGS
@given(z=mode, spaces=st.booleans(), unit_i=st.booleans(), plus_minus=st.booleans(),
       parens=st.booleans())
def test_complex_string_spellings(z, spaces, unit_i, plus_minus, parens):
    re_s, im_s = repr(z.real), repr(abs(z.imag))
    sign = "+-" if plus_minus else "-"
    sep = " " if spaces else ""
    text = f"{re_s}{sep}{sign}{sep}{im_s}{'i' if unit_i else 'j'}"
    if parens:
        text = f"({text})"
    m = modes_from_frame(pd.DataFrame({"omega": [text, "1-1j"]}))
    assert m.omega[0] == complex(z.real, -abs(z.imag))
