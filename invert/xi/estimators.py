"""The estimators of ξ on the circle of Eq. 11 (wls, robust, bootstrap) and the recommendation.

Johnson, Hu & Makse, PRE 91, 062208 (2015), Eq. 11: |ω_n + i/ξ| = 1/ξ. The methods, their
errors and intervals are described in :mod:`invert.xi`; :func:`recommend` picks the one to
report.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping

import lmfit
import numpy as np
from scipy import stats
from tqdm.auto import tqdm

from invert.xi.data import _data
from invert.xi.linfit import (
    _REDUCED_NOTE,
    _at,
    _birge,
    _clip_at_zero,
    _dot,
    _fit_reduced,
    _fit_stats,
    _interval,
    _orear,
    _q,
    _stride,
)
from invert.xi.results import MIN_MODES, P68, P95, XiEstimate

#: Default rejection threshold of the robust estimator, in robust standard deviations.
ROBUST_CUT = 3.5
#: Above n·n_boot of this size the bootstrap draws one replicate at a time (memory O(n)).
_BOOT_BLOCK = 2_000_000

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


