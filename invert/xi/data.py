"""The modes a ξ fit takes (:class:`CircleData`) and the per-mode ξ_n = −2 Im ω/|ω|².

ξ_n is Eq. 11 of Johnson, Hu & Makse, PRE 91, 062208 (2015) solved for ξ, one mode at a time;
the σ handling (given, missing, mixed) is described in :mod:`invert.xi`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

# --------------------------------------------------------------------------- inputs


@dataclass(frozen=True, eq=False)
class CircleData:
    """Validated underdamped modes for the circle fits: build once, pass to every fit.

    Every fit of this module accepts either ``(omega, sigma_re, sigma_im)`` or a
    ``CircleData`` in place of ``omega`` (then without σ arguments), which saves
    repeating the validation and the precomputed terms on large mode sets.

    Attributes
    ----------
    x, y : ndarray of float
        |Re ω| (folded to the 4th quadrant) and Im ω ≤ 0, rad/s.
    a, b : ndarray of float
        |ω|² in (rad/s)² and 2 Im ω in rad/s.
    sx, sy : ndarray of float or float
        σ(Re ω), σ(Im ω) in rad/s (1.0 when none was given).
    P, Q, R : ndarray of float or float
        σ_e²(ξ) = ξ² P + ξ Q + R, the effective variance of e = ξ a + b.
    weighted : bool
        Whether σ were given (else errors are scaled from the scatter).
    n_filled : int
        Modes whose missing σ component(s) were filled in.
    """

    x: np.ndarray
    y: np.ndarray
    a: np.ndarray
    b: np.ndarray
    sx: np.ndarray | float
    sy: np.ndarray | float
    P: np.ndarray
    Q: np.ndarray
    R: np.ndarray | float
    weighted: bool
    n_filled: int
    _cache: dict = field(default_factory=dict, repr=False)

    @classmethod
    def from_arrays(cls, omega, sigma_re=None, sigma_im=None) -> CircleData:
        """Validate modes and their σ.

        Parameters
        ----------
        omega : array_like of complex
            Underdamped modes in rad/s, e^{-iωt} (Im ω ≤ 0); 3rd-quadrant entries
            are folded onto the 4th (−ω*), which changes nothing in Eq. 11.
        sigma_re, sigma_im : array_like of float or float, optional
            1σ of Re ω and Im ω in rad/s; None/NaN = not given. Where some but
            not all are given, missing entries of a component get the median of
            its given entries (a component given nowhere takes the other's).

        Returns
        -------
        CircleData

        Raises
        ------
        ValueError
            Non-finite ω, Im ω > 0, ω = 0, σ < 0 or inf, σ_re = σ_im = 0 for a
            mode, or σ of the wrong length (the message names the index).
        """
        w = _omega_array(omega)
        n = w.size
        x, y, a = _fold(w)
        sx = _sigma_array(sigma_re, n, "sigma_re")
        sy = _sigma_array(sigma_im, n, "sigma_im")
        if sx is None and sy is None:
            return cls(x=x, y=y, a=a, b=2.0 * y, sx=1.0, sy=1.0, P=4.0 * a, Q=8.0 * y,
                       R=4.0, weighted=False, n_filled=0)
        gx, gy = _given(sx, n), _given(sy, n)     # None: every entry given
        n_filled = 0
        if gx is not None or gy is not None:
            gx = np.ones(n, dtype=bool) if gx is None else gx
            gy = np.ones(n, dtype=bool) if gy is None else gy
            sx = np.full(n, np.nan) if sx is None else sx
            sy = np.full(n, np.nan) if sy is None else sy
            n_filled = int(n - np.count_nonzero(gx & gy))
            sx, sy = _fill(sx, gx, sy, gy), _fill(sy, gy, sx, gx)
        if sx.min() == 0 and sy.min() == 0:
            both0 = (sx == 0) & (sy == 0)
            if both0.any():
                i = int(np.flatnonzero(both0)[0])
                raise ValueError(f"sigma_re[{i}] = sigma_im[{i}] = 0: the mode would get an "
                                 "infinite weight; give its uncertainty or leave it out")
        R = sy * sy
        R *= 4.0
        P = x * sx
        P *= P
        P *= 4.0
        t = y * y
        t *= R
        P += t
        Q = R * y
        Q *= 2.0
        return cls(x=x, y=y, a=a, b=2.0 * y, sx=sx, sy=sy, P=P, Q=Q, R=R,
                   weighted=True, n_filled=n_filled)

    @property
    def n(self) -> int:
        """Number of modes."""
        return int(self.x.size)

    @property
    def xi_n(self) -> np.ndarray:
        """Per-mode ξ_n = −2 Im ω/|ω|² in s."""
        if "xi_n" not in self._cache:
            self._cache["xi_n"] = -self.b / self.a
        return self._cache["xi_n"]

    @property
    def absw(self) -> np.ndarray:
        """|ω| in rad/s (= ω0 of Eq. 18)."""
        if "absw" not in self._cache:
            self._cache["absw"] = np.sqrt(self.a)
        return self._cache["absw"]

    def var_e(self, k: float) -> np.ndarray:
        """σ_e,n² of the circle residual e_n = ξ|ω_n|² + 2 Im ω_n at ξ = ``k`` (s)."""
        v = np.multiply(self.P, k)
        v += self.Q
        v *= k
        v += self.R
        return v

    def sigma_info(self) -> dict:
        """How the uncertainties were treated (for ``details``)."""
        return {"weighted": self.weighted,
                "sigma_source": "given" if self.weighted else "scatter (no sigma given)",
                "n_sigma_filled": self.n_filled}


def _omega_array(omega) -> np.ndarray:
    w = np.asarray(omega)
    if w.ndim != 1:
        w = w.ravel()
    return w.astype(complex, copy=False)


def _fold(w: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """|Re ω|, Im ω and |ω|² as contiguous arrays; non-finite ω, Im ω > 0 and ω = 0 raise."""
    x = np.abs(w.real)
    y = np.ascontiguousarray(w.imag)
    a = x * x
    a += y * y
    if not a.size:
        return x, y, a
    if not math.isfinite(a.max()):
        bad = ~np.isfinite(w)
        i = int(np.flatnonzero(bad)[0]) if bad.any() else int(np.argmax(a))
        raise ValueError(f"omega[{i}] = {w[i]!r} is not finite (or |ω|² overflows)")
    if y.max() > 0:
        i = int(np.argmax(y))
        raise ValueError(
            f"omega[{i}] = {w[i]!r} has Im ω > 0: not a decaying mode in the e^(-iωt) "
            "convention (conjugate e^(+iωt) data before fitting)")
    if not a.min() > 0:
        i = int(np.argmin(a))
        raise ValueError(f"omega[{i}] = 0: a zero-frequency mode carries no ξ (Eq. 11); "
                         "leave near-zero modes out")
    return x, y, a


def _given(s: np.ndarray | None, n: int) -> np.ndarray | None:
    """Mask of given (non-NaN) entries; None when all are given."""
    if s is None:
        return np.zeros(n, dtype=bool)
    if not np.isnan(s.min()):
        return None
    return ~np.isnan(s)


def _sigma_array(s, n: int, name: str) -> np.ndarray | None:
    """σ as a float array of n entries, or None when not given (None or all NaN)."""
    if s is None:
        return None
    arr = np.asarray(s, dtype=float)
    if arr.ndim == 0:
        if np.isnan(arr):
            return None
        arr = np.full(n, float(arr))
    else:
        arr = arr.ravel()
    if arr.size != n:
        raise ValueError(f"{name} has {arr.size} entries for {n} modes")
    if not n:
        return arr
    lo, hi = arr.min(), arr.max()
    if np.isnan(lo):                      # some NaN: look at the given ones
        given = ~np.isnan(arr)
        if not given.any():
            return None
        lo, hi = arr[given].min(), arr[given].max()
    if lo < 0 or hi == np.inf:
        bad = np.isinf(arr) | (arr < 0)
        i = int(np.flatnonzero(bad)[0])
        raise ValueError(f"{name}[{i}] = {arr[i]!r}: a 1σ uncertainty must be finite and >= 0 "
                         "(NaN = not given)")
    return arr


def _fill(s: np.ndarray, given: np.ndarray, other: np.ndarray,
          other_given: np.ndarray) -> np.ndarray:
    """Missing σ of one component: median of its given ones, else the other component's."""
    if given.all():
        return s
    if given.any():
        return np.where(given, s, np.median(s[given]))
    return np.where(other_given, other, np.median(other[other_given]))


def _data(omega, sigma_re, sigma_im, *, need: int, what: str) -> CircleData:
    if isinstance(omega, CircleData):
        if sigma_re is not None or sigma_im is not None:
            raise ValueError(f"{what}: pass σ either inside the CircleData or with the arrays")
        d = omega
    else:
        d = CircleData.from_arrays(omega, sigma_re, sigma_im)
    if d.n < need:
        raise ValueError(f"{what} needs at least {need} underdamped modes, got {d.n}")
    return d


# --------------------------------------------------------------------------- per mode


def xi_per_mode(omega: np.ndarray) -> np.ndarray:
    """Per-mode ξ_n = −2 Im ω_n / |ω_n|² from Eq. 11 (exact under B = K).

    Parameters
    ----------
    omega : array_like of complex
        Underdamped modes in rad/s, e^{-iωt} (Im ω ≤ 0; 3rd-quadrant entries
        give the same value as their 4th-quadrant mirror).

    Returns
    -------
    ndarray of float
        ξ_n in s, one per mode.

    Raises
    ------
    ValueError
        For a non-finite ω, Im ω > 0, or ω = 0.
    """
    x, y, a = _fold(_omega_array(omega))
    return -2.0 * y / a


def xi_per_mode_err(omega: np.ndarray, sigma_re, sigma_im) -> np.ndarray:
    """1σ of ξ_n = −2 Im ω/|ω|² propagated to first order from σ(Re ω), σ(Im ω).

    σ(ξ_n) = √((2 ξ_n Re ω σ_re)² + ((2 + 2 ξ_n Im ω) σ_im)²) / |ω|².

    Parameters
    ----------
    omega : array_like of complex
        Modes in rad/s (as for :func:`xi_per_mode`).
    sigma_re, sigma_im : array_like of float or float
        1σ of Re ω and Im ω in rad/s; NaN where not given.

    Returns
    -------
    ndarray of float
        σ(ξ_n) in s; NaN where a needed σ is missing (a σ multiplied by an
        exactly zero derivative is not needed).
    """
    w = _omega_array(omega)
    x, y, a = _fold(w)
    n = w.size
    sx = _sigma_array(sigma_re, n, "sigma_re")
    sy = _sigma_array(sigma_im, n, "sigma_im")
    sx = np.full(n, np.nan) if sx is None else sx
    sy = np.full(n, np.nan) if sy is None else sy
    xi = -2.0 * y / a
    dx = 2.0 * xi * x
    dy = 2.0 + 2.0 * xi * y
    with np.errstate(invalid="ignore"):
        tx = np.where(dx == 0, 0.0, dx * sx)
        ty = np.where(dy == 0, 0.0, dy * sy)
    return np.hypot(tx, ty) / a


