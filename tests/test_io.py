"""Tests of invert.io: every input form against truth built here, errors, mirrors, writer.

The truth is independent of the module: complex frequencies are drawn here, the
(f_n, ζ) and (f_n, Q) forms are checked against the roots of the oscillator's
characteristic polynomial s² + 2ζω_n s + ω_n² = 0 (numpy.roots, e^{st}, ω = i s),
and σ propagation against central finite differences of that root.
"""

from __future__ import annotations

import math
import os
import warnings

import numpy as np
import pandas as pd
import pytest

from invert.io import (
    InputError,
    MirroredModeWarning,
    modes_from_array,
    modes_from_frame,
    read_modes,
    write_modes_csv,
)

TWO_PI = 2.0 * math.pi
SCALE = {"Hz": 1.0, "kHz": 1e3, "MHz": 1e6, "rad/s": 1.0}


def truth_modes(n: int = 40, seed: int = 1) -> np.ndarray:
    """Decaying modes in rad/s: underdamped (4th quadrant), two overdamped, one undamped."""
    rng = np.random.default_rng(seed)
    mag = rng.uniform(1e3, 5e4, n)
    angle = rng.uniform(0.01, 1.5, n)  # below the real axis, clear of the imaginary axis
    w = mag * np.exp(-1j * angle)
    return np.r_[w, -2.5e3j, -7.1e4j, 3.3e3 + 0j]


def fmt(x: float) -> str:
    return repr(float(x))


def write(tmp_path, text: str, name: str = "data.csv"):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def oscillator_omega(wn: float, zeta: float) -> complex:
    """ω = i s of a root of s² + 2ζω_n s + ω_n²: the 4th-quadrant root for ζ ≤ 1, and
    for ζ > 1 the root of larger |s| (the − branch)."""
    roots = np.roots([1.0, 2.0 * zeta * wn, wn * wn]).astype(complex)
    omegas = 1j * roots
    if zeta <= 1.0:
        return complex(omegas[np.argmax(omegas.real)])
    return complex(omegas[np.argmax(np.abs(omegas))])


# ---------------------------------------------------------------------------------------
# Every form gives the same ω
# ---------------------------------------------------------------------------------------

def _lines(header: list[str], cols: str, rows: list[str]) -> str:
    return "\n".join(header + [cols] + rows) + "\n"


@pytest.mark.parametrize("unit,quantity", [(u, q) for u in SCALE for q in ("f", "omega")
                                           if (u, q) != ("rad/s", "f")])  # that one: an error
def test_re_im_units_and_quantities(tmp_path, unit, quantity):
    w = truth_modes()
    c = SCALE[unit] * (TWO_PI if quantity == "f" else 1.0)
    rows = [f"{fmt(x.real / c)},{fmt(x.imag / c)}" for x in w]
    path = write(tmp_path, _lines([f"# unit: {unit}", f"# quantity: {quantity}"], "re,im", rows))
    m = read_modes(path)
    np.testing.assert_allclose(m.omega, w, rtol=1e-14, atol=0)
    assert m.unit == unit and m.quantity == quantity and m.convention == "exp(-iwt)"
    np.testing.assert_array_equal(m.row, np.arange(1, w.size + 1))


def test_complex_string_syntaxes(tmp_path):
    w = truth_modes(12)
    styles = [
        lambda z: f"{fmt(z.real)}{fmt(z.imag)}j" if z.imag < 0 else f"{fmt(z.real)}+{fmt(z.imag)}j",
        lambda z: f"{fmt(z.real)} + {fmt(z.imag)}i",       # spaces, i, "+ -"
        lambda z: f"{fmt(z.real)}+{fmt(z.imag)}j",         # "+-" glued
        lambda z: f"({fmt(z.real)}{'+' if z.imag >= 0 else ''}{fmt(z.imag)}J)",
    ]
    for k, style in enumerate(styles):
        rows = [f'"{style(z)}"' for z in w]
        path = write(tmp_path, _lines(["# unit: rad/s"], "Omega", rows), f"c{k}.csv")
        m = read_modes(path)
        np.testing.assert_array_equal(m.omega, w)


def test_complex_strings_minus_zero_and_pure_numbers(tmp_path):
    path = write(tmp_path, "omega\n-0\n-0j\n3\n-2.5j\n1e3-1e2j\n")
    m = read_modes(path)
    np.testing.assert_array_equal(m.omega, [0, 0, 3, -2.5j, 1e3 - 1e2j])


