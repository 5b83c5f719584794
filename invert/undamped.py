"""Undamped frequencies ω0 of measured modes: Eq. 18 and Eq. 25 of the paper.

Johnson, Hu & Makse, Phys. Rev. E 91, 062208 (2015):

* Underdamped modes (Eq. 18): to first order in the deviation ΔB from
  proportional damping a mode moves along the circle |ω| = ω_n0 (Eq. 10), so
  ω_n0 = |ω_n| + O(ΔB²). No ξ enters.
* Overdamped modes (Eqs. 24, 25): on the negative imaginary axis a proportional
  pair has |ω⁺| < 2/ξ < |ω⁻| and ω_n0 = |ω| / sqrt(ξ|ω| − 1) + O(ΔB). Only the
  ``−`` branch (|ω| > 2/ξ) is converted, so that each undamped mode is counted
  once; a ``+`` root counts no mode.

All frequencies are angular, in rad/s (convention e^{-iωt}); ξ is in s.
1σ uncertainties are propagated to first order (independent errors of Re ω,
Im ω and ξ). A σ that was not given (NaN) contributes nothing; a result with
no measurement σ and no (or zero) ξ uncertainty gets a NaN error.
"""

from __future__ import annotations

import numpy as np

from invert.modes import overdamped_branch

__all__ = ["abs_omega_err", "omega0_underdamped", "omega0_overdamped", "overdamped_branch"]


def _nan0(a: np.ndarray) -> np.ndarray:
    ok = np.isfinite(a)
    return a if ok.all() else np.where(ok, a, 0.0)


def abs_omega_err(
    omega: np.ndarray, sigma_re: np.ndarray | float | None, sigma_im: np.ndarray | float | None
) -> np.ndarray:
    """1σ of |ω| from independent 1σ of Re ω and Im ω.

    σ(|ω|)² = (Re ω · σ_re / |ω|)² + (Im ω · σ_im / |ω|)²; a NaN σ contributes
    nothing; NaN where both are NaN (or |ω| = 0).

    Parameters
    ----------
    omega : array_like of complex
        Complex angular frequencies in rad/s.
    sigma_re, sigma_im : array_like of float, float or None
        1σ of Re ω and Im ω in rad/s (NaN or None: not given).

    Returns
    -------
    ndarray of float
        σ(|ω|) in rad/s.
    """
    omega = np.asarray(omega, dtype=complex)
    return _abs_err_xy(omega.real, omega.imag, np.abs(omega), sigma_re, sigma_im)


def _all_finite(a: np.ndarray) -> bool:
    """Whether every entry is finite, from min and max (no n-element mask)."""
    return a.size == 0 or bool(np.isfinite(a.min()) and np.isfinite(a.max()))


def _abs_err_xy(x: np.ndarray, y: np.ndarray, absw: np.ndarray,
                sigma_re: np.ndarray | float | None,
                sigma_im: np.ndarray | float | None) -> np.ndarray:
    """:func:`abs_omega_err` from Re ω, Im ω and |ω| (rad/s) already at hand."""
    sre = np.broadcast_to(np.asarray(np.nan if sigma_re is None else sigma_re, float), x.shape)
    sim = np.broadcast_to(np.asarray(np.nan if sigma_im is None else sigma_im, float), x.shape)
    all_re, all_im = _all_finite(sre), _all_finite(sim)
    given_re = None if all_re else np.isfinite(sre)
    given_im = None if all_im else np.isfinite(sim)
    with np.errstate(invalid="ignore", divide="ignore"):
        ex = np.multiply(x, sre if all_re else np.where(given_re, sre, 0.0))
        ex *= ex
        ey = np.multiply(y, sim if all_im else np.where(given_im, sim, 0.0))
        ey *= ey
        ex += ey
        np.sqrt(ex, out=ex)
        ex /= absw
    if not (all_re or all_im):
        ex[~given_re & ~given_im] = np.nan
    if x.size and not absw.min() > 0:
        ex[absw == 0] = np.nan
    return ex


