"""Results of the ξ fits: :class:`XiEstimate`, :class:`RayleighFit`, :class:`FreeCircleFit`,
:class:`TrendFit` (the last three share :class:`FitResult`), :class:`Verdict`, and the
constants they share.

ξ is the damping parameter of Johnson, Hu & Makse, PRE 91, 062208 (2015) (Eqs. 8-11), in s
for ω in rad/s; the theory of every fit is in :mod:`invert.xi`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np
from scipy import special, stats

from invert.common.jsonio import jsonable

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
# --------------------------------------------------------------------------- results


def _with_details(out: dict, details: dict) -> dict:
    """``out`` with the ``details`` it lacks appended, made JSON-ready (non-finite -> None)."""
    for k, v in details.items():
        out.setdefault(k, v)
    return jsonable(out)


@dataclass
class FitResult:
    """What the lmfit diagnostics' results share (keyword-only fields after the class's own).

    Attributes
    ----------
    n_modes : int
        Number of modes that entered.
    weighted : bool
        Whether measured σ were used (else errors scaled from the scatter).
    details : dict
        χ², reduced χ², AIC, BIC, correlations, ... (merged into :meth:`to_dict`).
    fit_report : str
        lmfit's fit report (not in :meth:`to_dict`).
    result : object
        lmfit's ``MinimizerResult`` (not in :meth:`to_dict`).
    """

    n_modes: int = field(kw_only=True)
    weighted: bool = field(kw_only=True)
    details: dict = field(default_factory=dict, kw_only=True)
    fit_report: str = field(default="", repr=False, kw_only=True)
    result: object = field(default=None, repr=False, kw_only=True)

    #: The class's own attributes in :meth:`to_dict` order (then n_modes, weighted) ...
    _KEYS: ClassVar[tuple[str, ...]] = ()
    #: ... and the unit entries that follow them.
    _UNITS: ClassVar[dict[str, str]] = {}

    def _numbers(self) -> dict:
        """The fit's own numbers, n_modes, weighted, then the units."""
        out = {k: getattr(self, k) for k in (*self._KEYS, "n_modes", "weighted")}
        return {**out, **self._UNITS}

    def to_dict(self) -> dict:
        """JSON-ready dict: the fit's numbers with their units (see the class), then ``details``.

        Returns
        -------
        dict
        """
        return _with_details(self._numbers(), self.details)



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
        return _with_details(out, self.details)


@dataclass
class RayleighFit(FitResult):
    """Fit of −2 Im ω = α + β |ω|² (classical damping C = αM + βK).

    Attributes
    ----------
    alpha, alpha_err : float
        α and its 1σ in 1/s (rad/s).
    beta, beta_err : float
        β and its 1σ in s.
    significance : float
        |α|/σ_α (0 when |α| is below the relative floor, inf when σ_α = 0 and α is not).
    n_modes, weighted, details, fit_report, result
        As in :class:`FitResult` (details: χ², reduced χ², AIC, BIC, correlation of α and β,
        Birge factor).
    """

    alpha: float
    alpha_err: float
    beta: float
    beta_err: float
    significance: float

    def _numbers(self) -> dict:
        """alpha in 1/s, beta in s, significance in σ (units before n_modes; a renamed key)."""
        return {"alpha": self.alpha, "alpha_err": self.alpha_err, "beta": self.beta,
                "beta_err": self.beta_err, "alpha_significance": self.significance,
                "unit_alpha": "1/s", "unit_beta": "s", "n_modes": self.n_modes,
                "weighted": self.weighted}


@dataclass
class FreeCircleFit(FitResult):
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
    n_modes, weighted, details, fit_report, result
        As in :class:`FitResult` (details: χ², reduced χ², AIC, BIC, correlations, ξ = 1/r).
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

    _KEYS = ("centre_re", "centre_re_err", "centre_im", "centre_im_err", "radius", "radius_err",
             "origin_offset", "origin_offset_err", "centre_offaxis_sigma", "origin_offset_sigma")
    _UNITS = {"unit": "rad/s"}


@dataclass
class TrendFit(FitResult):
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
    n_modes, weighted, details, fit_report, result
        As in :class:`FitResult`.
    """

    slope: float
    slope_err: float
    intercept: float
    intercept_err: float
    omega_ref: float
    relative_change: float
    significance: float

    _KEYS = ("slope", "slope_err", "intercept", "intercept_err", "omega_ref", "relative_change",
             "significance")
    _UNITS = {"unit_slope": "s^2", "unit_intercept": "s"}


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