def test_natural_frequency_and_damping_ratio(tmp_path):
    """(f_n, ζ) in kHz, ζ from 0 to 3: ω from the characteristic polynomial's root."""
    fn = np.array([0.5, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0])
    zeta = np.array([0.0, 0.05, 0.3, 0.999, 1.0, 1.7, 3.0])
    rows = [f"{fmt(a)},{fmt(b)}" for a, b in zip(fn, zeta, strict=True)]
    path = write(tmp_path, _lines(["# unit: kHz"], "f_n,zeta", rows))
    m = read_modes(path)
    truth = [oscillator_omega(TWO_PI * 1e3 * a, b) for a, b in zip(fn, zeta, strict=True)]
    np.testing.assert_allclose(m.omega, truth, rtol=1e-7, atol=0)  # np.roots: ~1e-8 near ζ=1
    assert m.convention == "zeta" and m.unit == "kHz" and m.quantity == "f"
    # |ω| = ω_n and Im ω = −ζω_n where ζ ≤ 1 (the convention of docs/conventions.md)
    under = zeta <= 1
    np.testing.assert_allclose(np.abs(m.omega[under]), TWO_PI * 1e3 * fn[under], rtol=1e-14)
    np.testing.assert_allclose(m.omega.imag[under], -zeta[under] * TWO_PI * 1e3 * fn[under],
                               rtol=1e-14)
    # overdamped rows: on the axis, the − branch |ω| > ω_n
    assert np.all(m.omega.real[~under] == 0)
    assert np.all(np.abs(m.omega[~under]) > TWO_PI * 1e3 * fn[~under])


def test_all_forms_agree(tmp_path):
    """The same modes written in every form, unit, quantity and convention."""
    w = truth_modes()
    wu = w[(w.real > 0) & (w.imag < 0)]  # Q cannot hold the undamped mode (Q = ∞)
    files = {}

    def add(name, header, cols, rows):
        files[name] = write(tmp_path, _lines(header, cols, rows), name + ".csv")

    c = TWO_PI * 1e3  # kHz cyclic
    add("reim_khz", ["# unit: kHz", "# quantity: f"], "re,im",
        [f"{fmt(z.real / c)},{fmt(z.imag / c)}" for z in wu])
    add("plus", ["# convention: exp(+iwt)"], "RE , IM",
        [f"{fmt(z.real)},{fmt(-z.imag)}" for z in wu])
    s = -1j * wu  # e^{st} with ω = i s
    add("laplace", ["# unit: Hz", "# quantity: omega"], "s_re,s_im",
        [f"{fmt(x.real)},{fmt(x.imag)}" for x in s])
    add("laplace_reim", ["# convention: e^{st}"], "re,im",
        [f"{fmt(x.real)},{fmt(x.imag)}" for x in s])
    fn = np.abs(wu) / (TWO_PI * 1e6)  # MHz
    zeta = -wu.imag / np.abs(wu)
    add("zeta", ["# unit: MHz"], "f_n,zeta",
        [f"{fmt(a)},{fmt(b)}" for a, b in zip(fn, zeta, strict=True)])
    q = np.abs(wu) / (-2.0 * wu.imag)
    add("q", ["# unit: MHz", "# quantity: f"], "freq,Q",
        [f"{fmt(a)},{fmt(b)}" for a, b in zip(fn, q, strict=True)])
    add("omega_ghz_like", ["# unit: kHz", "# quantity: omega"], "omega",
        [f"{fmt(z.real / 1e3)}{fmt(z.imag / 1e3)}j" for z in wu])
    for name, path in files.items():
        m = read_modes(path)
        np.testing.assert_allclose(m.omega, wu, rtol=1e-12, atol=0, err_msg=name)


def test_natural_frequency_with_q_equals_zeta_form(tmp_path):
    fn = np.array([1.0, 2.0, 3.0])
    q = np.array([50.0, 0.5, 0.2])  # ζ = 0.01, 1, 2.5
    path = write(tmp_path, _lines([], "f_n,q", [f"{a},{b}" for a, b in zip(fn, q, strict=True)]))
    m = read_modes(path)  # default for f_n forms: Hz, cyclic
    assert (m.unit, m.quantity, m.convention) == ("Hz", "f", "Q")
    truth = [oscillator_omega(TWO_PI * a, 1 / (2 * b)) for a, b in zip(fn, q, strict=True)]
    np.testing.assert_allclose(m.omega, truth, rtol=1e-7)


