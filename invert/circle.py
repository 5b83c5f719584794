r"""ξ from the circle of Eq. 11, and diagnostics of proportional damping.

Theory (Johnson, Hu & Makse, Phys. Rev. E 91, 062208 (2015), Sec. II C)
-----------------------------------------------------------------------
Time dependence e^{-iωt}; a decaying mode has Im ω < 0. Under proportional
damping, B = K (Eq. 8), every mode of undamped frequency ω_n0 moves, as the
damping parameter ξ grows, along

    ω_n^±(ξ) = −i ξ ω_n0² / 2 ± ω_n0 √(1 − (ξ ω_n0 / 2)²)            (Eq. 9)

so |ω_n^±| = ω_n0 while the mode is underdamped (Eq. 10), and, for one value
of ξ, all underdamped modes lie on one circle through the origin,

    |ω_n + i/ξ| = 1/ξ,   centre −i/ξ, radius 1/ξ.                    (Eq. 11)

Squaring Eq. 11 gives the form used here, linear in ξ,

    e_n(ξ) ≡ ξ |ω_n|² + 2 Im ω_n = 0,   so   ξ_n = −2 Im ω_n / |ω_n|²   (per mode).

With cyclic frequency f = ω/2π the circle reads |f + i/(2πξ)| = 1/(2πξ).
ξ has the unit of time (s for ω in rad/s).

Rayleigh generalisation. Under any classical damping C = αM + βK (ξB → C)
each undamped mode solves λ² + (α + βω_n0²) λ + ω_n0² = 0 with ω = iλ, so
|ω_n| = ω_n0 still and −2 Im ω_n = α + β |ω_n|² exactly. α = 0, β = ξ is
Eq. 11; a significant α (or a free circle whose centre is off the imaginary
axis or that misses the origin, or a trend of ξ_n with |ω|) says the data are
not those of proportional damping. To first order in ΔB (Eq. 6) ξ_n =
ξ B̃_nn / ω_n0², so the circle's ξ is then an effective one.

Estimators (all take the underdamped modes folded to the 4th quadrant)
--------------------------------------------------------------------
Errors. Each mode may carry 1σ uncertainties σ(Re ω), σ(Im ω) (rad/s). The
residual e_n(ξ) is divided by its standard deviation propagated to first
order at the current ξ (effective-variance method, Orear, Am. J. Phys. 50,
912 (1982)):

    σ_e,n²(ξ) = 4 [(ξ Re ω_n σ_re)² + ((1 + ξ Im ω_n) σ_im)²].

To first order in the errors e_n/σ_e,n is the Mahalanobis distance of the
measured point from the circle, i.e. the orthogonal-distance (maximum-
likelihood) residual of an implicit model; with equal isotropic σ it is the
geometric distance |ω_n + i/ξ| − 1/ξ in units of σ. The algebraic form is
chosen over the explicit geometric distance because it is exactly zero on the
circle, polynomial (cheap on 10⁶ modes) and free of the cancellation
|ω + i/ξ| − 1/ξ suffers when ξ|ω| ≪ 1 (a circle of radius 1/ξ ≫ |ω|).

No σ given (all NaN): every mode gets σ_re = σ_im = 1 rad/s (equal isotropic
errors: the geometric circle fit), and all errors are scaled from the residual
scatter (reduced χ²), with Student-t quantiles for the intervals. Mixed given/
missing σ: missing entries of a component are filled with the median of that
component's given entries (a component given nowhere takes the other
component's value of the same mode); the count is recorded in ``details``.

* ``wls`` — weighted least squares with lmfit (Parameter ``xi``, min 0) on
  r_n = e_n(ξ)/σ_e,n(ξ), started from the closed-form weighted estimate
  ξ = −Σ w a b / Σ w a² (a = |ω|², b = 2 Im ω, w = 1/σ_e²) and an analytic
  Jacobian. σ given: lmfit's covariance is not scaled (``scale_covar=False``)
  and the stated σ are trusted unless reduced χ² > 1, in which case every error
  is multiplied by the Birge ratio S = √(χ²/ν) (as the Particle Data Group
  does): σ that underestimate the scatter do not give over-confident intervals,
  and correct σ keep ≈ nominal coverage (slightly above, by the chance of
  χ²/ν > 1). No σ: lmfit's ``scale_covar=True``. Intervals from the profile of
  χ²(ξ) — with one parameter the profile likelihood is χ²(ξ) itself (lmfit's
  ``conf_interval`` needs ≥ 2 variables, so the profile is solved here with
  Brent's method): χ²(ξ) − χ²_min = (S z)² for given σ, χ²(ξ) = χ²_min (1 + t²/ν)
  (lmfit's F-test) for scatter-scaled σ. For n > ``PROFILE_MAX_N`` modes the
  interval is ±z·stderr (the effective-variance χ² is quadratic in ξ to
  O(stderr/ξ) there), and for a zero-residual problem without σ (exact data) the
  interval collapses to value ± t·stderr; ``details["ci_method"]`` says which.
* ``robust`` — a skipped weighted mean (Hampel's X84 rule): start from the
  weighted median of ξ_n (weights 1/σ(ξ_n)), normalised residuals
  u_n = (ξ_n − ξ)/σ(ξ_n) at that ξ, robust scale s = 1.4826·median|u_n|; modes
  with |u_n| > ``cut``·s (default 3.5) are rejected and ξ is the weighted mean of
  the rest (two passes). It has the 50 % breakdown of the median, but gross
  outliers get zero influence (no O(contamination·σ) bias, unlike a Huber or
  median estimate), and on clean Gaussian data it is the WLS estimate. Errors:
  as for ``wls``, from the inliers' χ² (corrected for the truncation at ±cut·s).
* ``bootstrap`` — seeded resampling of modes with replacement; the statistic is
  the closed-form effective-variance weighted mean (``statistic="wls"``, weights
  frozen at the full-sample estimate) or the median of ξ_n; percentile intervals
  (Φ(±1) = 15.87/84.13 % and 2.5/97.5 %), stderr = std of the replicates. Small
  n: replicates vectorised in blocks; large n: one ``np.bincount`` of the
  resample indices per replicate (memory O(n)).

Diagnostics: :func:`fit_rayleigh` (lmfit, α and β, effective-variance weights
at the current β), :func:`fit_free_circle` (lmfit, centre a + ib and the
origin's offset g = |c| − r as parameters, radius r = |c| − g derived; residual
the geometric distance over its propagated σ), :func:`xi_trend` (lmfit,
weighted linear fit of ξ_n against |ω|), summarised by
:func:`proportional_verdict`. With exact (noise-free) data the errors are ~0;
a deviation below a relative floor (``EXACT_RTOL`` of the data's scale) is then
treated as zero rather than divided by a rounding-level error.

References: Johnson, Hu & Makse, PRE 91, 062208 (2015) (Eqs. 6, 8-11);
J. Orear, Am. J. Phys. 50, 912 (1982) (effective variance); R. T. Birge, Phys.
Rev. 40, 207 (1932) and PDG, "Introduction" (scale factor); F. R. Hampel et al.,
*Robust Statistics* (1986) (X84 rejection rule); B. Efron & R. Tibshirani, *An
Introduction to the Bootstrap* (1993); the layout follows scikit-rf's
``qfactor.py`` (theory in the module docstring, fits beside it).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import lmfit
import numpy as np
from scipy import optimize, special, stats

__all__ = [
    "ESTIMATORS",
    "EXACT_RTOL",
    "FreeCircleFit",
    "PROFILE_MAX_N",
    "RayleighFit",
    "TrendFit",
    "Verdict",
    "XiEstimate",
    "fit_free_circle",
    "fit_rayleigh",
    "fit_xi_bootstrap",
    "fit_xi_robust",
    "fit_xi_wls",
    "proportional_verdict",
    "recommend",
    "xi_per_mode",
    "xi_per_mode_err",
    "xi_trend",
]

#: Probability content of a 1σ interval, Φ(1) − Φ(−1).
P68 = float(special.erf(1.0 / math.sqrt(2.0)))
#: Probability content of the "95 %" interval.
P95 = 0.95
Z68 = 1.0
Z95 = float(stats.norm.ppf(0.975))

#: Fewest modes each fit accepts.
MIN_MODES = {"xi": 2, "rayleigh": 3, "trend": 3, "free_circle": 4}
#: Above this many modes the WLS interval is ±z·stderr instead of the χ² profile.
PROFILE_MAX_N = 20000
#: Relative floor below which a deviation (α, centre offset, trend) counts as zero.
EXACT_RTOL = 1e-9
#: Default rejection threshold of the robust estimator, in robust standard deviations.
ROBUST_CUT = 3.5
#: Above n·n_boot of this size the bootstrap loops over replicates with np.bincount.
_BOOT_BLOCK = 2_000_000


# --------------------------------------------------------------------------- results


def _json(v):
    """A JSON-ready copy of ``v`` (numpy scalars to Python, non-finite floats to None)."""
    if isinstance(v, Mapping):
        return {str(k): _json(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_json(x) for x in v]
    if isinstance(v, np.ndarray):
        return [_json(x) for x in v.tolist()]
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, (int, np.integer)):
        return int(v)
    if isinstance(v, (float, np.floating)):
        v = float(v)
        return v if math.isfinite(v) else None
    if v is None or isinstance(v, str):
        return v
    return str(v)


@dataclass
class XiEstimate:
    """One estimate of the damping parameter ξ.

    Attributes
    ----------
    value : float
        ξ in s (ω in rad/s).
    stderr : float
        1σ standard error of ξ in s.
    ci68, ci95 : tuple of float
        68.27 % and 95 % confidence intervals (lo, hi) in s.
    estimator : str
        ``"wls"``, ``"robust"``, ``"bootstrap"`` (or ``"fixed"`` from the caller).
    n_modes : int
        Number of modes that entered.
    details : dict
        Estimator-specific JSON-ready numbers (χ², reduced χ², AIC, BIC, the
        interval method, whether σ were given, ...); merged into :meth:`to_dict`.
    fit_report : str
        lmfit's fit report where lmfit was used (not in :meth:`to_dict`).
    result : object
        lmfit's ``MinimizerResult`` where lmfit was used (not in :meth:`to_dict`).
    inliers : ndarray of bool or None
        Modes kept by the robust estimator (not in :meth:`to_dict`).
    replicates : ndarray or None
        Bootstrap replicates of ξ in s (not in :meth:`to_dict`).
    """

    value: float
    stderr: float
    ci68: tuple[float, float]
    ci95: tuple[float, float]
    estimator: str
    n_modes: int
    details: dict = field(default_factory=dict)
    fit_report: str = field(default="", repr=False)
    result: object = field(default=None, repr=False)
    inliers: np.ndarray | None = field(default=None, repr=False)
    replicates: np.ndarray | None = field(default=None, repr=False)

    def to_dict(self) -> dict:
        """JSON-ready dict: value, stderr, ci68, ci95, estimator, unit ("s"), n_modes, details.

        Returns
        -------
        dict
            ``{"value", "stderr", "ci68": [lo, hi], "ci95": [lo, hi], "estimator",
            "unit": "s", "n_modes", ...details}`` with floats in s; non-finite
            numbers become None.
        """
        out = {
            "value": self.value,
            "stderr": self.stderr,
            "ci68": list(self.ci68),
            "ci95": list(self.ci95),
            "estimator": self.estimator,
            "unit": "s",
            "n_modes": self.n_modes,
        }
        for k, v in self.details.items():
            out.setdefault(k, v)
        return _json(out)


@dataclass
class RayleighFit:
    """Fit of −2 Im ω = α + β |ω|² (classical damping C = αM + βK).

    Attributes
    ----------
    alpha, alpha_err : float
        α and its 1σ in 1/s (rad/s).
    beta, beta_err : float
        β and its 1σ in s.
    significance : float
        |α|/σ_α (0 when |α| is below the relative floor, inf when σ_α = 0 and α is not).
    n_modes : int
        Number of modes.
    weighted : bool
        Whether measured σ were used (else errors scaled from the scatter).
    details : dict
        χ², reduced χ², AIC, BIC, correlation of α and β, Birge factor.
    result, fit_report
        lmfit's result and report (not in :meth:`to_dict`).
    """

    alpha: float
    alpha_err: float
    beta: float
    beta_err: float
    significance: float
    n_modes: int
    weighted: bool
    details: dict = field(default_factory=dict)
    fit_report: str = field(default="", repr=False)
    result: object = field(default=None, repr=False)

    def to_dict(self) -> dict:
        """JSON-ready dict (alpha in 1/s, beta in s, significance in σ).

        Returns
        -------
        dict
        """
        out = {"alpha": self.alpha, "alpha_err": self.alpha_err, "beta": self.beta,
               "beta_err": self.beta_err, "alpha_significance": self.significance,
               "unit_alpha": "1/s", "unit_beta": "s", "n_modes": self.n_modes,
               "weighted": self.weighted}
        for k, v in self.details.items():
            out.setdefault(k, v)
        return _json(out)


@dataclass
class FreeCircleFit:
    """Circle with free centre c = a + ib and radius r fitted to the modes.

    Under Eq. 11 the centre is (0, −1/ξ) and r = 1/ξ, so the origin lies on it.

    Attributes
    ----------
    centre_re, centre_re_err, centre_im, centre_im_err : float
        Centre a, b and 1σ in rad/s.
    radius, radius_err : float
        r and 1σ in rad/s.
    origin_offset, origin_offset_err : float
        g = |c| − r (the origin's distance off the circle, > 0 outside) and 1σ, rad/s.
    centre_offaxis_sigma : float
        |a|/σ_a (0 below the relative floor, inf for zero error).
    origin_offset_sigma : float
        |g|/σ_g (same conventions).
    n_modes : int
    weighted : bool
    details : dict
        χ², reduced χ², AIC, BIC, correlations, ξ = 1/r.
    result, fit_report
        lmfit's result and report (not in :meth:`to_dict`).
    """

    centre_re: float
    centre_re_err: float
    centre_im: float
    centre_im_err: float
    radius: float
    radius_err: float
    origin_offset: float
    origin_offset_err: float
    centre_offaxis_sigma: float
    origin_offset_sigma: float
    n_modes: int
    weighted: bool
    details: dict = field(default_factory=dict)
    fit_report: str = field(default="", repr=False)
    result: object = field(default=None, repr=False)

    def to_dict(self) -> dict:
        """JSON-ready dict (lengths in rad/s, offsets in σ).

        Returns
        -------
        dict
        """
        out = {k: getattr(self, k) for k in (
            "centre_re", "centre_re_err", "centre_im", "centre_im_err", "radius",
            "radius_err", "origin_offset", "origin_offset_err", "centre_offaxis_sigma",
            "origin_offset_sigma", "n_modes", "weighted")}
        out["unit"] = "rad/s"
        for k, v in self.details.items():
            out.setdefault(k, v)
        return _json(out)


@dataclass
class TrendFit:
    """Weighted linear fit ξ_n = intercept + slope · (|ω_n| − omega_ref).

    Attributes
    ----------
    slope, slope_err : float
        Slope of ξ_n against |ω| and 1σ in s² (s per rad/s).
    intercept, intercept_err : float
        ξ at |ω| = omega_ref, in s.
    omega_ref : float
        Weighted mean |ω| in rad/s (decorrelates slope and intercept).
    relative_change : float
        slope · (max|ω| − min|ω|) / intercept: fractional change of ξ_n across the data.
    significance : float
        |slope|/σ_slope (0 below the relative floor, inf for zero error).
    n_modes : int
    weighted : bool
    details : dict
    result, fit_report
        lmfit's result and report (not in :meth:`to_dict`).
    """

    slope: float
    slope_err: float
    intercept: float
    intercept_err: float
    omega_ref: float
    relative_change: float
    significance: float
    n_modes: int
    weighted: bool
    details: dict = field(default_factory=dict)
    fit_report: str = field(default="", repr=False)
    result: object = field(default=None, repr=False)

    def to_dict(self) -> dict:
        """JSON-ready dict (slope in s², intercept in s, omega_ref in rad/s).

        Returns
        -------
        dict
        """
        out = {k: getattr(self, k) for k in (
            "slope", "slope_err", "intercept", "intercept_err", "omega_ref",
            "relative_change", "significance", "n_modes", "weighted")}
        out.update(unit_slope="s^2", unit_intercept="s")
        for k, v in self.details.items():
            out.setdefault(k, v)
        return _json(out)


@dataclass(frozen=True)
class Verdict:
    """Whether the modes are consistent with proportional damping.

    Attributes
    ----------
    consistent : bool
        False when any test deviates by more than ``nsigma``.
    reason : str
        The tests and their numbers, failing ones first.
    nsigma : float
        The threshold used.
    tests : dict
        Test name -> deviation in σ (inf for a deviation with zero uncertainty).
    """

    consistent: bool
    reason: str
    nsigma: float = 3.0
    tests: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        """JSON-ready dict ``{"consistent", "reason", "nsigma", "tests"}``.

        Returns
        -------
        dict
        """
        return _json({"consistent": self.consistent, "reason": self.reason,
                      "nsigma": self.nsigma, "tests": self.tests})


# --------------------------------------------------------------------------- inputs


@dataclass(frozen=True)
class _Modes:
    """Validated 4th-quadrant modes with their σ and precomputed terms."""

    x: np.ndarray       # Re ω ≥ 0, rad/s
    y: np.ndarray       # Im ω ≤ 0, rad/s
    a: np.ndarray       # |ω|²
    b: np.ndarray       # 2 Im ω
    sx: np.ndarray      # σ(Re ω) (1 where no σ given)
    sy: np.ndarray      # σ(Im ω)
    P: np.ndarray       # σ_e²(k) = k² P + k Q + R
    Q: np.ndarray
    R: np.ndarray
    weighted: bool
    n_filled: int

    @property
    def n(self) -> int:
        return int(self.x.size)

    @property
    def xi_n(self) -> np.ndarray:
        return -self.b / self.a

    def var_e(self, k: float) -> np.ndarray:
        """σ_e,n²(ξ=k) of the circle residual e_n."""
        return (k * self.P + self.Q) * k + self.R

    def sigma_info(self) -> dict:
        return {"weighted": self.weighted,
                "sigma_source": "given" if self.weighted else "scatter (no sigma given)",
                "n_sigma_filled": self.n_filled}


def _omega_array(omega) -> np.ndarray:
    w = np.asarray(omega)
    if w.ndim != 1:
        w = w.ravel()
    w = w.astype(complex, copy=False)
    if w.size and not np.all(np.isfinite(w)):
        i = int(np.flatnonzero(~np.isfinite(w))[0])
        raise ValueError(f"omega[{i}] = {w[i]!r} is not finite")
    return w


def _check_modes(w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    x = np.abs(w.real)              # fold the 3rd quadrant onto the 4th: −ω* has Re ≥ 0
    y = w.imag
    if y.size and y.max() > 0:
        i = int(np.argmax(y))
        raise ValueError(
            f"omega[{i}] = {w[i]!r} has Im ω > 0: not a decaying mode in the e^(-iωt) "
            "convention (convert e^(+iωt) data by conjugation before fitting)")
    zero = (x == 0) & (y == 0)
    if zero.any():
        i = int(np.flatnonzero(zero)[0])
        raise ValueError(f"omega[{i}] = 0: a zero-frequency mode carries no ξ (Eq. 11); "
                         "leave near-zero modes out")
    return x, y


def _sigma_array(s, n: int, name: str) -> np.ndarray:
    if s is None:
        return np.full(n, np.nan)
    arr = np.asarray(s, dtype=float)
    try:
        arr = np.broadcast_to(arr, (n,)) if arr.ndim == 0 else arr.ravel()
    except ValueError as exc:  # pragma: no cover - broadcast_to of a scalar cannot fail
        raise ValueError(f"{name} must be a scalar or have one entry per mode") from exc
    if arr.size != n:
        raise ValueError(f"{name} has {arr.size} entries for {n} modes")
    bad = np.isinf(arr) | (arr < 0)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise ValueError(f"{name}[{i}] = {arr[i]!r}: a 1σ uncertainty must be finite and >= 0 "
                         "(NaN = not given)")
    return np.array(arr, dtype=float)


def _fill(s: np.ndarray, other: np.ndarray) -> tuple[np.ndarray, int]:
    miss = np.isnan(s)
    k = int(miss.sum())
    if not k:
        return s, 0
    if k < s.size:
        s = np.where(miss, np.median(s[~miss]), s)
    else:
        s = np.where(np.isnan(other), np.nanmedian(other), other)
    return s, k


def _prepare(omega, sigma_re, sigma_im, *, need: int, what: str) -> _Modes:
    w = _omega_array(omega)
    n = w.size
    if n < need:
        raise ValueError(f"{what} needs at least {need} underdamped modes, got {n}")
    x, y = _check_modes(w)
    sx = _sigma_array(sigma_re, n, "sigma_re")
    sy = _sigma_array(sigma_im, n, "sigma_im")
    given_x, given_y = ~np.isnan(sx), ~np.isnan(sy)
    weighted = bool(given_x.any() or given_y.any())
    n_filled = 0
    if weighted:
        sx_f, kx = _fill(sx, sy)
        sy_f, ky = _fill(sy, sx)
        sx, sy = sx_f, sy_f
        n_filled = int(np.count_nonzero(~(given_x & given_y)))
        del kx, ky
        both0 = (sx == 0) & (sy == 0)
        if both0.any():
            i = int(np.flatnonzero(both0)[0])
            raise ValueError(f"sigma_re[{i}] = sigma_im[{i}] = 0: the mode would get an "
                             "infinite weight; give its uncertainty or leave it out")
    else:
        sx = np.ones(n)
        sy = sx
    a = x * x + y * y
    sx2, sy2 = sx * sx, sy * sy
    P = 4.0 * (x * x * sx2 + y * y * sy2)
    Q = 8.0 * y * sy2
    R = 4.0 * sy2
    return _Modes(x=x, y=y, a=a, b=2.0 * y, sx=sx, sy=sy, P=P, Q=Q, R=R,
                  weighted=weighted, n_filled=n_filled)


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
    w = _omega_array(omega)
    x, y = _check_modes(w)
    return -2.0 * y / (x * x + y * y)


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
    x, y = _check_modes(w)
    n = w.size
    sx = _sigma_array(sigma_re, n, "sigma_re")
    sy = _sigma_array(sigma_im, n, "sigma_im")
    a = x * x + y * y
    xi = -2.0 * y / a
    dx = 2.0 * xi * x
    dy = 2.0 + 2.0 * xi * y
    with np.errstate(invalid="ignore"):
        tx = np.where(dx == 0, 0.0, dx * sx)
        ty = np.where(dy == 0, 0.0, dy * sy)
    return np.hypot(tx, ty) / a


# --------------------------------------------------------------------------- helpers


def _t_or_z(weighted: bool, nu: int, p: float) -> float:
    """Two-sided quantile: normal for trusted σ, Student t(ν) for scatter-scaled σ."""
    q = 0.5 + 0.5 * p
    return float(stats.norm.ppf(q)) if weighted else float(stats.t.ppf(q, max(nu, 1)))


def _birge(redchi: float) -> float:
    return math.sqrt(max(1.0, redchi)) if math.isfinite(redchi) else 1.0


def _wls_start(m: _Modes, k: float | None = None, iters: int = 3) -> float:
    """Fixed-point of the effective-variance weighted mean ξ = −Σ w a b / Σ w a²."""
    if k is None:
        k = float(-np.dot(m.a, m.b) / np.dot(m.a, m.a))
    for _ in range(iters):
        w = m.a / m.var_e(k)
        k_new = float(-np.dot(w, m.b) / np.dot(w, m.a))
        if abs(k_new - k) <= 1e-14 * abs(k_new):
            k = k_new
            break
        k = k_new
    return k


def _stat(result, name: str) -> float:
    v = getattr(result, name, np.nan)
    return float(v) if v is not None else float("nan")


def _fit_stats(result) -> dict:
    return {"chisqr": _stat(result, "chisqr"), "redchi": _stat(result, "redchi"),
            "aic": _stat(result, "aic"), "bic": _stat(result, "bic"),
            "nfree": int(result.nfree), "nfev": int(result.nfev),
            "success": bool(result.success), "message": str(result.message)}


def _minimize(fcn, jac, params: lmfit.Parameters, scale_covar: bool):
    mini = lmfit.Minimizer(fcn, params, scale_covar=scale_covar, nan_policy="propagate")
    res = mini.minimize(method="leastsq", Dfun=jac, col_deriv=1)
    return mini, res


def _significance(value: float, err: float, floor: float) -> float:
    if not math.isfinite(value):
        return float("nan")
    if abs(value) <= floor:
        return 0.0
    if not (err > 0) or not math.isfinite(err):
        return float("inf")
    return abs(value) / err


def _cov_err(result, names: list[str], scale: float) -> dict[str, float]:
    """1σ of each parameter from lmfit (times ``scale``), NaN where lmfit has none."""
    out = {}
    for nm in names:
        se = result.params[nm].stderr
        out[nm] = float(se) * scale if se is not None and np.isfinite(se) else float("nan")
    return out


# --------------------------------------------------------------------------- ξ: WLS


def fit_xi_wls(omega: np.ndarray, sigma_re=None, sigma_im=None) -> XiEstimate:
    """ξ by weighted least squares on the circle residual of Eq. 11 (lmfit).

    Minimises Σ_n [e_n(ξ)/σ_e,n(ξ)]² with e_n = ξ|ω_n|² + 2 Im ω_n and σ_e,n its
    effective standard deviation (module docstring).

    Parameters
    ----------
    omega : array_like of complex
        Underdamped modes in rad/s, e^{-iωt}, folded to the 4th quadrant (Im ω ≤ 0).
    sigma_re, sigma_im : array_like of float or float, optional
        1σ of Re ω and Im ω in rad/s; None/NaN = not given (then unweighted
        geometric fit, errors scaled from the scatter).

    Returns
    -------
    XiEstimate
        ``estimator="wls"``; value, stderr and intervals in s; ``details`` holds
        lmfit's chisqr, redchi, aic, bic, the χ² p-value (σ given), the Birge
        factor, ``ci_method``; ``fit_report`` and ``result`` hold lmfit's.

    Raises
    ------
    ValueError
        Fewer than 2 modes, or bad ω / σ (message names the index).
    """
    m = _prepare(omega, sigma_re, sigma_im, need=MIN_MODES["xi"], what="fit_xi_wls")
    a, b, P, Q, R = m.a, m.b, m.P, m.Q, m.R
    k0 = _wls_start(m)
    cache: dict = {}

    def resid_k(k: float) -> np.ndarray:
        s2 = (k * P + Q) * k + R
        s = np.sqrt(s2)
        r = (k * a + b) / s
        cache.update(k=k, s2=s2, s=s, r=r)
        return r

    def fcn(p):
        return resid_k(p["xi"].value)

    def jac(p):
        k = p["xi"].value
        if cache.get("k") != k:
            resid_k(k)
        s2, s, r = cache["s2"], cache["s"], cache["r"]
        return ((a - r * s * (k * P + 0.5 * Q) / s2) / s)[None, :]

    params = lmfit.Parameters()
    params.add("xi", value=max(k0, 0.0), min=0.0)
    _, res = _minimize(fcn, jac, params, scale_covar=not m.weighted)
    xi = float(res.params["xi"].value)
    nu = m.n - 1
    chi2 = float(np.dot(resid_k(xi), resid_k(xi)))
    redchi = chi2 / nu
    details = {**m.sigma_info(), **_fit_stats(res), "residual": "effective-variance circle "
               "residual (xi|w|^2 + 2 Im w)/sigma_e"}
    S = _birge(redchi) if m.weighted else 1.0
    se = res.params["xi"].stderr
    if se is None or not np.isfinite(se):
        # e.g. at the bound ξ = 0: Fisher information from the analytic Jacobian
        J = jac(res.params)[0]
        se = 1.0 / math.sqrt(float(np.dot(J, J)))
        if not m.weighted:
            se *= math.sqrt(redchi)
        details["stderr_method"] = "analytic Jacobian (lmfit gave no stderr)"
    else:
        details["stderr_method"] = "lmfit covariance"
    se = float(se) * S
    if m.weighted:
        details["p_value"] = float(stats.chi2.sf(chi2, nu))
        details["birge_factor"] = S
        details["scale_covar"] = "no (sigma trusted; errors x sqrt(redchi) when redchi > 1)"
    else:
        details["scale_covar"] = "yes (errors scaled from the residual scatter)"
    q68 = _t_or_z(m.weighted, nu, P68)
    q95 = _t_or_z(m.weighted, nu, P95)
    scale = float(np.sqrt(a.max()))
    exact = (not m.weighted) and chi2 <= (EXACT_RTOL * 1e-3 * scale) ** 2 * m.n
    if exact:
        method = "wald (zero residual: profile undefined)"
        ci = {p: (xi - q * se, xi + q * se) for p, q in ((68, q68), (95, q95))}
    elif m.n > PROFILE_MAX_N:
        method = f"wald (n > {PROFILE_MAX_N}: chi2 quadratic in xi to O(stderr/xi))"
        ci = {p: (xi - q * se, xi + q * se) for p, q in ((68, q68), (95, q95))}
    else:
        def chi2_at(k: float) -> float:
            r = (k * a + b) / np.sqrt((k * P + Q) * k + R)
            return float(np.dot(r, r))

        ci = {}
        method = "profile chi2(xi) (one parameter: the profile likelihood is chi2 itself)"
        for p, q in ((68, q68), (95, q95)):
            target = chi2 + (S * q) ** 2 if m.weighted else chi2 * (1.0 + q * q / nu)
            lo = _profile_root(chi2_at, xi, -q * se, target)
            hi = _profile_root(chi2_at, xi, q * se, target)
            if lo is None or hi is None:
                method = "wald (profile root not bracketed)"
                ci = {p2: (xi - q2 * se, xi + q2 * se) for p2, q2 in ((68, q68), (95, q95))}
                break
            ci[p] = (lo, hi)
    if ci[95][0] < 0 or ci[68][0] < 0:
        details["clipped_at_zero"] = True
        ci = {p: (max(lo, 0.0), hi) for p, (lo, hi) in ci.items()}
    details["ci_method"] = method
    return XiEstimate(value=xi, stderr=se, ci68=(float(ci[68][0]), float(ci[68][1])),
                      ci95=(float(ci[95][0]), float(ci[95][1])), estimator="wls",
                      n_modes=m.n, details=details, fit_report=lmfit.fit_report(res),
                      result=res)


def _profile_root(chi2_at: Callable[[float], float], x0: float, step: float,
                  target: float) -> float | None:
    """x on the side of ``step`` where chi2_at(x) = target (chi2_at(x0) < target)."""
    if step == 0 or not math.isfinite(step):
        return None
    x1 = x0 + step
    for _ in range(60):
        if chi2_at(x1) >= target:
            return float(optimize.brentq(lambda k: chi2_at(k) - target, min(x0, x1),
                                         max(x0, x1), xtol=1e-15 * max(abs(x0), 1e-300),
                                         rtol=1e-12))
        step *= 2.0
        x1 = x0 + step
    return None


# --------------------------------------------------------------------------- ξ: robust


def _weighted_median(v: np.ndarray, w: np.ndarray) -> float:
    """Smallest v whose cumulative weight reaches half the total (quickselect, O(n))."""
    half = 0.5 * float(w.sum())
    below = 0.0
    while v.size > 512:
        k = v.size // 2
        p = np.partition(v, k)[k]
        lo = v < p
        wlo = float(w.sum(where=lo))
        if below + wlo >= half:
            v, w = v[lo], w[lo]
            continue
        eq = v == p
        weq = float(w.sum(where=eq))
        if below + wlo + weq >= half:
            return float(p)
        below += wlo + weq
        hi = v > p
        v, w = v[hi], w[hi]
    o = np.argsort(v, kind="stable")
    c = below + np.cumsum(w[o])
    i = min(int(np.searchsorted(c, half, side="left")), v.size - 1)
    return float(v[o][i])


def fit_xi_robust(omega: np.ndarray, sigma_re=None, sigma_im=None, *,
                  cut: float = ROBUST_CUT) -> XiEstimate:
    """ξ robust to gross outliers: skipped weighted mean of ξ_n (X84 rule).

    Start from the weighted median of ξ_n (weights 1/σ(ξ_n)), reject modes
    farther than ``cut`` robust standard deviations (1.4826·MAD of the
    normalised residuals), and take the effective-variance weighted mean of the
    rest; two passes. Keeps its value with up to ~50 % gross outliers (by
    weight); equals the WLS estimate on clean data.

    Parameters
    ----------
    omega : array_like of complex
        Underdamped modes in rad/s, e^{-iωt}, 4th quadrant.
    sigma_re, sigma_im : array_like of float or float, optional
        1σ of Re ω and Im ω in rad/s; None/NaN = not given.
    cut : float
        Rejection threshold in robust standard deviations (default 3.5).

    Returns
    -------
    XiEstimate
        ``estimator="robust"``; value, stderr, intervals in s; ``details`` has
        n_rejected, the robust scale, the cut, and the number of rejections
        Gaussian noise alone would give; ``inliers`` the kept modes.

    Raises
    ------
    ValueError
        Fewer than 2 modes, ``cut`` ≤ 0, or bad ω / σ.
    """
    if not (cut > 0 and math.isfinite(cut)):
        raise ValueError(f"cut must be a finite number > 0, got {cut!r}")
    m = _prepare(omega, sigma_re, sigma_im, need=MIN_MODES["xi"], what="fit_xi_robust")
    xi_n = m.xi_n
    sig0 = np.sqrt(m.var_e(0.0) + (m.P * xi_n + m.Q) * xi_n) / m.a    # σ(ξ_n) at own ξ_n
    with np.errstate(divide="ignore"):
        w0 = np.where(sig0 > 0, 1.0 / sig0, 0.0)
    if not (w0 > 0).any():
        w0 = np.ones_like(w0)
    centre = _weighted_median(xi_n, w0)
    tol = 1e-12 * max(abs(centre), np.finfo(float).tiny)
    scale = 0.0
    inl = np.ones(m.n, dtype=bool)
    for _ in range(2):
        sig = np.sqrt(m.var_e(centre)) / m.a
        u = np.abs(xi_n - centre) / sig
        scale = 1.4826 * float(np.median(u))
        inl = np.abs(xi_n - centre) <= cut * scale * sig + tol
        if inl.sum() < 2:
            raise ValueError("fit_xi_robust: fewer than 2 modes left after outlier rejection")
        w = 1.0 / (sig[inl] * sig[inl])
        centre = float(np.dot(w, xi_n[inl]) / w.sum())
    sig = np.sqrt(m.var_e(centre)) / m.a
    w = 1.0 / (sig[inl] * sig[inl])
    sw = float(w.sum())
    xi = float(np.dot(w, xi_n[inl]) / sw)
    n_in = int(inl.sum())
    nu = n_in - 1
    chi2 = float(np.dot(w, (xi_n[inl] - xi) ** 2))
    # variance of a standard normal truncated at ±cut
    kappa = 1.0 - 2.0 * cut * stats.norm.pdf(cut) / (2.0 * stats.norm.cdf(cut) - 1.0)
    redchi = chi2 / (nu * kappa)
    S = _birge(redchi) if m.weighted else math.sqrt(redchi)
    se = S / math.sqrt(sw)
    q68 = _t_or_z(m.weighted, nu, P68)
    q95 = _t_or_z(m.weighted, nu, P95)
    p_out = 2.0 * float(stats.norm.sf(cut))
    details = {**m.sigma_info(), "n_rejected": m.n - n_in,
               "rejected_fraction": (m.n - n_in) / m.n,
               "expected_rejections_gaussian": m.n * p_out,
               "robust_scale": scale, "cut": cut, "chisqr_inliers": chi2,
               "redchi_inliers": redchi,
               "method": "skipped weighted mean (X84): weighted median start, "
                         "|u| > cut * 1.4826 MAD rejected, effective-variance weighted mean",
               "ci_method": "wald (t quantiles)" if not m.weighted else "wald (normal)"}
    if m.weighted:
        details["birge_factor"] = S
    ci68 = (xi - q68 * se, xi + q68 * se)
    ci95 = (xi - q95 * se, xi + q95 * se)
    if ci95[0] < 0:
        details["clipped_at_zero"] = True
        ci68, ci95 = (max(ci68[0], 0.0), ci68[1]), (max(ci95[0], 0.0), ci95[1])
    return XiEstimate(value=xi, stderr=float(se), ci68=ci68, ci95=ci95, estimator="robust",
                      n_modes=m.n, details=details, inliers=inl)


# --------------------------------------------------------------------------- ξ: bootstrap


def fit_xi_bootstrap(omega: np.ndarray, sigma_re=None, sigma_im=None, *, n_boot: int = 1000,
                     seed: int | np.random.Generator | None = 0, progress: bool = False,
                     statistic: str = "wls") -> XiEstimate:
    """ξ with a seeded bootstrap over modes (resampling with replacement).

    Parameters
    ----------
    omega : array_like of complex
        Underdamped modes in rad/s, e^{-iωt}, 4th quadrant.
    sigma_re, sigma_im : array_like of float or float, optional
        1σ of Re ω and Im ω in rad/s (weights of the ``wls`` statistic); None/NaN
        = not given (equal isotropic errors).
    n_boot : int
        Number of bootstrap replicates (≥ 10).
    seed : int, numpy Generator or None
        Seed of the ``numpy.random.default_rng`` (same seed, same result).
    progress : bool
        Show a tqdm progress bar.
    statistic : {"wls", "median"}
        ``wls``: effective-variance weighted mean Σ w ξ_n / Σ w (weights frozen at
        the full-sample estimate); ``median``: median of ξ_n.

    Returns
    -------
    XiEstimate
        ``estimator="bootstrap"``; value = the statistic on all modes (s),
        stderr = std of the replicates, percentile intervals; ``replicates``.

    Raises
    ------
    ValueError
        Fewer than 2 modes, bad ``n_boot`` or ``statistic``, bad ω / σ.
    """
    if statistic not in ("wls", "median"):
        raise ValueError(f"statistic must be 'wls' or 'median', got {statistic!r}")
    if isinstance(n_boot, bool) or int(n_boot) != n_boot or n_boot < 10:
        raise ValueError(f"n_boot must be an integer >= 10, got {n_boot!r}")
    n_boot = int(n_boot)
    m = _prepare(omega, sigma_re, sigma_im, need=MIN_MODES["xi"], what="fit_xi_bootstrap")
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    n = m.n
    xi_n = m.xi_n
    if statistic == "wls":
        k = _wls_start(m, iters=20)
        w = m.a * m.a / m.var_e(k)
        wx = w * xi_n
        value = float(wx.sum() / w.sum())
    else:
        order = np.argsort(xi_n, kind="stable")
        xs = xi_n[order]
        value = float(np.median(xi_n))
    reps = np.empty(n_boot)
    from tqdm.auto import tqdm

    bar = tqdm(total=n_boot, desc="bootstrap xi", unit="rep", disable=not progress)
    try:
        if n * n_boot <= _BOOT_BLOCK or n <= 2048:
            block = max(1, min(n_boot, _BOOT_BLOCK // n))
            for start in range(0, n_boot, block):
                stop = min(n_boot, start + block)
                idx = rng.integers(0, n, size=(stop - start, n))
                if statistic == "wls":
                    reps[start:stop] = wx[idx].sum(axis=1) / w[idx].sum(axis=1)
                else:
                    reps[start:stop] = np.median(xi_n[idx], axis=1)
                bar.update(stop - start)
        else:
            lo_rank, hi_rank = (n + 1) // 2, n // 2 + 1   # 1-based ranks of the median
            for i in range(n_boot):
                idx = rng.integers(0, n, size=n, dtype=np.int64 if n > 2**31 - 1 else np.int32)
                if statistic == "wls":
                    c = np.bincount(idx, minlength=n).astype(float)
                    reps[i] = float(np.dot(c, wx) / np.dot(c, w))
                else:
                    c = np.cumsum(np.bincount(idx, minlength=n)[order])
                    j = np.searchsorted(c, [lo_rank, hi_rank], side="left")
                    reps[i] = 0.5 * (xs[j[0]] + xs[j[1]])
                bar.update(1)
    finally:
        bar.close()
    p = [100.0 * (0.5 - P68 / 2), 100.0 * (0.5 + P68 / 2), 2.5, 97.5]
    lo68, hi68, lo95, hi95 = np.percentile(reps, p)
    se = float(np.std(reps, ddof=1))
    details = {**m.sigma_info(), "n_boot": n_boot,
               "seed": seed if isinstance(seed, (int, np.integer)) else None,
               "statistic": statistic, "replicate_mean": float(reps.mean()),
               "bias": float(reps.mean()) - value, "ci_method": "percentile"}
    return XiEstimate(value=value, stderr=se, ci68=(float(lo68), float(hi68)),
                      ci95=(float(lo95), float(hi95)), estimator="bootstrap", n_modes=n,
                      details=details, replicates=reps)


#: Estimator name -> function(omega, sigma_re, sigma_im, ...) -> XiEstimate.
ESTIMATORS: dict[str, Callable[..., XiEstimate]] = {
    "wls": fit_xi_wls,
    "robust": fit_xi_robust,
    "bootstrap": fit_xi_bootstrap,
}


def recommend(estimates: Mapping[str, XiEstimate], *, p_min: float = 1e-3,
              nsigma: float = 3.0) -> str:
    """Name of the estimate to report as *the* ξ.

    Rule, in order:

    1. ``robust`` when it rejected more modes than Gaussian noise explains
       (n_rejected > expected + 3√expected + 1) *and* its value differs from
       the WLS value by more than ``nsigma`` robust standard errors — outliers
       that matter;
    2. ``wls`` when σ were given and the WLS χ² is acceptable (p ≥ ``p_min``);
    3. σ given but χ² unacceptable without such outliers (σ too small, or scatter
       from B ≠ K): ``bootstrap`` (coverage from the actual scatter) if present;
    4. no σ: ``wls`` (its errors are already scaled from the scatter).

    A name missing from ``estimates`` is skipped (falling back in the order
    wls, robust, bootstrap).

    Parameters
    ----------
    estimates : mapping of str to XiEstimate
        Estimates by name (as returned by :data:`ESTIMATORS`).
    p_min : float
        Smallest acceptable χ² p-value of the WLS fit.
    nsigma : float
        Threshold on |ξ_wls − ξ_robust| in robust standard errors.

    Returns
    -------
    str
        A key of ``estimates``.
    """
    if not estimates:
        raise ValueError("recommend needs at least one estimate")
    wls, rob = estimates.get("wls"), estimates.get("robust")
    if rob is not None:
        d = rob.details
        exp = float(d.get("expected_rejections_gaussian", 0.0))
        many = d.get("n_rejected", 0) > exp + 3.0 * math.sqrt(exp) + 1.0
        moved = wls is None or abs(wls.value - rob.value) > nsigma * rob.stderr
        if many and moved:
            return "robust"
    if wls is not None:
        if not wls.details.get("weighted", False):
            return "wls"
        if wls.details.get("p_value", 1.0) >= p_min:
            return "wls"
        if "bootstrap" in estimates:
            return "bootstrap"
        return "wls"
    for name in ("robust", "bootstrap"):
        if name in estimates:
            return name
    return next(iter(estimates))


# --------------------------------------------------------------------------- diagnostics


def fit_rayleigh(omega: np.ndarray, sigma_re=None, sigma_im=None) -> RayleighFit:
    """Fit −2 Im ω = α + β|ω|² (Rayleigh damping C = αM + βK) with lmfit.

    Residual (α + β|ω_n|² + 2 Im ω_n)/σ_e,n(β), σ_e the effective standard
    deviation at the current β (as for :func:`fit_xi_wls`); α = 0, β = ξ is Eq. 11.

    Parameters
    ----------
    omega : array_like of complex
        Underdamped modes in rad/s, e^{-iωt}, 4th quadrant.
    sigma_re, sigma_im : array_like of float or float, optional
        1σ of Re ω and Im ω in rad/s; None/NaN = not given (scatter-scaled errors).

    Returns
    -------
    RayleighFit
        α (1/s) and β (s) with 1σ, |α|/σ_α.

    Raises
    ------
    ValueError
        Fewer than 3 modes, or bad ω / σ.
    """
    m = _prepare(omega, sigma_re, sigma_im, need=MIN_MODES["rayleigh"], what="fit_rayleigh")
    a, b, P, Q, R = m.a, m.b, m.P, m.Q, m.R
    # closed-form start: weighted linear LS of −b on (1, a), weights at β from the circle fit
    beta = _wls_start(m)
    for _ in range(3):
        w = 1.0 / m.var_e(beta)
        sw, sa, saa = w.sum(), np.dot(w, a), np.dot(w, a * a)
        sb, sab = -np.dot(w, b), -np.dot(w, a * b)
        det = sw * saa - sa * sa
        alpha0 = float((saa * sb - sa * sab) / det)
        beta_new = float((sw * sab - sa * sb) / det)
        done = abs(beta_new - beta) <= 1e-14 * abs(beta_new)
        beta = beta_new
        if done:
            break
    cache: dict = {}

    def resid(al: float, be: float) -> np.ndarray:
        s2 = (be * P + Q) * be + R
        s = np.sqrt(s2)
        r = (al + be * a + b) / s
        cache.update(k=(al, be), s2=s2, s=s, r=r)
        return r

    def fcn(p):
        return resid(p["alpha"].value, p["beta"].value)

    def jac(p):
        al, be = p["alpha"].value, p["beta"].value
        if cache.get("k") != (al, be):
            resid(al, be)
        s2, s, r = cache["s2"], cache["s"], cache["r"]
        return np.vstack([1.0 / s, (a - r * s * (be * P + 0.5 * Q) / s2) / s])

    params = lmfit.Parameters()
    params.add("alpha", value=alpha0)
    params.add("beta", value=beta)
    _, res = _minimize(fcn, jac, params, scale_covar=not m.weighted)
    S = _birge(float(res.redchi)) if m.weighted else 1.0
    err = _cov_err(res, ["alpha", "beta"], S)
    al, be = float(res.params["alpha"].value), float(res.params["beta"].value)
    floor = EXACT_RTOL * float(np.abs(b).max())
    sig = _significance(al, err["alpha"], floor)
    details = {**m.sigma_info(), **_fit_stats(res)}
    corr = res.params["alpha"].correl
    details["correl_alpha_beta"] = float(corr["beta"]) if corr and "beta" in corr else None
    if m.weighted:
        details["birge_factor"] = S
        details["p_value"] = float(stats.chi2.sf(res.chisqr, res.nfree))
    return RayleighFit(alpha=al, alpha_err=err["alpha"], beta=be, beta_err=err["beta"],
                       significance=sig, n_modes=m.n, weighted=m.weighted, details=details,
                       fit_report=lmfit.fit_report(res), result=res)


def fit_free_circle(omega: np.ndarray, sigma_re=None, sigma_im=None) -> FreeCircleFit:
    """Fit a circle with free centre and radius (lmfit); under Eq. 11 c = −i/ξ, r = 1/ξ.

    Parameters are the centre a + ib and the origin's offset g = |c| − r (so the
    test "origin on the circle" is a parameter with its own error); r = |c| − g
    is derived. Residual: geometric distance |ω_n − c| − r divided by its σ
    propagated from σ(Re ω), σ(Im ω) (1 rad/s each when none given, then errors
    are scaled from the scatter). Start: algebraic (Kåsa) fit on centred data.

    Parameters
    ----------
    omega : array_like of complex
        Underdamped modes in rad/s, e^{-iωt}, 4th quadrant.
    sigma_re, sigma_im : array_like of float or float, optional
        1σ of Re ω and Im ω in rad/s; None/NaN = not given.

    Returns
    -------
    FreeCircleFit
        Centre, radius, origin offset (rad/s) with 1σ; |a|/σ_a and |g|/σ_g.

    Raises
    ------
    ValueError
        Fewer than 4 modes, collinear modes, or bad ω / σ.
    """
    m = _prepare(omega, sigma_re, sigma_im, need=MIN_MODES["free_circle"],
                 what="fit_free_circle")
    x, y, sx, sy = m.x, m.y, m.sx, m.sy
    # Kåsa: (x-a)^2 + (y-b)^2 = r^2, linear in (a, b, c) on centred, scaled coordinates
    wk = 1.0 / (sx * sx + sy * sy)
    x0 = float(np.dot(wk, x) / wk.sum())
    y0 = float(np.dot(wk, y) / wk.sum())
    u, v = x - x0, y - y0
    L = float(np.sqrt(np.dot(wk, u * u + v * v) / wk.sum()))
    if not L > 0:
        raise ValueError("fit_free_circle: all modes coincide")
    u, v = u / L, v / L
    z = u * u + v * v
    A = np.array([[np.dot(wk, u * u), np.dot(wk, u * v), np.dot(wk, u)],
                  [0.0, np.dot(wk, v * v), np.dot(wk, v)],
                  [0.0, 0.0, wk.sum()]])
    A[1, 0], A[2, 0], A[2, 1] = A[0, 1], A[0, 2], A[1, 2]
    rhs = np.array([np.dot(wk, u * z), np.dot(wk, v * z), np.dot(wk, z)])
    try:
        sol = np.linalg.solve(A, rhs)
    except np.linalg.LinAlgError as exc:
        raise ValueError("fit_free_circle: the modes are collinear; no circle fits") from exc
    ac, bc = 0.5 * sol[0], 0.5 * sol[1]
    r2 = sol[2] + ac * ac + bc * bc
    a0, b0 = x0 + L * ac, y0 + L * bc
    r0 = L * math.sqrt(max(r2, 0.0))
    g0 = math.hypot(a0, b0) - r0
    sx2, sy2 = sx * sx, sy * sy
    iso = bool(np.all(sx == sy))
    cache: dict = {}

    def resid(ca: float, cb: float, g: float) -> np.ndarray:
        du, dv = x - ca, y - cb
        D = np.hypot(du, dv)
        rr = math.hypot(ca, cb) - g
        if iso:
            sd = sx
        else:
            sd = np.sqrt(du * du * sx2 + dv * dv * sy2) / D
        r = (D - rr) / sd
        cache.update(k=(ca, cb, g), du=du, dv=dv, D=D, sd=sd, r=r)
        return r

    def fcn(p):
        return resid(p["a"].value, p["b"].value, p["g"].value)

    def jac(p):
        k = (p["a"].value, p["b"].value, p["g"].value)
        if cache.get("k") != k:
            resid(*k)
        du, dv, D, sd, r = (cache[n] for n in ("du", "dv", "D", "sd", "r"))
        c = math.hypot(k[0], k[1])
        ja = (-du / D - k[0] / c) / sd
        jb = (-dv / D - k[1] / c) / sd
        if not iso:
            N = (sd * D) ** 2
            D4 = D ** 4
            ja = ja - r * (du * (N - sx2 * D * D) / (D4 * sd * sd))
            jb = jb - r * (dv * (N - sy2 * D * D) / (D4 * sd * sd))
        return np.vstack([ja, jb, 1.0 / sd])

    params = lmfit.Parameters()
    params.add("a", value=a0)
    params.add("b", value=b0)
    params.add("g", value=g0)
    params.add("r", expr="sqrt(a**2 + b**2) - g")
    _, res = _minimize(fcn, jac, params, scale_covar=not m.weighted)
    S = _birge(float(res.redchi)) if m.weighted else 1.0
    err = _cov_err(res, ["a", "b", "g", "r"], S)
    ca, cb, g = (float(res.params[n].value) for n in ("a", "b", "g"))
    rr = float(res.params["r"].value)
    floor = EXACT_RTOL * abs(rr)
    details = {**m.sigma_info(), **_fit_stats(res)}
    details["xi_from_radius"] = 1.0 / rr if rr > 0 else float("nan")
    corr = res.params["a"].correl or {}
    details["correl_a_b"] = float(corr["b"]) if "b" in corr else None
    if m.weighted:
        details["birge_factor"] = S
        details["p_value"] = float(stats.chi2.sf(res.chisqr, res.nfree))
    return FreeCircleFit(
        centre_re=ca, centre_re_err=err["a"], centre_im=cb, centre_im_err=err["b"],
        radius=rr, radius_err=err["r"], origin_offset=g, origin_offset_err=err["g"],
        centre_offaxis_sigma=_significance(ca, err["a"], floor),
        origin_offset_sigma=_significance(g, err["g"], floor),
        n_modes=m.n, weighted=m.weighted, details=details,
        fit_report=lmfit.fit_report(res), result=res)


def xi_trend(omega: np.ndarray, sigma_re=None, sigma_im=None, *,
             xi: float | None = None) -> TrendFit:
    """Weighted linear fit of ξ_n = −2 Im ω_n/|ω_n|² against |ω_n| (lmfit).

    Under proportional damping ξ_n is the same for every mode (slope 0).

    Parameters
    ----------
    omega : array_like of complex
        Underdamped modes in rad/s, e^{-iωt}, 4th quadrant.
    sigma_re, sigma_im : array_like of float or float, optional
        1σ of Re ω and Im ω in rad/s; None/NaN = not given (scatter-scaled errors).
    xi : float, optional
        ξ in s at which the per-mode σ(ξ_n) are propagated (default: the
        closed-form weighted estimate).

    Returns
    -------
    TrendFit
        Slope (s²) and intercept (s) with 1σ, and |slope|/σ_slope.

    Raises
    ------
    ValueError
        Fewer than 3 modes, all |ω| equal, or bad ω / σ.
    """
    m = _prepare(omega, sigma_re, sigma_im, need=MIN_MODES["trend"], what="xi_trend")
    k = _wls_start(m) if xi is None else float(xi)
    xi_n = m.xi_n
    absw = np.sqrt(m.a)
    w = m.a * m.a / m.var_e(k)              # 1/σ(ξ_n)² at the common ξ
    sw = float(w.sum())
    ref = float(np.dot(w, absw) / sw)
    t = absw - ref
    stt = float(np.dot(w, t * t))
    if not stt > 0:
        raise ValueError("xi_trend: all modes have the same |ω|; no slope can be fitted")
    c0 = float(np.dot(w, xi_n) / sw)
    c1 = float(np.dot(w, t * xi_n) / stt)
    sq = np.sqrt(w)
    jac_m = np.vstack([-sq, -sq * t])

    def fcn(p):
        return sq * (xi_n - p["intercept"].value - p["slope"].value * t)

    params = lmfit.Parameters()
    params.add("intercept", value=c0)
    params.add("slope", value=c1)
    _, res = _minimize(fcn, lambda p: jac_m, params, scale_covar=not m.weighted)
    S = _birge(float(res.redchi)) if m.weighted else 1.0
    err = _cov_err(res, ["intercept", "slope"], S)
    c0, c1 = float(res.params["intercept"].value), float(res.params["slope"].value)
    span = float(absw.max() - absw.min())
    rel = c1 * span / c0 if c0 != 0 else float("nan")
    floor = EXACT_RTOL * abs(c0) / span
    details = {**m.sigma_info(), **_fit_stats(res), "xi_weights_at": k}
    if m.weighted:
        details["birge_factor"] = S
        details["p_value"] = float(stats.chi2.sf(res.chisqr, res.nfree))
    return TrendFit(slope=c1, slope_err=err["slope"], intercept=c0,
                    intercept_err=err["intercept"], omega_ref=ref, relative_change=rel,
                    significance=_significance(c1, err["slope"], floor), n_modes=m.n,
                    weighted=m.weighted, details=details, fit_report=lmfit.fit_report(res),
                    result=res)


def proportional_verdict(rayleigh: RayleighFit | None, free_circle: FreeCircleFit | None,
                         trend: TrendFit | None, *, nsigma: float = 3.0) -> Verdict:
    """Summarise the diagnostics as "consistent with proportional damping" yes/no.

    A test fails when its deviation exceeds ``nsigma`` standard errors: the
    Rayleigh α (≠ 0 means C = αM + βK with α ≠ 0), the free circle's centre off
    the imaginary axis, the origin off the free circle, a trend of ξ_n with |ω|.
    Deviations below a relative floor (exact data) count as zero; a clear
    deviation with zero uncertainty (exact data) fails.

    Parameters
    ----------
    rayleigh : RayleighFit or None
    free_circle : FreeCircleFit or None
    trend : TrendFit or None
        Diagnostics from :func:`fit_rayleigh`, :func:`fit_free_circle`,
        :func:`xi_trend`; None skips a test.
    nsigma : float
        Threshold in standard errors (default 3).

    Returns
    -------
    Verdict
        ``consistent`` and a ``reason`` quoting the numbers.
    """
    if not (nsigma > 0 and math.isfinite(nsigma)):
        raise ValueError(f"nsigma must be a finite number > 0, got {nsigma!r}")
    items: list[tuple[str, float, str]] = []

    def dev(s: float) -> str:
        return "with zero uncertainty (exact data)" if s == math.inf else f"by {s:.1f}σ"

    if rayleigh is not None:
        s = rayleigh.significance
        items.append(("rayleigh_alpha", s,
                      f"Rayleigh α = {rayleigh.alpha:.4g} ± {rayleigh.alpha_err:.2g} 1/s "
                      f"(β = {rayleigh.beta:.4g} s) differs from 0 {dev(s)}"))
    if free_circle is not None:
        fc = free_circle
        s = fc.centre_offaxis_sigma
        items.append(("circle_centre_offaxis", s,
                      f"free-circle centre Re c = {fc.centre_re:.4g} ± {fc.centre_re_err:.2g} "
                      f"rad/s is off the imaginary axis {dev(s)}"))
        s = fc.origin_offset_sigma
        items.append(("circle_origin_offset", s,
                      f"the origin is off the free circle by |c| − r = {fc.origin_offset:.4g} "
                      f"± {fc.origin_offset_err:.2g} rad/s, {dev(s)}"))
    if trend is not None:
        s = trend.significance
        items.append(("xi_trend", s,
                      f"ξ_n changes with |ω| (slope {trend.slope:.4g} ± {trend.slope_err:.2g} "
                      f"s², {100 * trend.relative_change:.3g} % across the modes) {dev(s)}"))
    if not items:
        return Verdict(True, "no diagnostic given: nothing tested", nsigma, {})
    tests = {k: s for k, s, _ in items}
    fails = [txt for _, s, txt in items if not s <= nsigma]   # NaN fails too
    scaled = any(f is not None and not f.weighted for f in (rayleigh, free_circle, trend))
    note = " (errors scaled from the residual scatter: no σ given)" if scaled else ""
    if fails:
        reason = "; ".join(fails) + f" (threshold {nsigma:g}σ){note}"
        return Verdict(False, reason, nsigma, tests)
    names = {"rayleigh_alpha": "Rayleigh α", "circle_centre_offaxis": "centre off axis",
             "circle_origin_offset": "origin off circle", "xi_trend": "trend of ξ_n with |ω|"}
    parts = ", ".join(f"{names[k]} {s:.1f}σ" for k, s in tests.items())
    return Verdict(True, f"consistent with proportional damping at {nsigma:g}σ: {parts}{note}",
                   nsigma, tests)