def omega0_underdamped(
    omega: np.ndarray,
    sigma_re: np.ndarray | float | None = None,
    sigma_im: np.ndarray | float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Undamped frequency of underdamped modes, Eq. 18: ω0 = |ω|.

    Parameters
    ----------
    omega : array_like of complex
        Measured complex angular frequencies in rad/s (either quadrant).
    sigma_re, sigma_im : array_like of float, float or None
        1σ of Re ω and Im ω in rad/s; NaN or None where not given.

    Returns
    -------
    omega0 : ndarray of float
        ω0 in rad/s.
    err : ndarray of float
        1σ of ω0 in rad/s from σ(Re ω), σ(Im ω) (no ξ enters):
        σ(ω0) = sqrt((Re ω σ_re)² + (Im ω σ_im)²)/|ω|; NaN if no σ was given.
    """
    omega = np.asarray(omega, dtype=complex)
    return np.abs(omega), abs_omega_err(omega, sigma_re, sigma_im)


def omega0_overdamped(
    absw: np.ndarray,
    sigma: np.ndarray | float | None,
    xi: float,
    xi_err: float = 0.0,
    *,
    minus: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Undamped frequency of overdamped roots on the ``−`` branch, Eq. 25.

    ω0 = a / sqrt(ξa − 1) with a = |ω|, for roots with a > 2/ξ (the ``−``
    branch of Eq. 24). Roots on the ``+`` branch (a < 2/ξ) count no mode: their
    ω0 is NaN. At a = 2/ξ (critical damping) ω0 = 2/ξ.

    The 1σ is propagated to first order from σ(a) and σ(ξ):

    ∂ω0/∂a = (ξa − 2) / (2 (ξa − 1)^{3/2}),
    ∂ω0/∂ξ = −a² / (2 (ξa − 1)^{3/2}),

    σ(ω0)² = (∂ω0/∂a · σ_a)² + (∂ω0/∂ξ · σ_ξ)². A NaN σ_a contributes nothing
    (then σ(ω0) holds ξ's part only); with σ_a NaN and σ_ξ = 0 it is NaN.

    Parameters
    ----------
    absw : array_like of float
        |ω| of the overdamped roots in rad/s.
    sigma : array_like of float, float or None
        1σ of |ω| in rad/s (NaN or None: not given).
    xi : float
        Damping parameter ξ in s (> 0).
    xi_err : float
        1σ of ξ in s (≥ 0).
    minus : ndarray of bool, optional
        The ``−`` branch of each root when split otherwise than at 2/ξ (by
        count, :func:`invert.xi.heavy.split_axis`). A ``−`` root below 2/ξ
        belongs to a mode near critical damping whose own ξ_n exceeds ξ; it
        gets the critical-damping limit of Eq. 25, ω0 = a (Eq. 25 is a at
        ξa = 2 and grows without bound as ξa → 1 on that side).

    Returns
    -------
    omega0 : ndarray of float
        ω0 in rad/s; NaN for ``+`` branch roots.
    err : ndarray of float
        1σ of ω0 in rad/s; NaN for ``+`` branch roots.
    """
    if not np.isfinite(xi) or xi <= 0:
        raise ValueError(f"xi must be a finite number > 0 (s), got {xi!r}")
    if not np.isfinite(xi_err) or xi_err < 0:
        raise ValueError(f"xi_err must be a finite number >= 0 (s), got {xi_err!r}")
    a = np.asarray(absw, dtype=float)
    sig = np.broadcast_to(np.asarray(np.nan if sigma is None else sigma, float), a.shape)
    if minus is None:
        minus = overdamped_branch(a, xi) == "-"
    minus = np.asarray(minus, dtype=bool)
    # a − root below 2/ξ (count split): the critical-damping limit ω0 = a of Eq. 25
    below = minus & (xi * a < 2.0)
    q = np.where(minus, np.where(below, 1.0, xi * a - 1.0), np.nan)
    omega0 = a / np.sqrt(q)
    q32 = q * np.sqrt(q)
    d_a = (xi * a - 2.0) / (2.0 * q32)
    d_xi = -(a * a) / (2.0 * q32)
    d_a = np.where(below, 1.0, d_a)
    d_xi = np.where(below, 0.0, d_xi)
    err = np.hypot(d_a * _nan0(sig), d_xi * xi_err)
    err = np.where(~np.isfinite(sig) & (xi_err == 0.0), np.nan, err)
    return omega0, err