# ---------------------------------------------------------------------------------------
# Defaults and precedence
# ---------------------------------------------------------------------------------------

def test_defaults(tmp_path):
    path = write(tmp_path, "re,im\n2.0,-0.5\n")
    m = read_modes(path)
    assert (m.unit, m.quantity, m.convention) == ("rad/s", "omega", "exp(-iwt)")
    assert m.omega[0] == 2.0 - 0.5j
    assert m.names == ["data"]  # the file's stem
    m = read_modes(path, unit="kHz")  # only a unit: hertz units mean cyclic
    assert m.quantity == "f"
    assert m.omega[0] == pytest.approx(TWO_PI * 1e3 * (2.0 - 0.5j), rel=1e-15)
    m = read_modes(path, quantity="f")  # only a quantity: f means Hz
    assert m.unit == "Hz" and m.omega[0] == pytest.approx(TWO_PI * (2.0 - 0.5j), rel=1e-15)


def test_arguments_win_over_header(tmp_path):
    text = ("# Unit : kHz\n# QUANTITY: f\n# convention: exp(+iwt)\n# dataset: from header\n"
            "# xi: 0.4 ms\n# note without key\nre,im\n1.5,0.25\n")
    path = write(tmp_path, text)
    m = read_modes(path)
    assert m.omega[0] == pytest.approx(TWO_PI * 1e3 * (1.5 - 0.25j), rel=1e-15)
    assert m.names == ["from header"] and m.meta["xi"] == "0.4 ms"
    assert "note without key" in m.meta["comments"]
    # the argument's exp(-iwt) wins: +0.25 is now a growing mode
    with pytest.raises(InputError, match="exp\\(\\+iwt\\)"):
        read_modes(path, unit="Hz", quantity="omega", convention="exp(-iwt)")
    m = read_modes(path, unit="MHz", quantity="omega", dataset="arg")
    assert m.omega[0] == pytest.approx(1e6 * (1.5 - 0.25j), rel=1e-15)
    assert (m.unit, m.quantity, m.convention) == ("MHz", "omega", "exp(+iwt)")
    assert m.names == ["arg"]


# ---------------------------------------------------------------------------------------
# Uncertainties
# ---------------------------------------------------------------------------------------

def _fd_sigma(fun, x, sx, h):
    """First-order σ of Re and Im of fun(x) by central differences: (σ_re, σ_im)."""
    out_re = out_im = 0.0
    for i in range(len(x)):
        xp, xm = list(x), list(x)
        xp[i] += h[i]
        xm[i] -= h[i]
        d = (fun(*xp) - fun(*xm)) / (2 * h[i])
        out_re += (d.real * sx[i]) ** 2
        out_im += (d.imag * sx[i]) ** 2
    return math.sqrt(out_re), math.sqrt(out_im)


def test_sigma_propagation_zeta_form(tmp_path):
    rows = [(1.0, 0.1, 0.01, 0.005), (2.0, 0.6, 0.02, 0.01), (1.5, 2.0, 0.003, 0.02)]
    text = _lines(["# unit: kHz"], "f_n,zeta,f_n_err,zeta_err",
                  [",".join(map(str, r)) for r in rows])
    m = read_modes(write(tmp_path, text))
    c = TWO_PI * 1e3
    for k, (fn, zeta, sf, sz) in enumerate(rows):
        sre, sim = _fd_sigma(lambda f, z: oscillator_omega(c * f, z), [fn, zeta], [sf, sz],
                             [1e-6 * fn, 1e-6])
        assert m.sigma_re[k] == pytest.approx(sre, rel=1e-5, abs=1e-9 * c)
        assert m.sigma_im[k] == pytest.approx(sim, rel=1e-5)


def test_sigma_propagation_q_form(tmp_path):
    rows = [(3.0, 20.0, 0.01, 2.0), (3.0, 0.4, 0.01, 0.05)]
    text = _lines([], "f_n,Q,f_n_err,q_err", [",".join(map(str, r)) for r in rows])
    m = read_modes(write(tmp_path, text))
    for k, (fn, q, sf, sq) in enumerate(rows):
        sre, sim = _fd_sigma(lambda f, qq: oscillator_omega(TWO_PI * f, 0.5 / qq), [fn, q],
                             [sf, sq], [1e-6 * fn, 1e-6 * q])
        assert m.sigma_re[k] == pytest.approx(sre, rel=1e-5, abs=1e-9)
        assert m.sigma_im[k] == pytest.approx(sim, rel=1e-5)


