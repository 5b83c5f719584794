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

* ``wls`` — weighted least squares with lmfit (Parameter ``xi``, unbounded: ξ̂ ≥ 0
  holds by construction, as every Im ω ≤ 0).
  The weights w_n = 1/σ_e,n²(ξ) depend on ξ; they are iterated to
  self-consistency (Orear's effective-variance iteration: ξ ← −Σ w a b / Σ w a²
  with a = |ω|², b = 2 Im ω, w at the previous ξ, from the unweighted closed
  form), and lmfit then fits r_n = (ξ a_n + b_n)·√w_n with the weights frozen
  at the converged ξ — a model linear in ξ, started at its solution, with an
  exact Jacobian, on its sufficient statistics (see "Linear fits" below). σ
  given: lmfit's covariance is not scaled (``scale_covar=False``) and the
  stated σ are trusted unless reduced χ² > 1, in which case every error is
  multiplied by the Birge ratio S = √(χ²/ν) (as the Particle Data Group
  does): σ that underestimate the scatter do not give over-confident
  intervals, and correct σ keep ≈ nominal coverage (slightly above, by the
  chance of χ²/ν > 1). No σ: lmfit's
  ``scale_covar=True``. Intervals: the model being linear in ξ, its profile
  likelihood is exactly quadratic, so the profile interval is ξ ± q·stderr with
  q = z (given σ; Δχ² = (S z)²) or q = t_ν (scatter-scaled σ; this is lmfit's
  F-test ``conf_interval``, which itself refuses one-parameter models) — no
  numerical profile is needed; on a zero-residual problem (exact data, no σ)
  the interval collapses to ξ ± t·stderr ≈ ξ. ``details["ci_method"]`` says so.
