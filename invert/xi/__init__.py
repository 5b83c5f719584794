r"""ξ: the circle of Eq. 11, its estimators and the diagnostics of proportional damping.

The package by role: :mod:`invert.xi.data` (the modes a fit takes, ξ_n per mode),
:mod:`invert.xi.results` (the result types), :mod:`invert.xi.linfit` (the linear-fit engine
on lmfit), :mod:`invert.xi.estimators` (wls, robust, bootstrap, :func:`recommend`),
:mod:`invert.xi.diagnostics` (Rayleigh, free circle, trend, verdict) and
:mod:`invert.xi.heavy` (ξ from the roots under heavy damping). Everything public is
imported here.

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

from invert.xi.data import CircleData, xi_per_mode, xi_per_mode_err
from invert.xi.diagnostics import fit_free_circle, fit_rayleigh, proportional_verdict, xi_trend
from invert.xi.estimators import (
    ESTIMATORS,
    ROBUST_CUT,
    fit_xi_bootstrap,
    fit_xi_robust,
    fit_xi_wls,
    recommend,
)
from invert.xi.results import (
    EXACT_RTOL,
    MIN_MODES,
    P68,
    P95,
    Z68,
    Z95,
    FreeCircleFit,
    RayleighFit,
    TrendFit,
    Verdict,
    XiEstimate,
)

__all__ = [
    "CircleData",
    "ESTIMATORS",
    "EXACT_RTOL",
    "MIN_MODES",
    "P68",
    "P95",
    "ROBUST_CUT",
    "Z68",
    "Z95",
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