def test_sigma_complex_forms(tmp_path):
    # re/im in kHz cyclic: σ scale by 2π·10³
    m = read_modes(write(tmp_path, "# unit: kHz\nre,im,re_err,im_err\n1,-0.1,0.01,0.002\n"))
    assert m.sigma_re[0] == pytest.approx(TWO_PI * 10, rel=1e-15)
    assert m.sigma_im[0] == pytest.approx(TWO_PI * 2, rel=1e-15)
    # Laplace: Re ω = −Im s, Im ω = Re s, so the σ swap
    m = read_modes(write(tmp_path, "s_re,s_im,s_re_err,s_im_err\n-0.1,-1,0.002,0.01\n", "l.csv"))
    assert m.omega[0] == 1 - 0.1j
    assert (m.sigma_re[0], m.sigma_im[0]) == (0.01, 0.002)
    # one complex column with one isotropic σ; empty σ cell = none given
    m = read_modes(write(tmp_path, "omega,omega_err\n1-0.1j,0.03\n2-0.2j,\n", "o.csv"))
    np.testing.assert_array_equal(m.sigma_re, [0.03, np.nan])
    np.testing.assert_array_equal(m.sigma_im, [0.03, np.nan])
    m = read_modes(write(tmp_path, "re,im,re_err\n1,-0.1,0.5\n", "r.csv"))
    assert m.sigma_re[0] == 0.5 and np.isnan(m.sigma_im[0])


def test_sign_tolerance_uses_sigma(tmp_path):
    # Im ω = +0.002 with σ 0.001: within 3σ, kept as given; Im ω = 0 always allowed
    m = read_modes(write(tmp_path, "re,im,re_err,im_err\n1,0.002,0.001,0.001\n2,0,0,0\n"))
    assert m.omega[0].imag == 0.002 and m.omega[1].imag == 0.0
    with pytest.raises(InputError, match="row 1, column 'im'"):
        read_modes(write(tmp_path, "re,im,re_err,im_err\n1,0.004,0.001,0.001\n", "b.csv"))


# ---------------------------------------------------------------------------------------
# Bad input: one error type naming file, row and column
# ---------------------------------------------------------------------------------------

BAD = [
    ("re,im\n1,-0.1\n2,abc\n", 2, "im", "'abc' is not a number"),
    ("re,im\n1,-0.1\n,-0.2\n", 2, "re", "empty cell"),
    ("re,im\n1,-0.1\n2,-0.2\nnan,-1\n", 3, "re", "not a finite number"),
    ("re, im\n1,-0.1\n2,-inf\n", 2, " im", "not a finite number"),
    ("f_n,zeta\n1,0.1\n0,0.1\n", 2, "f_n", "must be > 0"),
    ("f_n,zeta\n1,0.1\n-2,0.1\n", 2, "f_n", "must be > 0"),
    ("f_n,zeta\n1,0.1\n2,-0.01\n", 2, "zeta", "must be >= 0"),
    ("f_n,Q\n1,10\n2,0\n", 2, "Q", "must be > 0"),
    ("f_n,Q\n1,10\n2,-3\n", 2, "Q", "must be > 0"),
    ("f_n,Q\n1,inf\n", 1, "Q", "not a finite number"),
    ("re,im,re_err,im_err\n1,-0.1,0.1,0.1\n2,-0.1,0.1,-0.1\n", 2, "im_err", "negative"),
    ("re,im,re_err\n1,-0.1,inf\n", 1, "re_err", "not a finite number"),
    ("f_n,zeta,f_n_err\n1,0.1,-1\n", 1, "f_n_err", "negative"),
    ("re,im\n1,-0.1\n2,-0.2\n3,0.4\n", 3, "im", "no convention makes every mode decay"),
    ("re,im\n1,0.1\n2,0.2\n", 1, "im", "pass convention='exp(+iwt)'"),
    ("# convention: exp(+iwt)\nre,im\n1,-0.1\n", 1, "im", "pass convention='exp(-iwt)'"),
    ("s_re,s_im\n-1,2\n0.5,1\n", 2, "s_re", "growing pole"),
    ("omega\n1-0.1j\n2-0.2k\n", 2, "omega", "'2-0.2k' is not a complex number"),
    ("omega\n1-0.1j\nnan\n", 2, "omega", "not a finite number"),
    ("omega\n1-0.1j\n\"\"\n", 2, "omega", "empty cell"),
    ("dataset,re,im\na,1,-0.1\n\"  \",2,-0.1\n", 2, "dataset", "empty dataset label"),
    ("re,im\n1,-0.1\n2,-0.2,7\n", 2, None, "expected 2 fields, saw 3"),
    ("re,im\nTrue,-0.1\n", 1, "re", "not a number"),
]