* ``robust`` — a skipped weighted mean (Hampel's X84 rule): start from the
  weighted median of ξ_n (weights 1/σ(ξ_n)) and the robust scale
  s = 1.4826·median|u_n| of the normalised residuals u_n = (ξ_n − ξ)/σ(ξ_n)
  (both from an evenly strided subset of ≤ ~2·10⁴ modes when there are more:
  they are only a start); modes with |u_n| > ``cut``·s (default 3.5) are
  rejected and ξ is the effective-variance weighted mean of the rest (two
  passes). It has the 50 % breakdown of the median, but gross outliers get zero
  influence (no O(contamination·σ) bias, unlike a Huber or median estimate), and
  on clean Gaussian data it is the WLS estimate. Errors as for ``wls``, from the
  inliers' χ² (corrected for the truncation at ±cut·s), Birge-scaled for given σ.
* ``bootstrap`` — seeded resampling of modes with replacement (modes first put
  in a canonical order, so permuting the input changes nothing); the statistic
  is the closed-form effective-variance weighted mean (``statistic="wls"``,
  weights frozen at the full-sample estimate) or the median of ξ_n; percentile
  intervals (Φ(±1) = 15.87/84.13 % and 2.5/97.5 %), stderr = std of the
  replicates. Small n: replicates vectorised in blocks; large n: one
  replicate at a time (memory O(n)); the weighted sums of a replicate come from one
  gather of the complex Σ W ξ_n + i Σ W (no counts, no BLAS).

:func:`recommend` picks one of them (rule in its docstring).

Diagnostics: :func:`fit_rayleigh` (lmfit, α and β; effective-variance weights
iterated to self-consistency in β and frozen, so the fit is linear),
:func:`fit_free_circle` (lmfit; parameters the centre a + ib and the origin's
offset g = |c| − r, radius r = |c| − g derived; residual the geometric distance
over its propagated σ, analytic Jacobian; start from an algebraic Kåsa fit; on
more than 4·10⁴ modes it is polished by Gauss-Newton on a strided subset and then
on all modes to its optimum θ₀, and lmfit fits the R factor of the Jacobian at θ₀
— χ²(θ) = |r₀ + J(θ − θ₀)|², exact for the final step's statistics — with the χ²
statistics of all modes; on fewer modes lmfit iterates on every mode),
:func:`xi_trend` (lmfit, weighted linear fit of ξ_n against |ω|), summarised by
:func:`proportional_verdict`.

Linear fits (wls, Rayleigh, trend) on sufficient statistics. With residuals
r(θ) = y + Jθ (n modes, p ≤ 2 parameters) and G = JᵀJ = LLᵀ, g = Jᵀy, θ̂ = −G⁻¹g,
χ²(θ) equals for every θ the χ² of the p + 1 numbers (Lᵀθ + L⁻¹g, √χ²(θ̂)) — the
R factor of the thin QR decomposition of [J | y]. lmfit fits those (exact
Jacobian L): the same parameters, covariance (JᵀJ)⁻¹ and correlations as a fit of
all n rows, at a cost independent of n once the sums are formed (χ²(θ̂) itself is
summed over the modes, not taken from G, which would cancel). The result's
``ndata``, ``nfree``, ``redchi``, ``aic`` and ``bic`` are then set to the values of
the n modes (lmfit's formulas), with ``scale_covar`` the covariance is scaled by
that reduced χ², and ``result.residual`` holds the p + 1 reduced residuals; the
fit report is lmfit's. A test checks all of it against a plain lmfit fit of
every mode (1e-10). lmfit sets a parameter below 1e-15 in magnitude to 0 and
stays there (ξ < 1e-15 s, i.e. |ω| beyond ~1e14 rad/s); where its result misses
the exact θ̂, θ̂ and G⁻¹ are used instead (``result.message`` says so), so the
linear fits are right at any frequency scale. Sums over 10⁶ modes use
``np.einsum`` (single-threaded):
``np.dot`` goes to a threaded BLAS whose spinning threads cost more CPU than the
sum itself on a shared machine. With exact
(noise-free) data the errors are ~0; a deviation below a relative floor
(``EXACT_RTOL`` of the data's scale) is then treated as zero rather than
divided by a rounding-level error.

Every fit takes ``(omega, sigma_re, sigma_im)`` or a :class:`CircleData` built
once with :meth:`CircleData.from_arrays` (validation and the terms shared by
all fits are then computed once; the self-consistent ξ is cached on it).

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
from scipy import linalg, special, stats
from tqdm.auto import tqdm

from invert.common.jsonio import jsonable

__all__ = [
    "CircleData",
    "ESTIMATORS",
    "EXACT_RTOL",
    "FreeCircleFit",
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
#: Relative floor below which a deviation (α, centre offset, trend) counts as zero.
EXACT_RTOL = 1e-9
#: Default rejection threshold of the robust estimator, in robust standard deviations.
ROBUST_CUT = 3.5
#: How the linear fits (wls, Rayleigh, trend) hand their data to lmfit (in ``details``).
_REDUCED_NOTE = ("sufficient statistics: lmfit fits the R factor of the weighted design "
                 "matrix (same parameters and covariance as the full fit); chisqr, ndata, "
                 "nfree, redchi, aic, bic are those of all modes")
_REDUCED_NOTE_CIRCLE = ("linearised at the Gauss-Newton optimum of all modes: lmfit fits the "
                        "R factor of the weighted Jacobian there (same parameters and "
                        "covariance as the full fit); chisqr, ndata, nfree, redchi, aic, bic "
                        "are those of all modes")
#: Above n·n_boot of this size the bootstrap draws one replicate at a time (memory O(n)).
_BOOT_BLOCK = 2_000_000


# --------------------------------------------------------------------------- results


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
        return jsonable(out)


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
        return jsonable(out)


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
        return jsonable(out)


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
        return jsonable(out)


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
    tested : bool
        False when no diagnostic could run: ``consistent`` is then True by default
        (nothing speaks against proportional damping), not a finding, and ``reason``
        says why nothing was tested.
    """

    consistent: bool
    reason: str
    nsigma: float = 3.0
    tests: dict = field(default_factory=dict)
    tested: bool = True

    def to_dict(self) -> dict:
        """JSON-ready dict ``{"consistent", "reason", "tested", "nsigma", "tests"}``.

        Returns
        -------
        dict
        """
        return jsonable({"consistent": self.consistent, "reason": self.reason,
                      "tested": self.tested, "nsigma": self.nsigma, "tests": self.tests})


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


# --------------------------------------------------------------------------- helpers


def _q(weighted: bool, nu: int, p: float) -> float:
    """Two-sided quantile: normal for trusted σ, Student t(ν) for scatter-scaled σ."""
    q = 0.5 + 0.5 * p
    return float(stats.norm.ppf(q)) if weighted else float(stats.t.ppf(q, max(nu, 1)))


def _at(v, sub: slice):
    """``v[sub]`` for an array, ``v`` for a scalar."""
    return v[sub] if np.ndim(v) else v


def _stride(n: int, max_n: int = 20000) -> slice:
    """An evenly strided subset of at most ~``max_n`` of n modes (for starting values)."""
    return slice(None) if n <= 2 * max_n else slice(None, None, n // max_n)


def _birge(redchi: float) -> float:
    return math.sqrt(max(1.0, redchi)) if math.isfinite(redchi) else 1.0


def _dot(u: np.ndarray, v: np.ndarray) -> float:
    """Σ u v of two float vectors, single-threaded (``np.einsum``).

    ``np.dot`` goes to a threaded BLAS, whose threads spin for the CPU on a shared
    machine: for a dot product of 10⁶ numbers einsum is several times cheaper.
    """
    return float(np.einsum("i,i->", u, v))


def _orear_iterate(a, b, var_e, k: float, tol: float, maxiter: int):
    """Fixed-point iteration ξ ← −Σ w a b / Σ w a², w = 1/var_e(ξ); (ξ, w, converged)."""
    w = wa = None
    sums = (float("nan"), float("nan"))
    for _ in range(maxiter):
        w = var_e(k)
        np.divide(1.0, w, out=w)
        wa = np.multiply(w, a, out=wa)
        sums = (_dot(wa, a), _dot(wa, b))             # Σ w a², Σ w a b
        k_new = -sums[1] / sums[0]
        step, k = abs(k_new - k), k_new
        if step <= tol * abs(k) or k == 0.0:
            return k, w, True, sums
    return k, w, False, sums


def _orear(d: CircleData, tol: float = 1e-13, maxiter: int = 50) -> tuple[float, np.ndarray]:
    """Self-consistent effective-variance weighted estimate of ξ and its weights 1/σ_e².

    Iterates ξ ← −Σ w a b / Σ w a², w = 1/σ_e²(ξ) from the unweighted closed form
    (Orear 1982); cached on ``d``. On many modes the iteration first runs on an
    evenly strided subset, whose fixed point is a close start for the full one
    (the fixed point, hence the result, does not depend on the start).
    """
    if "orear" in d._cache:
        return d._cache["orear"]
    a, b = d.a, d.b
    sub = _stride(d.n)
    if sub != slice(None):
        a_s, b_s = a[sub], b[sub]
        P, Q, R = d.P[sub], _at(d.Q, sub), _at(d.R, sub)
        k0 = -_dot(a_s, b_s) / _dot(a_s, a_s)
        k = _orear_iterate(a_s, b_s, lambda k: (k * P + Q) * k + R, k0, 1e-9, maxiter)[0]
    else:
        k = -_dot(a, b) / _dot(a, a)
    k, w, converged, sums = _orear_iterate(a, b, d.var_e, k, tol, maxiter)
    d._cache["orear"] = (k, w)
    d._cache["orear_converged"] = converged
    d._cache["orear_sums"] = sums        # Σ w a², Σ w a b with the returned weights
    return k, w


def _stat(result, name: str) -> float:
    v = getattr(result, name, None)
    return float(v) if v is not None else float("nan")


def _fit_stats(result) -> dict:
    return {"chisqr": _stat(result, "chisqr"), "redchi": _stat(result, "redchi"),
            "aic": _stat(result, "aic"), "bic": _stat(result, "bic"),
            "nfree": int(result.nfree), "nfev": int(result.nfev),
            "success": bool(result.success), "message": str(result.message)}


def _minimize(fcn, jac, params: lmfit.Parameters, scale_covar: bool):
    mini = lmfit.Minimizer(fcn, params, scale_covar=scale_covar, nan_policy="propagate")
    return mini.minimize(method="leastsq", Dfun=jac, col_deriv=1)


def _normal_solution(G: np.ndarray, g: np.ndarray, what: str) -> tuple[np.ndarray, np.ndarray]:
    """θ̂ = −G⁻¹ g of a linear least-squares problem and the Cholesky factor L of G = L Lᵀ."""
    try:
        L = np.linalg.cholesky(G)
    except np.linalg.LinAlgError:
        raise ValueError(f"{what}: the design matrix is singular") from None
    theta = -linalg.cho_solve((L, True), g)
    return theta, L


def _fit_reduced(params: lmfit.Parameters, names: list[str], L: np.ndarray, g: np.ndarray,
                 theta: np.ndarray, chi2_min: float, n: int, scale_covar: bool,
                 origin: np.ndarray | None = None):
    """lmfit fit of a linear model on its sufficient statistics, with full-data statistics.

    The full problem has residuals r(θ) = y + J θ (n rows, p parameters ``names``);
    with G = JᵀJ = L Lᵀ, g = Jᵀy and θ̂ = −G⁻¹g its χ²(θ) = |r(θ)|² equals, for every θ,
    that of the p + 1 residuals ρ(θ) = (Lᵀθ + L⁻¹g, √χ²(θ̂)) — the rows of the R factor
    of the thin QR decomposition of [J | y]. lmfit (Levenberg-Marquardt, exact
    Jacobian) minimises ρ: the same parameters and the same covariance (JᵀJ)⁻¹ as a
    fit of the n rows, at a cost independent of n. ``chi2_min`` = χ²(θ̂) is summed
    over the data by the caller (not from G, which would cancel). The result's
    ``ndata``, ``nfree``, ``redchi``, ``aic`` and ``bic`` are then set to the values
    of the n rows, and with ``scale_covar`` the covariance is scaled by that reduced
    χ², as lmfit does; ``result.residual`` holds the p + 1 reduced residuals.

    With ``origin`` θ₀ the model is r(θ) = y + J (θ − θ₀) and ``g`` = Jᵀy (a
    nonlinear problem linearised at θ₀: no cancellation of Jθ₀ against y) and
    ``theta`` is the minimiser's offset θ̂ − θ₀.
    """
    p = len(names)
    th0 = np.zeros(p) if origin is None else np.asarray(origin, dtype=float)
    h = linalg.solve_triangular(L, g, lower=True)
    LT = np.ascontiguousarray(L.T)
    c = math.sqrt(max(chi2_min, 0.0))
    jac_m = np.zeros((p, p + 1))
    jac_m[:, :p] = L                       # ∂ρ_i/∂θ_j = L[j, i]  (col_deriv layout)

    def fcn(pp):
        th = np.array([pp[nm].value for nm in names]) - th0
        return np.append(LT @ th + h, c)

    # start a small fraction of a standard error off θ̂: exactly at θ̂ the gradient
    # vanishes and MINPACK stops before its first step ("variable did not affect
    # the fit"); the first Gauss-Newton step of a linear problem lands on θ̂
    err = np.sqrt(np.diag(linalg.cho_solve((L, True), np.eye(p))))
    for j, nm in enumerate(names):
        par = params[nm]
        v = float(theta[j] + 1e-3 * err[j] if origin is None
                  else th0[j] + (float(theta[j]) + 1e-3 * err[j]))
        par.value = min(max(v, par.min), par.max)
    mini = lmfit.Minimizer(fcn, params, scale_covar=False, nan_policy="propagate")
    res = mini.minimize(method="leastsq", Dfun=lambda pp: jac_m, col_deriv=1)
    exact = th0 + np.asarray(theta, dtype=float)
    got = np.array([float(res.params[nm].value) for nm in names])
    if list(res.var_names) == list(names) and not np.all(
            np.abs(got - exact) <= np.maximum(1e-9 * np.abs(exact), 1e-3 * err)):
        # lmfit sets a parameter below 1e-15 in magnitude to 0 and then cannot leave it
        # (e.g. ξ < 1e-15 s once |ω| > ~1e14 rad/s): the fit misses the exact minimiser
        # θ̂ of this linear problem, which is used, with its covariance G⁻¹
        for j, nm in enumerate(names):
            res.params[nm].value = float(exact[j])
        res.params.update_constraints()
        res.residual = fcn(res.params)
        res.covar = linalg.cho_solve((L, True), np.eye(p))
        mini._calculate_uncertainties_correlations()    # scale_covar is False here
        res.success = True
        res.message = ("closed-form minimiser used: lmfit missed it (a parameter below "
                       "its 1e-15 cutoff)")
    chisqr = float(np.sum(res.residual * res.residual))
    res.ndata = int(n)
    res.nfree = int(n - res.nvarys)
    res.redchi = chisqr / max(1, res.nfree)
    res.chisqr = max(chisqr, 1e-250 * n)
    neg2 = n * math.log(res.chisqr / n)
    res.aic = neg2 + 2 * res.nvarys
    res.bic = neg2 + math.log(n) * res.nvarys
    res.reduced_to_sufficient_statistics = True
    if scale_covar and res.errorbars and res.covar is not None:
        mini.scale_covar = True
        mini._calculate_uncertainties_correlations()   # lmfit's own scaling, full redchi
    return res


def _significance(value: float, err: float, floor: float) -> float:
    if not math.isfinite(value):
        return float("nan")
    if abs(value) <= floor:
        return 0.0
    if not (err > 0) or not math.isfinite(err):
        return float("inf")
    return abs(value) / err


def _errors(result, names: list[str], scale: float) -> dict[str, float]:
    """1σ of each parameter from lmfit (times ``scale``), NaN where lmfit has none."""
    out = {}
    for nm in names:
        se = result.params[nm].stderr
        out[nm] = float(se) * scale if se is not None and np.isfinite(se) else float("nan")
    return out


def _interval(value: float, se: float, q: float) -> tuple[float, float]:
    return (float(value - q * se), float(value + q * se))


def _clip_at_zero(ci68, ci95, details: dict):
    """ξ ≥ 0: clip interval ends below 0 (noted in ``details``)."""
    if ci95[0] < 0 or ci68[0] < 0:
        details["clipped_at_zero"] = True
        return (max(ci68[0], 0.0), ci68[1]), (max(ci95[0], 0.0), ci95[1])
    return ci68, ci95


# --------------------------------------------------------------------------- ξ: WLS


def fit_xi_wls(omega, sigma_re=None, sigma_im=None) -> XiEstimate:
    """ξ by weighted least squares on the circle residual of Eq. 11 (lmfit).

    Fits e_n(ξ) = ξ|ω_n|² + 2 Im ω_n over its effective standard deviation
    σ_e,n, with the weights iterated to self-consistency (module docstring).

    Parameters
    ----------
    omega : array_like of complex, or CircleData
        Underdamped modes in rad/s, e^{-iωt}, folded to the 4th quadrant (Im ω ≤ 0).
    sigma_re, sigma_im : array_like of float or float, optional
        1σ of Re ω and Im ω in rad/s; None/NaN = not given (then an unweighted,
        geometric fit with errors scaled from the scatter).

    Returns
    -------
    XiEstimate
        ``estimator="wls"``; value, stderr and intervals in s; ``details`` holds
        lmfit's chisqr, redchi, aic, bic, the χ² p-value and Birge factor (σ
        given), ``ci_method``; ``fit_report`` and ``result`` hold lmfit's.

    Raises
    ------
    ValueError
        Fewer than 2 modes, or bad ω / σ (the message names the index).
    """
    d = _data(omega, sigma_re, sigma_im, need=MIN_MODES["xi"], what="fit_xi_wls")
    k, w = _orear(d)
    saa, sab = d._cache["orear_sums"]
    if not saa > 0:
        raise ValueError("fit_xi_wls: all weights are zero")
    e = np.multiply(d.a, k)                 # residual ξ a + b at the closed form ξ̂ = k
    e += d.b
    e *= e
    chi2_min = _dot(w, e)
    del e
    L = np.array([[math.sqrt(saa)]])
    params = lmfit.Parameters()
    # no bound min=0: k >= 0 by construction (a > 0, b <= 0, w > 0), and lmfit's bound
    # transform x = sqrt(u^2 + 1) - 1 keeps only ~1e-16/x of the digits of a small ξ (s)
    params.add("xi", value=k)
    res = _fit_reduced(params, ["xi"], L, np.array([sab]), np.array([k]), chi2_min, d.n,
                       scale_covar=not d.weighted)
    xi = float(res.params["xi"].value)
    nu = d.n - 1
    chi2, redchi = float(res.chisqr), float(res.redchi)
    details = {**d.sigma_info(), **_fit_stats(res),
               "residual": "(xi |w|^2 + 2 Im w) / sigma_e, weights iterated to "
                           "self-consistency (effective variance)",
               "fit_on": _REDUCED_NOTE,
               "weights_converged": bool(d._cache.get("orear_converged", True))}
    se = res.params["xi"].stderr
    if se is None or not np.isfinite(se):
        # e.g. at the bound ξ = 0, where lmfit's bound transformation has zero slope
        se = 1.0 / math.sqrt(saa)
        if not d.weighted:
            se *= math.sqrt(redchi)
        details["stderr_method"] = "analytic (lmfit gave no stderr)"
    else:
        details["stderr_method"] = "lmfit covariance"
    S = _birge(redchi) if d.weighted else 1.0
    se = float(se) * S
    if d.weighted:
        details["p_value"] = float(stats.chi2.sf(chi2, nu))
        details["birge_factor"] = S
        details["scale_covar"] = "no: sigma trusted, errors x sqrt(redchi) when redchi > 1"
        details["ci_method"] = ("profile of the linear lmfit model = xi +- z*stderr "
                                "(delta chi2 = (S z)^2)")
    else:
        details["scale_covar"] = "yes: errors scaled from the residual scatter"
        details["ci_method"] = ("profile of the linear lmfit model = xi +- t_nu*stderr "
                                "(lmfit's F-test)")
    ci68 = _interval(xi, se, _q(d.weighted, nu, P68))
    ci95 = _interval(xi, se, _q(d.weighted, nu, P95))
    ci68, ci95 = _clip_at_zero(ci68, ci95, details)
    return XiEstimate(value=xi, stderr=se, ci68=ci68, ci95=ci95, estimator="wls",
                      n_modes=d.n, details=details, fit_report=lmfit.fit_report(res),
                      result=res)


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


def fit_xi_robust(omega, sigma_re=None, sigma_im=None, *, cut: float = ROBUST_CUT) -> XiEstimate:
    """ξ robust to gross outliers: skipped weighted mean of ξ_n (Hampel's X84 rule).

    Start from the weighted median of ξ_n (weights 1/σ(ξ_n)), reject modes
    farther than ``cut`` robust standard deviations (1.4826·MAD of the
    normalised residuals (ξ_n − ξ)/σ(ξ_n), σ propagated at the current ξ), and
    take the effective-variance weighted mean of the rest; a second pass
    repeats this about that mean. Keeps its value with up to ~50 %
    gross outliers (by weight); equals the WLS estimate on clean data.

    Parameters
    ----------
    omega : array_like of complex, or CircleData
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
        Gaussian noise alone would give; ``inliers`` flags the kept modes.

    Raises
    ------
    ValueError
        Fewer than 2 modes (before or after rejection), ``cut`` ≤ 0, bad ω / σ.
    """
    if not (cut > 0 and math.isfinite(cut)):
        raise ValueError(f"cut must be a finite number > 0, got {cut!r}")
    d = _data(omega, sigma_re, sigma_im, need=MIN_MODES["xi"], what="fit_xi_robust")
    xi_n, a = d.xi_n, d.a
    # start: weighted median (weights 1/σ(ξ_n) at each ξ_n) and MAD scale, on an evenly
    # strided subset of at most ~2·10⁴ modes when there are many (a start only)
    sub = _stride(d.n)
    xs, as_ = xi_n[sub], a[sub]
    P, Q, R = d.P[sub], _at(d.Q, sub), _at(d.R, sub)

    def mad_scale(k: float) -> float:
        return 1.4826 * float(np.median(np.abs(xs - k) * as_ / np.sqrt((k * P + Q) * k + R)))

    with np.errstate(divide="ignore"):
        w0 = as_ / np.sqrt((xs * P + Q) * xs + R)
    w0[~np.isfinite(w0)] = 0.0
    centre = _weighted_median(xs, w0 if (w0 > 0).any() else np.ones_like(w0))
    scale = mad_scale(centre)
    tol = 1e-12 * max(abs(centre), np.finfo(float).tiny)
    a2 = np.multiply(a, a)                          # |ω|⁴, both passes
    wi = None
    for _ in range(2):
        wi = np.multiply(d.P, centre, out=wi)       # σ_e² at the current ξ, then ...
        wi += d.Q
        wi *= centre
        wi += d.R
        np.divide(a2, wi, out=wi)                   # ... 1/σ(ξ_n)² = |ω|⁴/σ_e²
        d2 = np.subtract(xi_n, centre)
        d2 *= d2
        inl = d2 <= tol * tol                       # equal to ξ within rounding, or ...
        # ... |ξ_n − ξ|/σ(ξ_n) ≤ cut·s, squared (no square root)
        d2 *= wi
        inl |= d2 <= (cut * scale) ** 2
        del d2
        if np.count_nonzero(inl) < 2:
            raise ValueError("fit_xi_robust: fewer than 2 modes left after outlier rejection")
        np.copyto(wi, 0.0, where=~inl)
        sw = float(wi.sum())
        xi = _dot(wi, xi_n) / sw
        centre = xi
        if _ == 0:                                  # robust scale about the new centre
            scale = mad_scale(centre)
    del a2
    n_in = int(np.count_nonzero(inl))
    nu = n_in - 1
    e2 = np.subtract(xi_n, xi)
    e2 *= e2
    chi2 = _dot(wi, e2)
    del e2
    # variance of a standard normal truncated at ±cut: the inliers' scatter is that much smaller
    kappa = 1.0 - 2.0 * cut * stats.norm.pdf(cut) / (2.0 * stats.norm.cdf(cut) - 1.0)
    redchi = chi2 / (nu * kappa)
    S = _birge(redchi) if d.weighted else math.sqrt(redchi)
    se = S / math.sqrt(sw)
    details = {**d.sigma_info(), "n_rejected": d.n - n_in,
               "rejected_fraction": (d.n - n_in) / d.n,
               "expected_rejections_gaussian": d.n * 2.0 * float(stats.norm.sf(cut)),
               "robust_scale": scale, "cut": cut, "chisqr_inliers": chi2,
               "redchi_inliers": redchi,
               "method": "skipped weighted mean (X84): weighted-median start, modes beyond "
                         "cut x 1.4826 MAD rejected, effective-variance weighted mean of the rest",
               "ci_method": "xi +- z*stderr" if d.weighted else "xi +- t_nu*stderr"}
    if d.weighted:
        details["birge_factor"] = S
    ci68 = _interval(xi, se, _q(d.weighted, nu, P68))
    ci95 = _interval(xi, se, _q(d.weighted, nu, P95))
    ci68, ci95 = _clip_at_zero(ci68, ci95, details)
    return XiEstimate(value=xi, stderr=float(se), ci68=ci68, ci95=ci95, estimator="robust",
                      n_modes=d.n, details=details, inliers=inl)


# --------------------------------------------------------------------------- ξ: bootstrap


def fit_xi_bootstrap(omega, sigma_re=None, sigma_im=None, *, n_boot: int = 1000,
                     seed: int | np.random.Generator | None = 0, progress: bool = False,
                     statistic: str = "wls") -> XiEstimate:
    """ξ with a seeded bootstrap over modes (resampling with replacement).

    Parameters
    ----------
    omega : array_like of complex, or CircleData
        Underdamped modes in rad/s, e^{-iωt}, 4th quadrant.
    sigma_re, sigma_im : array_like of float or float, optional
        1σ of Re ω and Im ω in rad/s (weights of the ``wls`` statistic); None/NaN
        = not given (equal isotropic errors).
    n_boot : int
        Number of bootstrap replicates (≥ 10).
    seed : int, numpy Generator or None
        Seed of ``numpy.random.default_rng`` (same seed, same result).
    progress : bool
        Show a tqdm progress bar.
    statistic : {"wls", "median"}
        The statistic recomputed on every resample (modes are first put in a
        canonical order, so permuting the input changes nothing).
        ``wls``: the effective-variance weighted mean Σ W ξ_n / Σ W, W = |ω|⁴/σ_e²
        frozen at the full-sample estimate (the closed form of :func:`fit_xi_wls`);
        ``median``: the median of ξ_n.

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
    if isinstance(n_boot, bool) or not isinstance(n_boot, (int, np.integer)) or n_boot < 10:
        raise ValueError(f"n_boot must be an integer >= 10, got {n_boot!r}")
    n_boot = int(n_boot)
    d = _data(omega, sigma_re, sigma_im, need=MIN_MODES["xi"], what="fit_xi_bootstrap")
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    n = d.n
    xi_n = d.xi_n
    _, w = _orear(d)
    W = w * d.a * d.a
    # canonical order (by ξ_n, then weight): the replicates do not depend on the input order
    order = np.lexsort((W, xi_n))
    xi_n, W = xi_n[order], W[order]
    if statistic == "wls":
        WX = W * xi_n
        value = float(WX.sum() / W.sum())
        # both sums of a replicate from one gather: Σ Z[idx] = Σ W ξ_n + i Σ W
        Z = WX + 1j * W
    else:
        value = float(np.median(xi_n))
    reps = np.empty(n_boot)
    bar = tqdm(leave=False, total=n_boot, desc="bootstrap xi", unit="rep", disable=not progress)
    try:
        if n * n_boot <= _BOOT_BLOCK or n <= 4096:
            block = max(1, min(n_boot, _BOOT_BLOCK // n))
            for start in range(0, n_boot, block):
                stop = min(n_boot, start + block)
                idx = rng.integers(0, n, size=(stop - start, n))
                if statistic == "wls":
                    zs = Z[idx].sum(axis=1)
                    reps[start:stop] = zs.real / zs.imag
                else:
                    reps[start:stop] = np.median(xi_n[idx], axis=1)
                bar.update(stop - start)
        else:
            ranks = np.array([(n + 1) // 2, n // 2 + 1])   # 1-based ranks of the median
            itype = np.int32 if n < 2**31 else np.int64
            for i in range(n_boot):
                idx = rng.integers(0, n, size=n, dtype=itype)
                if statistic == "wls":                  # a gather: no counts, no BLAS
                    z = complex(Z[idx].sum())
                    reps[i] = z.real / z.imag
                else:                                   # xi_n is sorted
                    c = np.bincount(idx, minlength=n)
                    j = np.searchsorted(np.cumsum(c), ranks, side="left")
                    reps[i] = 0.5 * (xi_n[j[0]] + xi_n[j[1]])
                bar.update(1)
    finally:
        bar.close()
    p = [100.0 * (0.5 - P68 / 2), 100.0 * (0.5 + P68 / 2), 2.5, 97.5]
    lo68, hi68, lo95, hi95 = (float(v) for v in np.percentile(reps, p))
    se = float(np.std(reps, ddof=1))
    details = {**d.sigma_info(), "n_boot": n_boot,
               "seed": int(seed) if isinstance(seed, (int, np.integer)) else None,
               "statistic": statistic, "replicate_mean": float(reps.mean()),
               "bias": float(reps.mean()) - value,
               "ci_method": "bootstrap percentile (15.87/84.13, 2.5/97.5)"}
    return XiEstimate(value=value, stderr=se, ci68=(lo68, hi68), ci95=(lo95, hi95),
                      estimator="bootstrap", n_modes=n, details=details, replicates=reps)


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
       the WLS value by more than ``nsigma`` robust standard errors: outliers
       that matter;
    2. ``wls`` when σ were given and the WLS χ² is acceptable (p ≥ ``p_min``);
    3. σ given but χ² unacceptable without such outliers (σ too small, or scatter
       from B ≠ K): ``bootstrap`` if present (its spread is the actual scatter),
       else ``wls`` (whose errors are then Birge-scaled);
    4. no σ: ``wls`` (its errors are already scaled from the scatter).

    A name missing from ``estimates`` is skipped (falling back in the order
    wls, robust, bootstrap, then any).

    Parameters
    ----------
    estimates : mapping of str to XiEstimate
        Estimates by name (as returned by the functions of :data:`ESTIMATORS`).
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
        det = rob.details
        exp = float(det.get("expected_rejections_gaussian", 0.0))
        many = det.get("n_rejected", 0) > exp + 3.0 * math.sqrt(exp) + 1.0
        moved = wls is None or abs(wls.value - rob.value) > nsigma * rob.stderr
        if many and moved:
            return "robust"
    if wls is not None:
        if not wls.details.get("weighted", False) or wls.details.get("p_value", 1.0) >= p_min:
            return "wls"
        return "bootstrap" if "bootstrap" in estimates else "wls"
    for name in ("robust", "bootstrap"):
        if name in estimates:
            return name
    return next(iter(estimates))


# --------------------------------------------------------------------------- diagnostics


def _rayleigh_iterate(a, b, var_e, beta: float, w: np.ndarray, tol: float,
                      maxiter: int = 50):
    """Weights 1/σ_e²(β) iterated to self-consistency with the WLS β of α + β a + b = 0.

    Returns (α̂, β̂, w, sums, converged): α̂, β̂ the closed-form solution with the
    weights w, which are those at the previous β (within ``tol`` of β̂), and the
    sums (Σw, Σwa, Σwa², Σwb, Σwab) of that solution.
    """
    wa = None
    converged = False
    for it in range(maxiter):
        wa = np.multiply(w, a, out=wa)
        sw, sa, saa = float(w.sum()), _dot(w, a), _dot(wa, a)
        sb, sab = _dot(w, b), _dot(wa, b)
        det = sw * saa - sa * sa
        if not det > 1e-14 * sw * saa:
            raise ValueError("fit_rayleigh: all modes have the same |ω|; α and β are not "
                             "separable")
        alpha = (sa * sab - saa * sb) / det
        beta_new = (sa * sb - sw * sab) / det
        step, beta = abs(beta_new - beta), beta_new
        converged = step <= tol * abs(beta)
        if converged or it == maxiter - 1:       # w, sums and (α, β) stay consistent
            break
        w = var_e(beta)
        np.divide(1.0, w, out=w)
    return alpha, beta, w, (sw, sa, saa, sb, sab), converged


def fit_rayleigh(omega, sigma_re=None, sigma_im=None) -> RayleighFit:
    """Fit −2 Im ω = α + β|ω|² (Rayleigh damping C = αM + βK) with lmfit.

    Residual (α + β|ω_n|² + 2 Im ω_n)/σ_e,n(β), σ_e the effective standard
    deviation, the weights iterated to self-consistency in β and frozen in the
    (then linear) lmfit fit; α = 0, β = ξ is Eq. 11.

    Parameters
    ----------
    omega : array_like of complex, or CircleData
        Underdamped modes in rad/s, e^{-iωt}, 4th quadrant.
    sigma_re, sigma_im : array_like of float or float, optional
        1σ of Re ω and Im ω in rad/s; None/NaN = not given (scatter-scaled errors).

    Returns
    -------
    RayleighFit
        α (1/s) and β (s) with 1σ, and |α|/σ_α.

    Raises
    ------
    ValueError
        Fewer than 3 modes, all |ω| equal, or bad ω / σ.
    """
    d = _data(omega, sigma_re, sigma_im, need=MIN_MODES["rayleigh"], what="fit_rayleigh")
    a, b = d.a, d.b
    # start at the self-consistent ξ (α = 0) with its weights, already computed for
    # the WLS fit: the first closed-form (α, β) needs no new weights, and the weights
    # depend weakly on β, so one or two more passes converge (not modified in place)
    beta, w = _orear(d)
    alpha0, beta, w, sums, converged = _rayleigh_iterate(a, b, d.var_e, beta, w, 1e-12)
    sw, sa, saa, sb, sab = sums
    theta, L = _normal_solution(np.array([[sw, sa], [sa, saa]]), np.array([sb, sab]),
                                "fit_rayleigh")
    r = np.multiply(a, theta[1])           # residual α + β a + b at the closed form
    r += b
    r += theta[0]
    r *= r
    chi2_min = _dot(w, r)
    del r
    params = lmfit.Parameters()
    params.add("alpha", value=alpha0)
    params.add("beta", value=beta)
    res = _fit_reduced(params, ["alpha", "beta"], L, np.array([sb, sab]), theta, chi2_min, d.n,
                       scale_covar=not d.weighted)
    S = _birge(float(res.redchi)) if d.weighted else 1.0
    err = _errors(res, ["alpha", "beta"], S)
    al, be = float(res.params["alpha"].value), float(res.params["beta"].value)
    floor = EXACT_RTOL * float(np.abs(b).max())
    details = {**d.sigma_info(), **_fit_stats(res), "weights_converged": converged,
               "fit_on": _REDUCED_NOTE}
    corr = res.params["alpha"].correl or {}
    details["correl_alpha_beta"] = float(corr["beta"]) if "beta" in corr else None
    if d.weighted:
        details["birge_factor"] = S
        details["p_value"] = float(stats.chi2.sf(res.chisqr, res.nfree))
    return RayleighFit(alpha=al, alpha_err=err["alpha"], beta=be, beta_err=err["beta"],
                       significance=_significance(al, err["alpha"], floor), n_modes=d.n,
                       weighted=d.weighted, details=details, fit_report=lmfit.fit_report(res),
                       result=res)


def _kasa(x: np.ndarray, y: np.ndarray, wk: np.ndarray | None) -> tuple[float, float, float]:
    """Algebraic circle fit (a, b, r) minimising Σ wk [(x−a)² + (y−b)² − r²]² (centred data)."""
    n = x.size
    if wk is None:
        x0, y0 = float(x.mean()), float(y.mean())
    else:
        sw = float(wk.sum())
        x0, y0 = _dot(wk, x) / sw, _dot(wk, y) / sw
    X = np.empty((4, n))                   # rows u, v, 1, z = u² + v²
    u, v, one, z = X
    np.subtract(x, x0, out=u)
    np.subtract(y, y0, out=v)
    one.fill(1.0)
    np.multiply(u, u, out=z)
    z += v * v
    G = np.einsum("ij,kj->ik", X, X) if wk is None else np.einsum("ij,kj,j->ik", X, X, wk)
    M, h = G[:3, :3], G[:3, 3]
    if not G[0, 0] + G[1, 1] > 0:
        raise ValueError("fit_free_circle: all modes coincide")
    e = 1.0 / np.sqrt(np.diag(M))
    Me = M * e[:, None] * e[None, :]
    if not np.linalg.cond(Me) < 1e13:
        raise ValueError("fit_free_circle: the modes are (nearly) collinear; no circle fits")
    sol = e * np.linalg.solve(Me, e * h)
    ac, bc = 0.5 * sol[0], 0.5 * sol[1]
    r2 = sol[2] + ac * ac + bc * bc
    return x0 + ac, y0 + bc, math.sqrt(max(r2, 0.0))


def _circle_problem(x: np.ndarray, y: np.ndarray, sx: np.ndarray | None,
                    sy: np.ndarray | None, iso: bool):
    """lmfit residual and Jacobian of the geometric circle fit, parameters a, b, g.

    Residual (r − |ω − c|)/σ_d with r = |c| − g and σ_d² = ((x−a)²σx² + (y−b)²σy²)/D²
    (σ_d = σ when σx = σy; 1 when ``sx`` is None).
    """
    n = x.size
    inv_s = None if sx is None or not iso else 1.0 / sx
    sx2 = None if sx is None or iso else sx * sx
    sy2 = None if sy is None or iso else sy * sy
    du, dv, D, r = (np.empty(n) for _ in range(4))
    q = None if iso else np.empty(n)
    jac_m = np.empty((3, n))
    if iso:
        jac_m[2] = -1.0 if inv_s is None else -inv_s
    cache: dict = {}

    def resid(ca: float, cb: float, g: float) -> np.ndarray:
        if cache.get("k") == (ca, cb, g):           # lmfit and scipy ask twice at a point
            return r
        np.subtract(x, ca, out=du)
        np.subtract(y, cb, out=dv)
        np.multiply(du, du, out=D)                  # D = |ω − c| (np.hypot is 4x slower)
        np.multiply(dv, dv, out=r)
        np.add(D, r, out=D)
        np.sqrt(D, out=D)
        np.subtract(math.hypot(ca, cb) - g, D, out=r)   # r − D: sign chosen for the Jacobian
        sd = None
        if not iso:
            sd = np.sqrt(du * du * sx2 + dv * dv * sy2) / D
            np.divide(r, sd, out=r)
        elif inv_s is not None:
            np.multiply(r, inv_s, out=r)
        cache.update(k=(ca, cb, g), sd=sd, jk=None)
        return r

    def fcn(p):
        return resid(p["a"].value, p["b"].value, p["g"].value)

    def jac(p):
        return jac_t((p["a"].value, p["b"].value, p["g"].value))

    def jac_t(k: tuple[float, float, float]) -> np.ndarray:
        if cache.get("k") != k:
            resid(*k)
        elif cache.get("jk") == k:                  # scipy checks Dfun at the start point
            return jac_m
        cache["jk"] = k
        c = math.hypot(k[0], k[1])
        ja, jb, jg = jac_m
        sd = cache["sd"]
        # ∂(r − D)/∂a = a/|c| + (x − a)/D, and likewise for b; ∂/∂g = −1
        if iso:                                     # (du/D + a/|c|)/σ: in place, 3 passes
            for out, dd, kk in ((ja, du, k[0] / c), (jb, dv, k[1] / c)):
                np.divide(dd, D, out=out)
                out += kk
                if inv_s is not None:
                    out *= inv_s
            return jac_m
        np.divide(1.0, D, out=q)                    # anisotropic σ: σ_d per mode
        np.divide(q, sd, out=q)
        for out, dd, kk in ((ja, du, k[0] / c), (jb, dv, k[1] / c)):
            np.multiply(dd, q, out=out)
            out += kk / sd
        # σ_d depends on the centre too: ∂ρ/∂a −= ρ (x−a)(σ_d² − σx²)/(D² σ_d²)
        t = r / (D * D * sd * sd)
        ja -= t * du * (sd * sd - sx2)
        jb -= t * dv * (sd * sd - sy2)
        np.divide(-1.0, sd, out=jg)
        return jac_m

    return fcn, jac, resid, jac_t


def _gauss_newton(resid, jac_t, theta: tuple, maxiter: int = 6, gain: float = 1e-10,
                  full_output: bool = False):
    """Damped Gauss-Newton polish of θ = (a, b, g): 3x3 normal equations, single-threaded sums.

    Stops when the predicted decrease of χ² is below ``gain`` · χ². Returns θ; with
    ``full_output`` also the linearisation at the returned θ once converged —
    ``(H, grad, chi2, step)`` with H = JᵀJ, grad = Jᵀr, χ² = |r|² and the last
    Gauss-Newton step −H⁻¹grad — or None when the polish stopped unconverged.
    """
    r = resid(*theta)
    chi2 = _dot(r, r)
    lin = None
    for _ in range(maxiter):
        J = jac_t(theta)
        H = np.empty((3, 3))
        for i in range(3):
            for k in range(i, 3):
                H[i, k] = H[k, i] = _dot(J[i], J[k])
        grad = np.array([_dot(J[i], r) for i in range(3)])
        try:
            step = np.linalg.solve(H, -grad)
        except np.linalg.LinAlgError:
            break
        if float(step @ H @ step) <= gain * chi2:      # predicted gain negligible: done
            lin = (H, grad, chi2, step)
            break
        for _half in range(4):
            trial = tuple(float(t + s) for t, s in zip(theta, step, strict=True))
            r = resid(*trial)
            c2 = _dot(r, r)
            if c2 <= chi2:
                theta, chi2 = trial, c2
                break
            step = 0.5 * step
        else:
            break
    return (theta, lin) if full_output else theta


def fit_free_circle(omega, sigma_re=None, sigma_im=None) -> FreeCircleFit:
    """Fit a circle with free centre and radius (lmfit); under Eq. 11 c = −i/ξ, r = 1/ξ.

    The parameters are the centre a + ib and the origin's offset g = |c| − r (so
    "origin on the circle" is a parameter with its own error); r = |c| − g is
    derived. Residual: geometric distance |ω_n − c| − r over its σ propagated
    from σ(Re ω), σ(Im ω) (1 rad/s each when none given; errors then scaled
    from the scatter). Start: algebraic (Kåsa) fit on centred, scaled data. On
    many modes lmfit fits the problem linearised at the Gauss-Newton optimum of
    all modes (module docstring; ``details["fit_on"]`` says so).

    Parameters
    ----------
    omega : array_like of complex, or CircleData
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
    d = _data(omega, sigma_re, sigma_im, need=MIN_MODES["free_circle"],
              what="fit_free_circle")
    if d.weighted:
        sx, sy = d.sx, d.sy
        iso = bool(np.array_equal(sx, sy))
    else:
        sx = sy = None
        iso = True
    sub = _stride(d.n)
    x, y = d.x[sub], d.y[sub]
    xs, ys = (None, None) if sx is None else (sx[sub], sy[sub])
    a0, b0, r0 = _kasa(x, y, None if xs is None else 1.0 / (xs * xs + ys * ys))
    if not math.hypot(a0, b0) > 1e-12:
        # lmfit sets parameters below 1e-15 in magnitude to 0: the centre is unresolvable
        raise ValueError(f"fit_free_circle: the centre |c| = {math.hypot(a0, b0):.3g} rad/s "
                         "is below what lmfit resolves (1e-12 rad/s); give ω in a smaller "
                         "unit")
    theta = (a0, b0, math.hypot(a0, b0) - r0)
    if sub != slice(None):                 # polish the start on an evenly strided subset
        theta = _gauss_newton(*_circle_problem(x, y, xs, ys, iso)[2:], theta)
    fcn, jac, resid, jac_t = _circle_problem(d.x, d.y, sx, sy, iso)
    lin = None
    if sub != slice(None):
        # ... and on all modes, to its optimum: the problem linearised there is exact
        # for the last step's statistics (its χ² changes by < 1e-12 relative)
        theta, lin = _gauss_newton(resid, jac_t, theta, maxiter=3, gain=1e-12,
                                   full_output=True)
    params = lmfit.Parameters()
    params.add("a", value=theta[0])
    params.add("b", value=theta[1])
    params.add("g", value=theta[2])
    params.add("r", expr="sqrt(a**2 + b**2) - g")
    fit_on = None
    if lin is not None:
        try:
            L = np.linalg.cholesky(lin[0])
        except np.linalg.LinAlgError:
            lin = None
    if lin is not None:
        # lmfit fits the R factor of the Jacobian at the Gauss-Newton optimum θ₀:
        # χ²(θ) = |r₀ + J(θ − θ₀)|², parameters and covariance those of all modes
        H, grad, chi2, step = lin
        chi2_min = chi2 - float(step @ H @ step)
        res = _fit_reduced(params, ["a", "b", "g"], L, grad, step, chi2_min, d.n,
                           scale_covar=not d.weighted, origin=np.asarray(theta))
        fit_on = _REDUCED_NOTE_CIRCLE
    else:
        res = _minimize(fcn, jac, params, scale_covar=not d.weighted)
    S = _birge(float(res.redchi)) if d.weighted else 1.0
    err = _errors(res, ["a", "b", "g", "r"], S)
    ca, cb, g = (float(res.params[nm].value) for nm in ("a", "b", "g"))
    rr = float(res.params["r"].value)
    floor = EXACT_RTOL * abs(rr)
    details = {**d.sigma_info(), **_fit_stats(res),
               "xi_from_radius": 1.0 / rr if rr > 0 else float("nan")}
    if fit_on is not None:
        details["fit_on"] = fit_on
    corr = res.params["a"].correl or {}
    details["correl_a_b"] = float(corr["b"]) if "b" in corr else None
    if d.weighted:
        details["birge_factor"] = S
        details["p_value"] = float(stats.chi2.sf(res.chisqr, res.nfree))
    return FreeCircleFit(
        centre_re=ca, centre_re_err=err["a"], centre_im=cb, centre_im_err=err["b"],
        radius=rr, radius_err=err["r"], origin_offset=g, origin_offset_err=err["g"],
        centre_offaxis_sigma=_significance(ca, err["a"], floor),
        origin_offset_sigma=_significance(g, err["g"], floor),
        n_modes=d.n, weighted=d.weighted, details=details,
        fit_report=lmfit.fit_report(res), result=res)


def xi_trend(omega, sigma_re=None, sigma_im=None, *, xi: float | None = None) -> TrendFit:
    """Weighted linear fit of ξ_n = −2 Im ω_n/|ω_n|² against |ω_n| (lmfit).

    Under proportional damping ξ_n is the same for every mode (slope 0).

    Parameters
    ----------
    omega : array_like of complex, or CircleData
        Underdamped modes in rad/s, e^{-iωt}, 4th quadrant.
    sigma_re, sigma_im : array_like of float or float, optional
        1σ of Re ω and Im ω in rad/s; None/NaN = not given (scatter-scaled errors).
    xi : float, optional
        ξ in s at which the per-mode σ(ξ_n) are propagated (default: the
        self-consistent weighted estimate of :func:`fit_xi_wls`).

    Returns
    -------
    TrendFit
        Slope (s²) and intercept (s) with 1σ, and |slope|/σ_slope.

    Raises
    ------
    ValueError
        Fewer than 3 modes, all |ω| equal, or bad ω / σ.
    """
    d = _data(omega, sigma_re, sigma_im, need=MIN_MODES["trend"], what="xi_trend")
    if xi is None:
        k, w = _orear(d)
    else:
        k = float(xi)
        if not math.isfinite(k):
            raise ValueError(f"xi must be finite, got {xi!r}")
        w = 1.0 / d.var_e(k)
    xi_n = d.xi_n
    absw = d.absw
    W = np.multiply(w, d.a)                 # 1/σ(ξ_n)² = w |ω|⁴ at the common ξ
    W *= d.a
    sW = float(W.sum())
    ref = _dot(W, absw) / sW
    t = np.subtract(absw, ref)
    Wt = np.multiply(W, t)
    stt = _dot(Wt, t)
    span = float(absw.max() - absw.min())
    if not (stt > 0 and span > 0):
        raise ValueError("xi_trend: all modes have the same |ω|; no slope can be fitted")
    # residuals √W (ξ_n − c0 − c1 t): J = −√W [1, t], y = √W ξ_n, JᵀJ = [[ΣW, 0], [0, ΣWt²]]
    g = np.array([-_dot(W, xi_n), -_dot(Wt, xi_n)])
    swt = float(Wt.sum())                   # 0 up to rounding (t is centred)
    theta, L = _normal_solution(np.array([[sW, swt], [swt, stt]]), g, "xi_trend")
    c0, c1 = float(theta[0]), float(theta[1])
    r = np.multiply(t, -c1, out=t)          # ξ_n − c0 − c1 t at the closed form
    r -= c0
    r += xi_n
    r *= r
    chi2_min = _dot(W, r)
    del W, Wt, t, r
    params = lmfit.Parameters()
    params.add("intercept", value=c0)
    params.add("slope", value=c1)
    res = _fit_reduced(params, ["intercept", "slope"], L, g, theta, chi2_min, d.n,
                       scale_covar=not d.weighted)
    S = _birge(float(res.redchi)) if d.weighted else 1.0
    err = _errors(res, ["intercept", "slope"], S)
    c0, c1 = float(res.params["intercept"].value), float(res.params["slope"].value)
    rel = c1 * span / c0 if c0 != 0 else float("nan")
    floor = EXACT_RTOL * abs(c0) / span
    details = {**d.sigma_info(), **_fit_stats(res), "xi_weights_at": k,
               "fit_on": _REDUCED_NOTE}
    if d.weighted:
        details["birge_factor"] = S
        details["p_value"] = float(stats.chi2.sf(res.chisqr, res.nfree))
    return TrendFit(slope=c1, slope_err=err["slope"], intercept=c0,
                    intercept_err=err["intercept"], omega_ref=ref, relative_change=rel,
                    significance=_significance(c1, err["slope"], floor), n_modes=d.n,
                    weighted=d.weighted, details=details, fit_report=lmfit.fit_report(res),
                    result=res)


def proportional_verdict(rayleigh: RayleighFit | None, free_circle: FreeCircleFit | None,
                         trend: TrendFit | None, *, nsigma: float = 3.0,
                         skipped: Mapping[str, str] | None = None) -> Verdict:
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
    skipped : mapping of str to str, optional
        Diagnostic name -> why it could not run (e.g. too few modes), quoted in
        the reason when no test could run.

    Returns
    -------
    Verdict
        ``consistent`` and a ``reason`` quoting the numbers; ``tested`` False
        (and ``consistent`` True by default) when no diagnostic was given.
    """
    if not (nsigma > 0 and math.isfinite(nsigma)):
        raise ValueError(f"nsigma must be a finite number > 0, got {nsigma!r}")
    items: list[tuple[str, float, str]] = []

    def dev(s: float) -> str:
        if s == math.inf:
            return "with zero uncertainty (exact data)"
        return f"by {s:.1f}σ" if s < 1e3 else f"by {s:.2g}σ (rounding-level errors: exact data?)"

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
        why = ", ".join(f"{k}: {v}" for k, v in (skipped or {}).items())
        reason = ("NOT TESTED: proportional damping could not be tested, because no "
                  "diagnostic (Rayleigh fit, free circle, trend of ξ_n) could run"
                  + (f" ({why})" if why else " (none was given)")
                  + ". 'consistent' is only the default, not a finding")
        return Verdict(True, reason, nsigma, {}, tested=False)
    tests = {k: s for k, s, _ in items}
    fails = [txt for _, s, txt in items if not s <= nsigma]   # NaN fails too
    scaled = any(f is not None and not f.weighted for f in (rayleigh, free_circle, trend))
    note = " (errors scaled from the residual scatter: no σ given)" if scaled else ""
    if skipped:
        note += f" (not run: {', '.join(f'{k}: {v}' for k, v in skipped.items())})"
    if fails:
        reason = "; ".join(fails) + f" (threshold {nsigma:g}σ){note}"
        return Verdict(False, reason, nsigma, tests)
    names = {"rayleigh_alpha": "Rayleigh α", "circle_centre_offaxis": "centre off axis",
             "circle_origin_offset": "origin off circle", "xi_trend": "trend of ξ_n with |ω|"}
    parts = ", ".join(f"{names[k]} {s:.1f}σ" for k, s in tests.items())
    return Verdict(True, f"consistent with proportional damping at {nsigma:g}σ: {parts}{note}",
                   nsigma, tests)
