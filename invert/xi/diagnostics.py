"""Diagnostics of proportional damping: the Rayleigh fit, the free circle, the trend of ξ_n,
and the verdict.

Under classical damping −2 Im ω = α + β|ω|² (α = 0, β = ξ is Eq. 11 of Johnson, Hu & Makse,
PRE 91, 062208 (2015)); a significant α, a free circle off the imaginary axis or missing the
origin, or a trend of ξ_n with |ω| says the damping is not proportional (:mod:`invert.xi`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import lmfit
import numpy as np
from scipy import stats

from invert.xi.data import _data
from invert.xi.linfit import (
    _REDUCED_NOTE,
    _REDUCED_NOTE_CIRCLE,
    _birge,
    _dot,
    _errors,
    _fit_reduced,
    _fit_stats,
    _minimize,
    _normal_solution,
    _orear,
    _significance,
    _stride,
)
from invert.xi.results import EXACT_RTOL, MIN_MODES, FreeCircleFit, RayleighFit, TrendFit, Verdict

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