@pytest.mark.parametrize("text,row,column,fragment", BAD)
def test_bad_values_name_row_and_column(tmp_path, text, row, column, fragment):
    path = write(tmp_path, text)
    with pytest.raises(InputError) as info:
        read_modes(path)
    err = info.value
    assert err.file == str(path) and err.row == row and err.column == column
    assert fragment in str(err)
    assert str(err).startswith(f"{path}, ")
    if column is not None:
        assert f"row {row}, column {column!r}: " in str(err)


BAD_COLUMNS = [
    ("a,b\n1,2\n", "'a', 'b'"),
    ("re,imag_part\n1,2\n", "columns found: 're', 'imag_part'"),
    ("re,im,s_re,s_im\n1,-1,1,1\n", "both (re, im) and (s_re, s_im)"),
    ("f,f_n,zeta\n1,1,0.1\n", "'f', 'f_n'"),
    ("Re,RE,im\n1,1,-1\n", "'Re', 'RE'"),
    ("f_n,zeta,q\n1,0.1,5\n", "ambiguous"),
    ("re,im,zeta_err\n1,-1,0.1\n", "'zeta_err' does not belong"),
    ("omega,omega_err,re_err\n1-1j,0.1,0.1\n", "omega_err and re_err"),
]


@pytest.mark.parametrize("text,fragment", BAD_COLUMNS)
def test_missing_or_ambiguous_columns(tmp_path, text, fragment):
    path = write(tmp_path, text)
    with pytest.raises(InputError) as info:
        read_modes(path)
    assert info.value.row is None and fragment in str(info.value)


def test_file_level_errors(tmp_path):
    with pytest.raises(InputError, match="cannot read the file"):
        read_modes(tmp_path / "missing.csv")
    with pytest.raises(InputError, match="directory"):
        read_modes(tmp_path)
    with pytest.raises(InputError, match="empty file"):
        read_modes(write(tmp_path, ""))
    with pytest.raises(InputError, match="empty file"):
        read_modes(write(tmp_path, "# unit: Hz\n\n# only comments\n", "h.csv"))
    with pytest.raises(InputError, match="no data rows"):
        read_modes(write(tmp_path, "# unit: Hz\nre,im\n", "c.csv"))
    (tmp_path / "bin.csv").write_bytes(b"re,im\n\xff\xfe,1\n")
    with pytest.raises(InputError, match="UTF-8|cannot parse"):
        read_modes(tmp_path / "bin.csv")


def test_bad_header_names_the_line(tmp_path):
    path = write(tmp_path, "# made by hand\n# unit: furlong/fortnight\nre,im\n1,-1\n")
    with pytest.raises(InputError) as info:
        read_modes(path)
    assert info.value.line == 2 and "unknown unit 'furlong/fortnight'" in str(info.value)
    assert str(info.value).startswith(f"{path}, line 2: ")
    path = write(tmp_path, "# convention: sideways\nre,im\n1,-1\n", "c.csv")
    with pytest.raises(InputError, match="line 1.*unknown convention"):
        read_modes(path)
    path = write(tmp_path, "# unit: Hz\n# unit: kHz\nre,im\n1,-1\n", "d.csv")
    with pytest.raises(InputError, match="line 2.*given twice"):
        read_modes(path)


