"""Deviation from proportional damping: Δθ_n (Fig. 5), ΔB̃_nn (Eq. 17), Fig. 6 bounds.

Johnson, Hu & Makse, Phys. Rev. E 91, 062208 (2015), Sec. II D and Sec. IV.

Under proportional damping (B̃ = K̃, Eq. 8) an underdamped 4th-quadrant mode
lies where the circle |ω| = ω_n0 (Eq. 10) meets the circle of Eq. 11,
|ω + i/ξ| = 1/ξ, i.e. at the polar angle (Eq. 26)

    θ_c = −asin(ξ ω_n0 / 2),

which exists only for ξ ω_n0 ≤ 2. To first order in ΔB = B − K a mode moves
along the circle of Eq. 10 by the angle (Eqs. 16, 17, ``+`` = 4th quadrant)

    Δθ_n = −ξ ΔB̃_nn / (2 ω_n0 sqrt(1 − (ξ ω_n0/2)²)),

so from a measured ω_n, with ω_n0 = |ω_n| (Eq. 18),

    Δθ_n = arg ω_n − θ_c,       ΔB̃_nn = −Δθ_n · 2 ω_n0 sqrt(1 − (ξω_n0/2)²) / ξ.

More damping than proportional (ΔB̃_nn > 0) pushes the mode deeper (Δθ < 0), as
the first-order result Eq. 6 says: −Im ω = ξ B̃_nn / 2.

Fig. 6 bounds: the mode stays underdamped while its angle θ = θ_c + Δθ stays in
(−π/2, 0). θ → 0 gives the negative bound ``dB_lo`` (Δθ = −θ_c), θ → −π/2 the
positive bound ``dB_hi`` (Δθ = −π/2 − θ_c).

Units: ω in rad/s (e^{-iωt}), ξ in s, angles in rad, ΔB̃_nn in (rad/s)².

First-order theory is doubtful when ξω0/2 is not small (the paper: Eq. 17 holds
for ξ ≪ ξ_nc = 2/ω0); such modes get the flag ``first_order_doubt`` when
ξω0/2 > ``DOUBT_THRESHOLD`` (0.5, i.e. θ_c below −30°, halfway to critical
damping in sin θ). Modes with ξ|ω| > 2 have no intersection: NaN and the flag
``no_intersection``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "DOUBT_THRESHOLD",
    "Deviation",
    "critical_angle",
    "delta_theta",
    "delta_b",
    "delta_b_bounds",
    "delta_b_err",
    "deviation",
]

#: ξω0/2 above which first-order perturbation theory (Eq. 17) is flagged as doubtful.
DOUBT_THRESHOLD = 0.5


def _all_finite(a: np.ndarray) -> bool:
    """Whether every entry is finite, from min and max (no n-element mask)."""
    return a.size == 0 or bool(np.isfinite(a.min()) and np.isfinite(a.max()))


def _check_xi(xi: float, xi_err: float = 0.0) -> None:
    if not np.isfinite(xi) or xi <= 0:
        raise ValueError(f"xi must be a finite number > 0 (s), got {xi!r}")
    if not np.isfinite(xi_err) or xi_err < 0:
        raise ValueError(f"xi_err must be a finite number >= 0 (s), got {xi_err!r}")


def critical_angle(omega0: np.ndarray, xi: float) -> np.ndarray:
    """Polar angle θ_c of the intersection of Eq. 10 and Eq. 11 (Eq. 26).

    Parameters
    ----------
    omega0 : array_like of float
        Radius of the circle of Eq. 10, ω0 = |ω| in rad/s.
    xi : float
        Damping parameter ξ in s.

    Returns
    -------
    ndarray of float
        θ_c = −asin(ξω0/2) in rad, in [−π/2, 0]; NaN where ξω0 > 2 (no intersection).
    """
    _check_xi(xi)
    u = 0.5 * xi * np.asarray(omega0, dtype=float)
    with np.errstate(invalid="ignore"):
        return np.where(u <= 1.0, -np.arcsin(np.minimum(u, 1.0)), np.nan)


def delta_theta(omega: np.ndarray, xi: float) -> np.ndarray:
    """Angular deviation Δθ_n = arg ω_n − θ_c of 4th-quadrant modes (Fig. 5).

    Parameters
    ----------
    omega : array_like of complex
        Underdamped modes in rad/s folded to the 4th quadrant (Re ω > 0, Im ω ≤ 0).
    xi : float
        Damping parameter ξ in s.

    Returns
    -------
    ndarray of float
        Δθ_n in rad (< 0: deeper than proportional damping); NaN where ξ|ω| > 2.
    """
    omega = np.asarray(omega, dtype=complex)
    return np.angle(omega) - critical_angle(np.abs(omega), xi)


def _lever(omega0: np.ndarray, xi: float) -> np.ndarray:
    """g = 2 ω0 sqrt(1 − (ξω0/2)²) / ξ in (rad/s)²/rad, so that ΔB̃ = −Δθ · g."""
    u = 0.5 * xi * omega0
    with np.errstate(invalid="ignore"):
        return 2.0 * omega0 * np.sqrt(np.where(u <= 1.0, 1.0 - u * u, np.nan)) / xi


def delta_b(omega: np.ndarray, xi: float) -> np.ndarray:
    """ΔB̃_nn from the measured 4th-quadrant mode (Eq. 17 solved for ΔB̃_nn).

    ΔB̃_nn = −Δθ_n · 2ω0 sqrt(1 − (ξω0/2)²) / ξ with ω0 = |ω_n|.

    Parameters
    ----------
    omega : array_like of complex
        Underdamped modes in rad/s folded to the 4th quadrant.
    xi : float
        Damping parameter ξ in s.

    Returns
    -------
    ndarray of float
        ΔB̃_nn in (rad/s)²; NaN where ξ|ω| > 2 (no intersection).
    """
    omega = np.asarray(omega, dtype=complex)
    return -delta_theta(omega, xi) * _lever(np.abs(omega), xi)


def delta_b_bounds(omega0: np.ndarray, xi: float) -> tuple[np.ndarray, np.ndarray]:
    """Largest ΔB̃_nn of each sign that keeps a mode underdamped (Fig. 6, dashed).

    With u = ξω0/2 and g = 2ω0 sqrt(1 − u²)/ξ:
    ``lo`` = −asin(u) · g (θ → 0), ``hi`` = (π/2 − asin(u)) · g (θ → −π/2).

    Parameters
    ----------
    omega0 : array_like of float
        ω0 in rad/s.
    xi : float
        Damping parameter ξ in s.

    Returns
    -------
    lo, hi : ndarray of float
        Bounds in (rad/s)² (lo ≤ 0 ≤ hi); NaN where ξω0 > 2.
    """
    omega0 = np.asarray(omega0, dtype=float)
    tc = critical_angle(omega0, xi)
    g = _lever(omega0, xi)
    return tc * g, (np.pi / 2 + tc) * g


def delta_b_err(
    omega: np.ndarray,
    sigma_re: np.ndarray | float | None,
    sigma_im: np.ndarray | float | None,
    xi: float,
    xi_err: float = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """1σ of ΔB̃_nn from the measurement and from ξ (first-order propagation).

    With r = |ω|, θ = arg ω, u = ξr/2, g = 2r sqrt(1 − u²)/ξ and
    f = ΔB̃ = −(θ + asin u) g:

    ∂f/∂θ = −g,
    ∂f/∂r = −r − (θ + asin u) (2 sqrt(1 − u²)/ξ − r u / sqrt(1 − u²)),
    ∂f/∂ξ = −r²/ξ − (θ + asin u) (−g/ξ − r² u / (ξ sqrt(1 − u²))),

    and ∂r/∂x = x/r, ∂r/∂y = y/r, ∂θ/∂x = −y/r², ∂θ/∂y = x/r² for ω = x + iy.
    The correlation between ξ (fitted from the same modes) and each mode is
    neglected. A NaN σ contributes nothing.

    Parameters
    ----------
    omega : array_like of complex
        Underdamped modes in rad/s, 4th quadrant.
    sigma_re, sigma_im : array_like of float, float or None
        1σ of Re ω and Im ω in rad/s (NaN or None: not given).
    xi : float
        ξ in s.
    xi_err : float
        1σ of ξ in s.

    Returns
    -------
    err_meas : ndarray of float
        Part from σ(Re ω), σ(Im ω) in (rad/s)²; NaN where both σ are NaN.
    err_xi : ndarray of float
        Part from σ(ξ) in (rad/s)².
    """
    _check_xi(xi, xi_err)
    omega = np.asarray(omega, dtype=complex)
    sre = np.broadcast_to(np.asarray(np.nan if sigma_re is None else sigma_re, float), omega.shape)
    sim = np.broadcast_to(np.asarray(np.nan if sigma_im is None else sigma_im, float), omega.shape)
    x, y = omega.real, omega.imag
    r = np.abs(omega)
    theta = np.angle(omega)
    u = 0.5 * xi * r
    with np.errstate(invalid="ignore", divide="ignore"):
        s = np.sqrt(np.where(u <= 1.0, 1.0 - u * u, np.nan))
        g = 2.0 * r * s / xi
        phase = theta + np.arcsin(np.minimum(u, 1.0))
        f_theta = -g
        f_r = -r - phase * (2.0 * s / xi - r * u / s)
        f_xi = -r * r / xi - phase * (-g / xi - r * r * u / (xi * s))
        f_x = f_r * x / r - f_theta * y / (r * r)
        f_y = f_r * y / r + f_theta * x / (r * r)
    meas = np.hypot(f_x * np.where(np.isfinite(sre), sre, 0.0),
                    f_y * np.where(np.isfinite(sim), sim, 0.0))
    meas = np.where(~np.isfinite(sre) & ~np.isfinite(sim), np.nan, meas)
    meas = np.where(np.isfinite(s), meas, np.nan)
    return meas, np.abs(f_xi) * xi_err


@dataclass(frozen=True)
class Deviation:
    """Deviation from proportional damping of underdamped 4th-quadrant modes.

    Attributes
    ----------
    omega0 : ndarray
        ω0 = |ω| in rad/s (Eq. 18).
    theta_c : ndarray
        Angle of the circles' intersection in rad (Eq. 26); NaN: none.
    delta_theta : ndarray
        Δθ_n in rad.
    dB : ndarray
        ΔB̃_nn in (rad/s)² (Eq. 17).
    dB_err : ndarray
        1σ of ΔB̃_nn in (rad/s)², measurement and ξ parts in quadrature (NaN if
        neither is known).
    dB_err_meas, dB_err_xi : ndarray
        The two parts in (rad/s)².
    dB_lo, dB_hi : ndarray
        Fig. 6 bounds in (rad/s)².
    no_intersection : ndarray of bool
        ξ|ω| > 2: the circles of Eqs. 10 and 11 do not meet.
    first_order_doubt : ndarray of bool
        ξ|ω|/2 > ``doubt_threshold``.
    doubt_threshold : float
        The threshold used.
    """

    omega0: np.ndarray
    theta_c: np.ndarray
    delta_theta: np.ndarray
    dB: np.ndarray
    dB_err: np.ndarray
    dB_err_meas: np.ndarray
    dB_err_xi: np.ndarray
    dB_lo: np.ndarray
    dB_hi: np.ndarray
    no_intersection: np.ndarray
    first_order_doubt: np.ndarray
    doubt_threshold: float


def deviation(
    omega: np.ndarray,
    xi: float,
    *,
    sigma_re: np.ndarray | float | None = None,
    sigma_im: np.ndarray | float | None = None,
    xi_err: float = 0.0,
    doubt_threshold: float = DOUBT_THRESHOLD,
) -> Deviation:
    """Δθ_n, ΔB̃_nn, its 1σ and the Fig. 6 bounds for every underdamped mode.

    Parameters
    ----------
    omega : array_like of complex
        Underdamped modes in rad/s; 3rd-quadrant entries are folded to the 4th
        (ω → −ω*, same |ω| and Im ω).
    xi : float
        Damping parameter ξ in s.
    sigma_re, sigma_im : array_like of float, float or None
        1σ of Re ω and Im ω in rad/s.
    xi_err : float
        1σ of ξ in s.
    doubt_threshold : float
        Flag ``first_order_doubt`` where ξ|ω|/2 exceeds it (0 < threshold ≤ 1).

    Returns
    -------
    Deviation
    """
    _check_xi(xi, xi_err)
    if not (0.0 < doubt_threshold <= 1.0):
        raise ValueError(f"doubt_threshold must be in (0, 1], got {doubt_threshold!r}")
    omega = np.asarray(omega, dtype=complex).ravel()
    n = omega.size
    sre = np.broadcast_to(np.asarray(np.nan if sigma_re is None else sigma_re, float), (n,))
    sim = np.broadcast_to(np.asarray(np.nan if sigma_im is None else sigma_im, float), (n,))
    x = np.abs(omega.real)  # folded to the 4th quadrant
    y = omega.imag.copy()
    r = x * x
    r += y * y
    np.sqrt(r, out=r)  # = ω0 (Eq. 18)
    return _deviation_xyr(x, y, r, xi, sre, sim, xi_err, doubt_threshold)


def _deviation_xyr(x: np.ndarray, y: np.ndarray, r: np.ndarray, xi: float, sre: np.ndarray,
                   sim: np.ndarray, xi_err: float, doubt_threshold: float) -> Deviation:
    """:func:`deviation` from |Re ω|, Im ω, |ω| (rad/s; read only) and σ arrays of n entries.

    The formulas of critical_angle, delta_b, delta_b_bounds and delta_b_err, sharing
    eleven work arrays, in place (this runs on up to millions of modes: fewer fresh
    arrays mean fewer page faults and less memory). ``Deviation.omega0`` is ``r`` itself.
    """
    n = x.size
    c = 2.0 / xi
    with np.errstate(invalid="ignore", divide="ignore"):
        b1 = np.multiply(r, 0.5 * xi)                   # u = ξω0/2
        no_int = b1 > 1.0
        doubt = b1 > doubt_threshold
        any_no = bool(no_int.any())
        if any_no:
            doubt &= ~no_int
            np.minimum(b1, 1.0, out=b1)
        b2 = np.multiply(b1, b1)
        np.subtract(1.0, b2, out=b2)
        np.sqrt(b2, out=b2)                             # s = sqrt(1 − u²)
        asn = np.arcsin(b1)                             # −θ_c
        g = np.multiply(r, c)
        g *= b2                                         # ΔB̃ = −Δθ · g
        dtheta = np.arctan2(y, x)
        dtheta += asn                                   # Δθ = arg ω − θ_c
        dB = np.multiply(dtheta, g)
        np.negative(dB, out=dB)
        lo = np.multiply(asn, g)
        np.negative(lo, out=lo)
        hi = np.subtract(0.5 * np.pi, asn)
        hi *= g
        # ∂f/∂r = −r − Δθ (2s/ξ − r u/s), f = ΔB̃ (see delta_b_err)
        rus = np.multiply(r, b1, out=b1)
        rus /= b2                                       # r u / s
        f_r = np.multiply(b2, c, out=b2)
        f_r -= rus
        f_r *= dtheta
        f_r += r
        np.negative(f_r, out=f_r)
        g_r = np.divide(g, r)
        # ∂f/∂x = (f_r x + g y / r) / r,  ∂f/∂y = (f_r y − g x / r) / r
        ex = np.multiply(f_r, x)
        t = np.multiply(g_r, y)
        ex += t
        np.multiply(g_r, x, out=t)
        ey = np.multiply(f_r, y, out=g_r)
        ey -= t
        all_re, all_im = _all_finite(sre), _all_finite(sim)
        given_re = None if all_re else np.isfinite(sre)
        given_im = None if all_im else np.isfinite(sim)
        ex /= r
        ex *= sre if all_re else np.where(given_re, sre, 0.0)
        ey /= r
        ey *= sim if all_im else np.where(given_im, sim, 0.0)
        meas = np.multiply(ex, ex, out=ex)
        ey *= ey
        meas += ey
        np.sqrt(meas, out=meas)
        unknown = None
        if not (all_re or all_im):
            unknown = ~given_re & ~given_im
            if unknown.any():
                meas[unknown] = np.nan
            else:
                unknown = None
        if xi_err > 0:
            xpart = np.multiply(r, rus, out=ey)         # |∂f/∂ξ| σ_ξ
            r2 = np.multiply(r, r, out=rus)
            xpart += g
            xpart *= dtheta
            xpart -= r2
            np.abs(xpart, out=xpart)
            xpart *= xi_err / xi
            err = r2
            if unknown is None:
                np.multiply(meas, meas, out=err)
            else:
                np.multiply(meas, meas, out=err)
                err[unknown] = 0.0
            np.multiply(xpart, xpart, out=t)
            err += t
            np.sqrt(err, out=err)
        else:
            xpart = np.zeros(n)
            err = meas.copy()
    del t, g, f_r
    tc = np.negative(asn, out=asn)
    if any_no:
        for arr in (tc, dtheta, dB, lo, hi, meas, xpart, err):
            arr[no_int] = np.nan
    return Deviation(
        omega0=r, theta_c=tc, delta_theta=dtheta, dB=dB, dB_err=err, dB_err_meas=meas,
        dB_err_xi=xpart, dB_lo=lo, dB_hi=hi, no_intersection=no_int, first_order_doubt=doubt,
        doubt_threshold=float(doubt_threshold),
    )
