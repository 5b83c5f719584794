"""Each form of the measured-frequencies CSV turned into ω (rad/s, e^{-iωt}) with its 1σ.

The forms (re/im, omega, f_n with ζ or Q, Laplace s) and their conversion are written in
docs/csv_contract.md: with c the factor to rad/s, ω = c z (e^{-iωt}), c z* (e^{+iωt}),
i c s (Laplace); (f_n, ζ ≤ 1): Re ω = ω_n √(1−ζ²), Im ω = −ζ ω_n; ζ > 1: the − branch
ω = −i ω_n (ζ + √(ζ²−1)) (the root Eq. 25 of Johnson, Hu & Makse, PRE 91, 062208 (2015)
maps back to ω_n); Q: ζ = 1/(2Q). σ propagated to first order.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from invert.io.cells import _complex_column, _cplx, _first, _real_column
from invert.io.headers import _Context

# ---------------------------------------------------------------------------------------
# Conversion of each form to ω (rad/s, e^{-iωt})
# ---------------------------------------------------------------------------------------

def _sigma(df: pd.DataFrame, roles: dict, role: str, ctx: _Context, n: int) -> np.ndarray:
    if role not in roles:
        return np.full(n, np.nan)
    col = roles[role]
    s = _real_column(df[col], col, ctx, na_ok=True)
    if s.base is not None:
        s = s.copy()        # kept by the ModeSet: not a view that holds the whole frame
    neg = s < 0
    if neg.any():
        i = _first(neg)
        raise ctx.err(f"{float(s[i])!r} is a negative uncertainty", row=i + 1, column=col)
    return s


def _zeta_to_omega(wn: np.ndarray, zeta: np.ndarray, s_wn: np.ndarray, s_zeta: np.ndarray):
    """(ω_n, ζ) -> ω, σ(Re ω), σ(Im ω) (module docstring; ζ > 1: the − branch)."""
    under = zeta <= 1.0
    r = np.sqrt(np.where(under, (1.0 - zeta) * (1.0 + zeta), 0.0))
    g = np.sqrt(np.where(under, 0.0, (zeta - 1.0) * (zeta + 1.0)))
    re_w = np.where(under, wn * r, 0.0)
    im_w = np.where(under, -zeta * wn, -wn * (zeta + g))
    with np.errstate(divide="ignore", invalid="ignore"):
        # ∂Re/∂ω_n = r, ∂Re/∂ζ = −ω_n ζ / r (ζ ≤ 1); Re ≡ 0 for ζ > 1.
        d_re_zeta = np.where(s_zeta == 0, 0.0, wn * zeta * s_zeta / r)
        s_re = np.where(under, np.hypot(r * s_wn, d_re_zeta), 0.0)
        s_re = np.where(np.isnan(s_wn) | np.isnan(s_zeta), np.nan, s_re)
        # ∂Im/∂ω_n = −ζ, ∂Im/∂ζ = −ω_n (ζ ≤ 1);  −(ζ + g), −ω_n (1 + ζ/g) (ζ > 1).
        d_im_wn = np.where(under, zeta, zeta + g) * s_wn
        d_im_zeta = np.where(s_zeta == 0, 0.0,
                             np.where(under, wn, wn * (1.0 + zeta / g)) * s_zeta)
        s_im = np.hypot(d_im_wn, d_im_zeta)
    return _cplx(re_w, im_w), s_re, s_im


def _convert(df: pd.DataFrame, form: str, roles: dict, conv: str, c: float,
             ctx: _Context) -> tuple:
    """ω in rad/s e^{-iωt}, σ(Re ω), σ(Im ω) in rad/s, and for the complex forms the raw
    value z with its σ and the column that carries Im ω (for sign messages); for the
    ζ and Q forms these three are None."""
    n = len(df)
    if form in ("f_n/zeta", "f_n/Q"):
        fcol = roles["f_n"]
        fn = _real_column(df[fcol], fcol, ctx)
        if (fn <= 0).any():
            i = _first(fn <= 0)
            raise ctx.err(f"natural frequency {float(fn[i])!r} must be > 0", row=i + 1, column=fcol)
        s_fn = _sigma(df, roles, "f_n_err", ctx, n)
        if form == "f_n/zeta":
            zcol = roles["zeta"]
            zeta = _real_column(df[zcol], zcol, ctx)
            if (zeta < 0).any():
                i = _first(zeta < 0)
                raise ctx.err(f"damping ratio {float(zeta[i])!r} must be >= 0", row=i + 1,
                              column=zcol)
            s_zeta = _sigma(df, roles, "zeta_err", ctx, n)
        else:
            qcol = roles["q"]
            q = _real_column(df[qcol], qcol, ctx)
            if (q <= 0).any():
                i = _first(q <= 0)
                raise ctx.err(f"quality factor {float(q[i])!r} must be > 0", row=i + 1, column=qcol)
            zeta = 0.5 / q
            s_zeta = _sigma(df, roles, "q_err", ctx, n) * 0.5 / (q * q)
        omega, s_re, s_im = _zeta_to_omega(c * fn, zeta, c * s_fn, s_zeta)
        ctx.stated = (c * fn, c * s_fn)   # the stated natural frequencies (ModeSet.omega_n)
        return omega, s_re, s_im, None, None, None, None
    if form == "omega":
        col = roles["omega"]
        z = _complex_column(df[col], col, ctx)
        if "omega_err" in roles:
            s_zre = s_zim = _sigma(df, roles, "omega_err", ctx, n)
        else:
            s_zre = _sigma(df, roles, "re_err", ctx, n)
            s_zim = _sigma(df, roles, "im_err", ctx, n)
        re_col = im_col = col
    else:
        re_role, im_role = ("re", "im") if form == "re/im" else ("s_re", "s_im")
        re_col, im_col = roles[re_role], roles[im_role]
        zr = _real_column(df[re_col], re_col, ctx)
        zi = _real_column(df[im_col], im_col, ctx)
        z = _cplx(zr, zi)
        s_zre = _sigma(df, roles, re_role + "_err", ctx, n)
        s_zim = _sigma(df, roles, im_role + "_err", ctx, n)
    omega, s_re, s_im = _apply_convention(z, s_zre, s_zim, conv, c)
    return omega, s_re, s_im, z, s_zre, s_zim, (re_col if conv == "laplace" else im_col)


def _apply_convention(z: np.ndarray, s_zre: np.ndarray, s_zim: np.ndarray, conv: str,
                      c: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    if conv == "exp(-iwt)":
        if c == 1.0:
            return z, s_zre, s_zim
        return _cplx(c * z.real, c * z.imag), c * s_zre, c * s_zim
    if conv == "exp(+iwt)":
        return _cplx(c * z.real, -c * z.imag), c * s_zre, c * s_zim
    # Laplace: e^{st} = e^{-iωt} with ω = i s: Re ω = −Im s, Im ω = Re s.
    return _cplx(-c * z.imag, c * z.real), c * s_zim, c * s_zre