def test_bad_parameters(tmp_path):
    path = write(tmp_path, "re,im\n1,-1\n")
    with pytest.raises(InputError) as info:
        read_modes(path, unit="parsec")
    assert info.value.parameter == "unit" and "parameter 'unit'" in str(info.value)
    with pytest.raises(InputError, match="rad/s.*contradicts quantity 'f'"):
        read_modes(path, unit="rad/s", quantity="f")
    hpath = write(tmp_path, "# unit: rad/s\nre,im\n1,-1\n", "h.csv")
    with pytest.raises(InputError) as info:
        read_modes(hpath, quantity="f")
    assert info.value.line == 1 and info.value.parameter == "quantity"
    with pytest.raises(InputError, match="Laplace"):
        read_modes(write(tmp_path, "s_re,s_im\n-1,1\n", "s.csv"), convention="exp(-iwt)")
    with pytest.raises(InputError, match="needs columns f_n and zeta"):
        read_modes(path, convention="zeta")
    dpath = write(tmp_path, "dataset,re,im\na,1,-1\n", "ds.csv")
    with pytest.raises(InputError, match="dataset column"):
        read_modes(dpath, dataset="b")
    with pytest.raises(InputError, match="mirror_rtol"):
        read_modes(path, mirror_rtol=-1)


def test_input_error_is_a_value_error_with_attributes():
    err = InputError("'abc' is not a number", file="data.csv", row=7, column="im")
    assert isinstance(err, ValueError)
    assert str(err) == "data.csv, row 7, column 'im': 'abc' is not a number"
    assert (err.file, err.row, err.column) == ("data.csv", 7, "im")


def test_row_numbers_skip_comments_and_blank_lines(tmp_path):
    text = "# unit: Hz\n\n# c\nre,im\n1,-0.1\n\n2,-0.2\n3,x\n"
    with pytest.raises(InputError) as info:
        read_modes(write(tmp_path, text))
    assert info.value.row == 3


# ---------------------------------------------------------------------------------------
# Datasets, mode ids, separators
# ---------------------------------------------------------------------------------------

def test_dataset_and_mode_id_columns(tmp_path):
    text = ("dataset,mode_id,re,im\n 0.4 ms,a1,1,-0.1\n0.4 ms ,a2,2,-0.2\n007,,3,-0.3\n"
            "007,b3,4,-0.4\n")
    m = read_modes(write(tmp_path, text))
    assert m.names == ["0.4 ms", "007"]  # spaces around labels removed, text kept as text
    assert list(m.mode_id) == ["a1", "a2", None, "b3"]
    sub = m.select("007")
    np.testing.assert_array_equal(sub.row, [3, 4])


def test_separators_line_endings_and_bom(tmp_path):
    for sep in ("\t", ";"):
        m = read_modes(write(tmp_path, f"re{sep}im\n1{sep}-0.5\n", f"s{ord(sep)}.csv"))
        assert m.omega[0] == 1 - 0.5j
    for k, text in enumerate([b"\xef\xbb\xbf# unit: kHz\r\nre,im\r\n1,-0.5\r\n",
                              b"\xef\xbb\xbfRe,Im\r\n1,-0.5\r\n"]):
        (tmp_path / f"b{k}.csv").write_bytes(text)
        m = read_modes(tmp_path / f"b{k}.csv")
        scale = TWO_PI * 1e3 if k == 0 else 1.0
        assert m.omega[0] == pytest.approx(scale * (1 - 0.5j), rel=1e-15)


# ---------------------------------------------------------------------------------------
# Mirrored 3rd-quadrant partners
# ---------------------------------------------------------------------------------------

def test_mirrored_partners_recognised_once(tmp_path):
    w = truth_modes(30, seed=3)
    under = w[w.real > 0]
    rng = np.random.default_rng(7)
    mirrored = under[:12]
    lonely = -np.conj(5e3 - 7e2j)  # a 3rd-quadrant entry without twin
    degenerate = under[20]
    entries = np.r_[w, degenerate, -np.conj(mirrored), -np.conj(degenerate),
                    -np.conj(degenerate), lonely]
    labels = np.array(["A"] * entries.size, dtype=object)
    # the same mirror in another dataset is not a partner of dataset A's entry
    entries = np.append(entries, -np.conj(under[25]))
    labels = np.append(labels, "B")
    perm = rng.permutation(entries.size)
    entries, labels = entries[perm], labels[perm]
    rows = [f"{lab},{fmt(z.real)},{fmt(z.imag)}" for lab, z in zip(labels, entries, strict=True)]
    path = write(tmp_path, _lines([], "dataset,re,im", rows))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        m = read_modes(path)
    mirror_warnings = [c for c in caught if issubclass(c.category, MirroredModeWarning)]
    assert len(mirror_warnings) == 1
    assert "14 3rd-quadrant entries" in str(mirror_warnings[0].message)
    has = m.partner >= 0
    assert has.sum() == 14  # 12 mirrors + the two mirrors of the doubly listed mode
    q, p = np.flatnonzero(has), m.partner[has]
    np.testing.assert_array_equal(m.omega[q], -np.conj(m.omega[p]))
    assert np.all(m.omega[p].real > 0) and len(set(p.tolist())) == p.size  # one-to-one
    assert np.all(m.dataset[q] == m.dataset[p])
    # the lonely one and dataset B's entry stay unpaired and are folded by omega4
    for z in (lonely, -np.conj(under[25])):
        k = int(np.flatnonzero(m.omega == z)[0])
        assert m.partner[k] == -1 and m.omega4[k] == -np.conj(z)
    # each undamped mode counted once: 4th-quadrant entries + unpaired 3rd-quadrant ones
    counted = np.count_nonzero(m.omega.real > 0) + np.count_nonzero((m.omega.real < 0) & ~has)
    assert counted == under.size + 1 + 2  # + the doubled mode, lonely, dataset B's


