"""The linear-fit engine of the ξ fits: effective-variance weights and lmfit on sufficient
statistics.

The wls estimator, the Rayleigh fit and the trend are linear in their parameters; their
weighted χ² is handed to lmfit as the p + 1 numbers of the R factor of [J | y] (the module
docstring of :mod:`invert.xi`, "Linear fits"). Orear's effective-variance iteration (Am. J.
Phys. 50, 912 (1982)) makes the weights of Eq. 11's residual self-consistent.
"""

from __future__ import annotations

import math

import lmfit
import numpy as np
from scipy import linalg, stats

from invert.xi.data import CircleData

#: How the linear fits (wls, Rayleigh, trend) hand their data to lmfit (in ``details``).
_REDUCED_NOTE = ("sufficient statistics: lmfit fits the R factor of the weighted design "
                 "matrix (same parameters and covariance as the full fit); chisqr, ndata, "
                 "nfree, redchi, aic, bic are those of all modes")
_REDUCED_NOTE_CIRCLE = ("linearised at the Gauss-Newton optimum of all modes: lmfit fits the "
                        "R factor of the weighted Jacobian there (same parameters and "
                        "covariance as the full fit); chisqr, ndata, nfree, redchi, aic, bic "
                        "are those of all modes")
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