def test_mirror_tolerance_is_relative(tmp_path):
    a = 1e4 - 1e3j
    near = -np.conj(a) * (1 + 3e-10)   # within 1e-9 relative: a partner
    far = -np.conj(2 * a) * (1 + 1e-7)  # 1e-7 off: its own entry
    with pytest.warns(MirroredModeWarning, match="1 3rd-quadrant entry"):
        m = modes_from_array([a, near, 2 * a, far])
    np.testing.assert_array_equal(m.partner, [-1, 0, -1, -1])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        m = modes_from_array([a, near], mirror_rtol=1e-12)
    np.testing.assert_array_equal(m.partner, [-1, -1])


def test_no_warning_without_mirrors(tmp_path):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        m = modes_from_array(truth_modes())
    assert np.all(m.partner == -1)


def test_nearly_coincident_overdamped_roots_are_not_mirrors():
    """Two overdamped roots a hair apart, with round-off real parts of either sign, are
    two modes on the imaginary axis (Eq. 24), not a 3rd/4th-quadrant pair."""
    w = np.array([-1e-13 - 2.0j, 1e-13 - 2.0j * (1 + 1e-12), 3.0 - 0.1j, -3.0 - 0.1j])
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        m = modes_from_array(w)
    np.testing.assert_array_equal(m.partner, [-1, -1, -1, 2])  # only the true pair
    assert sum(issubclass(c.category, MirroredModeWarning) for c in caught) == 1


# ---------------------------------------------------------------------------------------
# Frames and arrays
# ---------------------------------------------------------------------------------------

def test_modes_from_frame(tmp_path):
    w = truth_modes(10)
    df = pd.DataFrame({"Re": w.real / TWO_PI, "Im": w.imag / TWO_PI}, index=np.arange(100, 113))
    m = modes_from_frame(df, unit="Hz")
    np.testing.assert_allclose(m.omega, w, rtol=1e-15)
    np.testing.assert_array_equal(m.row, np.arange(1, 14))
    assert m.source == "<DataFrame>" and m.names == ["0"]
    bad = df.copy()
    bad.iloc[4, 1] = np.nan
    with pytest.raises(InputError, match=r"^<DataFrame>, row 5, column 'Im': nan is not"):
        modes_from_frame(bad)
    cplx = pd.DataFrame({"omega": w, "dataset": "x"})
    np.testing.assert_array_equal(modes_from_frame(cplx, source="mine").omega, w)
    strs = pd.DataFrame({"omega": ["1-1j", None]})
    with pytest.raises(InputError, match="row 2, column 'omega'"):
        modes_from_frame(strs)


def test_modes_from_array_conventions():
    w = truth_modes(10)
    np.testing.assert_array_equal(modes_from_array(w).omega, w)
    np.testing.assert_array_equal(modes_from_array(np.conj(w), convention="exp(+iwt)").omega, w)
    np.testing.assert_allclose(modes_from_array(-1j * w, convention="laplace").omega, w,
                               rtol=1e-15)
    m = modes_from_array(w / (TWO_PI * 1e3), unit="kHz", sigma_re=0.01, sigma_im=[0.02] * w.size,
                         dataset="d")
    np.testing.assert_allclose(m.omega, w, rtol=1e-14)
    np.testing.assert_allclose(m.sigma_re, TWO_PI * 10, rtol=1e-15)
    np.testing.assert_allclose(m.sigma_im, TWO_PI * 20, rtol=1e-15)
    assert m.names == ["d"] and (m.unit, m.quantity) == ("kHz", "f")
    with pytest.raises(InputError, match="parameter 'convention'"):
        modes_from_array(w, convention="zeta")
    with pytest.raises(InputError, match="row 3, column 'im'"):
        modes_from_array([1 - 1j, 2 - 1j, 3 + 1j])


# ---------------------------------------------------------------------------------------
# Writer
# ---------------------------------------------------------------------------------------

def test_write_read_round_trip_bit_for_bit(tmp_path):
    rng = np.random.default_rng(11)
    n = 500
    w = (10.0 ** rng.uniform(-8, 9, n)) * np.exp(-1j * rng.uniform(0, np.pi, n))
    w[:3] = [0.0, complex(5.0, -0.0), complex(-0.0, -3.0)]
    w[3:6] = np.nextafter(w[3:6].real, 0) + 1j * np.nextafter(w[3:6].imag, -1)
    sre, sim = rng.uniform(0, 1, n) * abs(w), rng.uniform(0, 1, n) * abs(w)
    sre[7] = np.nan
    labels = np.where(rng.random(n) < 0.5, "a,b", 'q"uote')
    ids = np.arange(n)
    path = write_modes_csv(tmp_path / "out.csv", w, sigma_re=sre, sigma_im=sim,
                           dataset=labels, mode_id=ids, header={"xi": 0.001, "seed": 3})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MirroredModeWarning)
        m = read_modes(path)
    assert m.omega.real.tobytes() == w.real.tobytes()
    assert m.omega.imag.tobytes() == w.imag.tobytes()  # includes the sign of zero
    np.testing.assert_array_equal(m.sigma_re, sre)
    np.testing.assert_array_equal(m.sigma_im, sim)
    np.testing.assert_array_equal(m.dataset.astype(str), labels)
    assert list(m.mode_id) == [str(i) for i in ids]
    assert m.meta["xi"] == "0.001" and m.meta["seed"] == "3"
    assert (m.unit, m.quantity, m.convention) == ("rad/s", "omega", "exp(-iwt)")
    assert [p.name for p in tmp_path.iterdir()] == ["out.csv"]  # no temp file left


def test_write_other_units_within_one_ulp(tmp_path):
    rng = np.random.default_rng(5)
    w = rng.uniform(1, 1e5, 2000) - 1j * rng.uniform(0, 1e4, 2000)
    path = write_modes_csv(tmp_path / "k.csv", w, unit="kHz", quantity="f")
    text = path.read_text().splitlines()
    assert text[:3] == ["# unit: kHz", "# quantity: f", "# convention: exp(-iwt)"]
    assert text[3] == "re,im"
    assert float(text[4].split(",")[0]) == pytest.approx(w[0].real / (TWO_PI * 1e3), rel=1e-15)
    m = read_modes(path)
    for got, want in ((m.omega.real, w.real), (m.omega.imag, w.imag)):
        assert np.all(np.abs(got - want) <= np.spacing(np.abs(want)))
    exact = np.mean(m.omega == w)
    assert exact > 0.5  # the writer picks the neighbour that reads back exactly when one exists


def test_write_replaces_atomically_and_validates(tmp_path):
    target = tmp_path / "m.csv"
    target.write_text("old")
    write_modes_csv(target, [1 - 1j])
    assert read_modes(target).omega[0] == 1 - 1j
    with pytest.raises(InputError, match="parameter 'omega'"):
        write_modes_csv(target, [np.nan])
    with pytest.raises(InputError, match="parameter 'header'"):
        write_modes_csv(target, [1 - 1j], header={"unit": "Hz"})
    with pytest.raises(InputError, match="parameter 'unit'"):
        write_modes_csv(target, [1 - 1j], unit="rad/s", quantity="f")
    with pytest.raises(InputError, match="parameter 're_err'"):
        write_modes_csv(target, [1 - 1j], sigma_re=-1.0)
    assert read_modes(target).omega[0] == 1 - 1j  # failed writes left the file alone
    assert sorted(os.listdir(tmp_path)) == ["m.csv"]


def test_sample_data_reads(tmp_path):
    from pathlib import Path

    sample = Path(__file__).resolve().parents[1] / "sample_data" / "spring_network.csv"
    if not sample.exists():
        pytest.skip("no sample data")
    m = read_modes(sample)
    assert (m.unit, m.quantity) == ("kHz", "f") and len(m.names) >= 2
    assert np.all(m.omega.imag <= 0)
