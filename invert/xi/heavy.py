r"""ξ that stays right at heavy damping: the overdamped roots, the whole spectrum, the median.

Why the circle is not enough (Johnson, Hu & Makse, Phys. Rev. E 91, 062208 (2015))
-----------------------------------------------------------------------------------
The circle of Eq. 11 is fitted to the underdamped modes. When damping is heavy,
most modes are past critical damping, and the ones still underdamped are a
biased sample: at a given ω0 the less damped ones (small ξ_n = ξ B̃_nn/ω_n0²,
Eq. 6) survive. So the circle sees a ξ below that of the modes which Eq. 25
maps, and the overdamped part of the DOS, ω0 ∝ ξ^{-1/2} on the fast roots,
moves with it. The overdamped roots themselves carry ξ, and this module reads
it from them.

The trace identity
------------------
Eq. 23's matrix A = [[0, I], [−K̃, −ξB̃]] has trace −ξ tr B̃; its 2n eigenvalues
are λ = −iω (e^{-iωt}), so, exactly and for any B,

    Σ_{all 2n roots} (−Im ω) = ξ tr B̃.                                   (T)

Mode by mode (Eq. 9 and its overdamped form Eq. 24), an underdamped pair
contributes −2 Im ω⁺ = ξ_n |ω|² and an overdamped pair, with s± = |ω±|,

    s⁺ + s⁻ = ξ_n ω_n0²,      s⁺ s⁻ = ω_n0²,                               (P)

so s⁺ ≈ 1/ξ_n (1 + 1/(ξ_n ω_n0)² + …): the slow cluster on the imaginary axis
measures the ξ_n of exactly the modes whose fast roots Eq. 25 maps.

Estimators (each with a 68 % and a 95 % interval)
-------------------------------------------------
* ``overdamped`` — the ξ for Eq. 25. The ω0²-weighted mean of ξ_n over the
  overdamped modes: the ξ that makes Eq. 25 honour the sum of the axis roots,

      Σ_{axis} s = ξ Σ_{− roots} ω0²(s, ξ),   ω0²(s, ξ) = s² / (ξ s − 1)   (Eq. 25)

  — no pairing of roots is needed. Its right side decreases monotonically in
  ξ on ξ > 1/min s⁻, so the root is unique (Brent's method). With B = K it is
  ξ exactly. It matches the second moment of the overdamped ω0, the moment that
  sets the DOS's scale on the fast roots.
* ``whole`` — the ω0²-weighted mean of ξ_n over every mode, (T) divided by
  tr K̃ = Σ ω0²: (Σ_ud 2|Im ω| + Σ_axis s) / (Σ_ud |ω|² + Σ_− ω0²(s, ξ_od)),
  with the overdamped ω0 of Eq. 25 at the ``overdamped`` ξ (the underdamped
  ω0 = |ω|, Eq. 18). It is ξ · tr B̃/tr K̃: the scale of the medium's damping
  law (with the paper's Eq. 22, every contact damped with the mean stiffness,
  tr B̃/tr K̃ is close to 1 — 1.10 in the paper's 314-sphere cup, where wall
  contacts weigh half a pair contact). Without overdamped roots it is
  Σ 2|Im ω| / Σ |ω|².
* ``median`` — the median of the underdamped modes' ξ_n = −2 Im ω/|ω|², the
  plainest reading of Eq. 11; its interval is the distribution-free one of an
  order statistic (binomial ranks), not a bootstrap.

Branches of the axis roots
--------------------------
Eq. 24 orders an overdamped pair as s⁺ < 2/ξ_n < s⁻. With a spread of ξ_n a
single threshold 2/ξ puts some roots in the wrong branch and counts some modes
twice and others never. Every overdamped mode has one root of each branch, so
when the axis list is complete the split is by count: the ⌊n/2⌋ largest roots
are ``−``, the ⌊n/2⌋ smallest ``+`` (an odd middle root by the threshold). The
``auto`` rule takes the count split when the threshold split at 2/ξ has both
branches within a factor :data:`BALANCE` of each other (a list holding both
roots of most pairs) and the threshold otherwise (a list of slow or fast roots
only, where the count would be wrong).

Intervals
---------
``overdamped`` and ``whole``: a seeded bootstrap over modes — overdamped pairs
made by rank (the largest ``+`` root with the smallest ``−`` root, as Eq. 24
orders them under one ξ) and underdamped modes — gives the spread from which
modes happen to be present (percentile intervals); the measurement σ of the
roots are propagated by the implicit-function derivative of the estimating
equation and added in quadrature to the half-widths.

Units: ω, s in rad/s; ξ in s.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from scipy import optimize, stats

from invert.xi.results import P68, XiEstimate

__all__ = [
    "BALANCE",
    "MIN_AXIS_ROOTS",
    "SPLIT_RULES",
    "fit_xi_median",
    "fit_xi_overdamped",
    "fit_xi_whole",
    "overdamped_sums",
    "split_axis",
]

#: the fewest overdamped roots the ``overdamped`` estimator uses (two pairs)
MIN_AXIS_ROOTS = 4
#: ``auto`` split: count split when min(n+, n−)/max(n+, n−) at the threshold 2/ξ is ≥ this
BALANCE = 0.5
SPLIT_RULES = ("auto", "count", "threshold")
SplitRule = Literal["auto", "count", "threshold"]

_Z68 = stats.norm.ppf(0.5 + P68 / 2)
_Z95 = stats.norm.ppf(0.975)
_BOOT_CELLS = 4_000_000          # replicate x unit cells per block of the bootstrap


def _axis_array(s, name: str = "absw") -> np.ndarray:
    a = np.asarray(s, dtype=float).ravel()
    if a.size and (not np.isfinite(a).all() or a.min() <= 0):
        i = int(np.flatnonzero(~np.isfinite(a) | (a <= 0))[0])
        raise ValueError(f"{name}[{i}] = {a[i]!r}: |ω| of an overdamped root must be finite "
                         "and > 0 (rad/s)")
    return a


def split_axis(absw, xi: float | None, rule: SplitRule = "auto") -> tuple[np.ndarray, str]:
    """Branch of each overdamped root: True for the ``−`` branch (fast root, Eq. 24).

    Parameters
    ----------
    absw : array_like of float
        |ω| of the overdamped roots of one dataset in rad/s.
    xi : float or None
        ξ in s for the threshold 2/ξ (and for an odd middle root of the count
        split); None only with ``rule="count"`` (an odd middle root is then ``+``).
    rule : {"auto", "count", "threshold"}
        ``threshold``: ``−`` where |ω| ≥ 2/ξ (the paper's reading of Eq. 24);
        ``count``: the ⌊n/2⌋ largest are ``−`` (every mode has one root of each
        branch); ``auto``: ``count`` when the threshold split is balanced within
        :data:`BALANCE`, else ``threshold``.

    Returns
    -------
    minus : ndarray of bool
        True for ``−`` roots, in the order of ``absw``.
    used : str
        The rule applied (``"count"`` or ``"threshold"``).
    """
    if rule not in SPLIT_RULES:
        raise ValueError(f"split rule must be one of {SPLIT_RULES}, got {rule!r}")
    a = np.asarray(absw, dtype=float).ravel()
    have_xi = xi is not None and np.isfinite(xi) and xi > 0
    if rule != "count" and not have_xi:
        raise ValueError(f"the {rule!r} split needs xi > 0 (s), got {xi!r}")
    thr = a * xi >= 2.0 if have_xi else np.zeros(a.size, dtype=bool)
    if rule == "auto":
        n_minus = int(np.count_nonzero(thr))
        n_plus = a.size - n_minus
        hi = max(n_plus, n_minus)
        rule = "count" if hi and min(n_plus, n_minus) >= BALANCE * hi else "threshold"
    if rule == "threshold":
        return thr, "threshold"
    order = np.argsort(a, kind="stable")
    minus = np.zeros(a.size, dtype=bool)
    h = a.size // 2
    minus[order[a.size - h:]] = True
    if a.size % 2:
        mid = order[h]
        minus[mid] = bool(thr[mid])
    return minus, "count"


def _g(xi: float, s: np.ndarray) -> np.ndarray:
    """ω0² of Eq. 25, s²/(ξs − 1), in (rad/s)²."""
    return s * s / (xi * s - 1.0)


def _solve_overdamped(s_minus: np.ndarray, total: float) -> float:
    """The ξ > 1/min s⁻ with ξ Σ s⁻²/(ξ s⁻ − 1) = total (unique: the left side decreases)."""
    lo = 1.0 / s_minus.min()
    f = lambda x: x * np.sum(_g(x, s_minus)) - total  # noqa: E731
    if total <= s_minus.sum():          # no + roots: the left side tends to Σ s⁻ from above
        raise ValueError("the overdamped estimator needs + roots (slow roots) beside the "
                         "- roots: the sum of the axis roots does not exceed that of the - roots")
    a = lo * (1.0 + 1e-12)
    b = 2.0 * lo
    while f(b) > 0:
        b *= 2.0
        if b > lo * 1e15:
            raise ValueError("the overdamped estimator found no root")
    return float(optimize.brentq(f, a, b, xtol=lo * 1e-15, rtol=4 * np.finfo(float).eps,
                                 maxiter=200))


def _solve_overdamped_weighted(s_minus: np.ndarray, W: np.ndarray, totals: np.ndarray,
                               near: float, iters: int = 34) -> np.ndarray:
    """Vectorised bisection (in log ξ) of ξ Σ_j W_rj g(ξ, s_j) = totals_r, one ξ per row r.

    The bracket starts at [near/2, 2 near] (clipped to ξ > 1/min s⁻ of the row) and
    grows until it holds the root; 34 halvings leave a relative error < 1e-10.
    """
    present = W > 0
    smin = np.where(present, s_minus[None, :], np.inf).min(axis=1)
    floor = np.log(1.0 / smin) + 1e-12
    lo = np.maximum(floor, np.log(0.5 * near))
    hi = np.maximum(lo, np.log(2.0 * near)) + 1e-12
    out = np.full(W.shape[0], np.nan)

    def f(logx):
        x = np.exp(logx)[:, None]
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            g = np.where(present, s_minus[None, :] ** 2 / (x * s_minus[None, :] - 1.0), 0.0)
        return np.exp(logx) * np.einsum("rj,rj->r", W, g) - totals

    ok = totals > (W * s_minus[None, :]).sum(axis=1)
    lo = np.where(ok & (f(lo) < 0), floor, lo)           # bracket: f(lo) >= 0 ...
    for _ in range(60):                                  # ... and f(hi) <= 0
        need = ok & (f(hi) > 0)
        if not need.any():
            break
        hi = np.where(need, hi + np.log(2.0), hi)
    for _ in range(iters):
        mid = 0.5 * (lo + hi)
        pos = f(mid) > 0
        lo = np.where(pos, mid, lo)
        hi = np.where(pos, hi, mid)
    out[ok] = np.exp(0.5 * (lo + hi))[ok]
    return out


def overdamped_sums(absw, minus: np.ndarray, xi: float) -> tuple[float, float]:
    """(Σ_axis s, Σ_− ω0²(s, ξ)) in rad/s and (rad/s)² for the trace identity.

    Parameters
    ----------
    absw : array_like of float
        |ω| of the overdamped roots in rad/s.
    minus : ndarray of bool
        ``−`` branch of each root (:func:`split_axis`).
    xi : float
        ξ in s for Eq. 25.
    """
    s = np.asarray(absw, dtype=float)
    return float(s.sum()), float(np.sum(_g(xi, s[minus])))


def _pairs(s: np.ndarray, minus: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Overdamped pairs by rank: the largest + root with the smallest − root (Eq. 24, one ξ)."""
    plus = np.sort(s[~minus])[::-1]
    fast = np.sort(s[minus])
    k = min(plus.size, fast.size)
    return plus[:k], fast[:k]


def _interval(value: float, reps: np.ndarray | None, se_meas: float
              ) -> tuple[float, tuple[float, float], tuple[float, float], dict]:
    """stderr and 68/95 % intervals: bootstrap percentiles widened by the measurement part."""
    if reps is not None:
        reps = reps[np.isfinite(reps)]
    if reps is None or reps.size < 10:
        if not np.isfinite(se_meas):
            nan = (math.nan, math.nan)
            return math.nan, nan, nan, {"ci_method": "none (no bootstrap, no sigma)"}
        se = se_meas
        return se, (value - _Z68 * se, value + _Z68 * se), (value - _Z95 * se, value + _Z95 * se), \
            {"ci_method": "delta method on the measurement sigma"}
    p = np.percentile(reps, [100 * (0.5 - P68 / 2), 100 * (0.5 + P68 / 2), 2.5, 97.5])
    m = se_meas if np.isfinite(se_meas) else 0.0
    lo68 = value - math.hypot(value - p[0], _Z68 * m)
    hi68 = value + math.hypot(p[1] - value, _Z68 * m)
    lo95 = value - math.hypot(value - p[2], _Z95 * m)
    hi95 = value + math.hypot(p[3] - value, _Z95 * m)
    se = math.hypot(float(np.std(reps, ddof=1)), m)
    return se, (lo68, hi68), (lo95, hi95), {
        "ci_method": "bootstrap percentile over modes (pairs of axis roots by rank)"
                     + (", widened by the measurement sigma (delta method)" if m else ""),
        "bootstrap_std": float(np.std(reps, ddof=1)), "measurement_stderr": m or None}


def _rng(seed) -> np.random.Generator:
    return seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)


def _boot_counts(rng: np.random.Generator, n_units: int, n_boot: int):
    """Blocks of bootstrap counts (replicates x units) of a resample with replacement."""
    block = max(1, min(n_boot, _BOOT_CELLS // max(n_units, 1)))
    p = np.full(n_units, 1.0 / n_units)
    for start in range(0, n_boot, block):
        yield rng.multinomial(n_units, p, size=min(block, n_boot - start)).astype(float)


def fit_xi_overdamped(absw, sigma=None, *, xi_start: float | None = None,
                      split: SplitRule = "auto", n_boot: int = 1000,
                      seed: int | np.random.Generator | None = 0) -> XiEstimate:
    """ξ of the overdamped modes from the sum of the axis roots (trace identity, Eqs. 24-25).

    Solves Σ_axis s = ξ Σ_{−} s²/(ξ s − 1) for ξ (module docstring).

    Parameters
    ----------
    absw : array_like of float
        |ω| of the overdamped roots of one dataset in rad/s (both branches).
    sigma : array_like of float, optional
        1σ of |ω| in rad/s (None/NaN: not given).
    xi_start : float, optional
        ξ in s for the threshold of the split (the circle's ξ); the split is
        then redone at the estimate until it no longer changes.
    split : {"auto", "count", "threshold"}
        Branch rule (:func:`split_axis`).
    n_boot : int
        Bootstrap replicates for the interval (0: measurement σ only).
    seed : int, Generator or None
        Seed of the bootstrap.

    Returns
    -------
    XiEstimate
        ``estimator="overdamped"``, ξ in s; ``details`` hold the split rule,
        the branch counts and the interval method.

    Raises
    ------
    ValueError
        Fewer than :data:`MIN_AXIS_ROOTS` roots, no ``+`` or no ``−`` root, a
        root ≤ 0 or not finite.
    """
    s = _axis_array(absw)
    if s.size < MIN_AXIS_ROOTS:
        raise ValueError(f"{s.size} overdamped root(s); the overdamped estimator needs at "
                         f"least {MIN_AXIS_ROOTS}")
    sig = None if sigma is None else np.broadcast_to(np.asarray(sigma, float), s.shape)
    xi = xi_start
    if xi is None or not (np.isfinite(xi) and xi > 0):
        xi = 2.0 / np.median(s)          # a start: the middle of the axis roots
    used = "count"
    for _ in range(50):                  # the split depends on ξ only through 2/ξ
        minus, used = split_axis(s, xi, split)
        n_minus = int(np.count_nonzero(minus))
        if n_minus == 0 or n_minus == s.size:
            raise ValueError(f"all {s.size} overdamped roots fall in one branch at "
                             f"2/xi = {2 / xi:.6g} rad/s: the overdamped estimator needs both "
                             "roots of the pairs")
        new = _solve_overdamped(s[minus], float(s.sum()))
        again, _ = split_axis(s, new, split)
        xi = new
        if np.array_equal(again, minus):
            break
    # measurement σ: implicit derivative of F(ξ, s) = ξ Σ_− g − Σ s
    se_meas = math.nan
    if sig is not None and np.isfinite(sig).any():
        sm = s[minus]
        q = xi * sm - 1.0
        dF_dxi = -np.sum(sm * sm / (q * q))
        dF_ds = np.full(s.size, -1.0)
        dF_ds[minus] += xi * sm * (xi * sm - 2.0) / (q * q)
        d = -dF_ds / dF_dxi
        se_meas = float(np.sqrt(np.nansum((d * sig) ** 2)))
    reps = None
    if n_boot:
        plus_r, fast_r = _pairs(s, minus)
        tot_pair = plus_r + fast_r
        rng = _rng(seed)
        chunks = []
        for W in _boot_counts(rng, fast_r.size, int(n_boot)):
            chunks.append(_solve_overdamped_weighted(fast_r, W, W @ tot_pair, xi))
        reps = np.concatenate(chunks)
    se, ci68, ci95, det = _interval(xi, reps, se_meas)
    details = {"split": used, "n_plus": int(s.size - np.count_nonzero(minus)),
               "n_minus": int(np.count_nonzero(minus)), "n_boot": int(n_boot),
               "seed": int(seed) if isinstance(seed, (int, np.integer)) else None,
               "equation": "sum of axis roots = xi * sum over - roots of Eq. 25 omega0^2",
               **det}
    return XiEstimate(value=float(xi), stderr=se, ci68=ci68, ci95=ci95,
                      estimator="overdamped", n_modes=int(s.size), details=details,
                      replicates=reps)


def fit_xi_whole(omega_ud, absw_od=None, sigma_od=None, *, xi_od: float | None = None,
                 minus: np.ndarray | None = None, n_boot: int = 1000,
                 seed: int | np.random.Generator | None = 0) -> XiEstimate:
    """ξ of the whole spectrum: the trace identity (T) over tr K̃ (module docstring).

    Parameters
    ----------
    omega_ud : array_like of complex
        Underdamped modes in rad/s (one member of each pair, e^{-iωt}).
    absw_od : array_like of float, optional
        |ω| of the overdamped roots in rad/s (both branches).
    sigma_od : array_like of float, optional
        Unused in the value; kept for a symmetric signature (σ enter the
        interval through the bootstrap spread only).
    xi_od : float, optional
        The ``overdamped`` ξ in s for Eq. 25 (required with overdamped roots).
    minus : ndarray of bool, optional
        ``−`` branch of each overdamped root (required with overdamped roots).
    n_boot : int
        Bootstrap replicates (0: no interval).
    seed : int, Generator or None
        Seed of the bootstrap.

    Returns
    -------
    XiEstimate
        ``estimator="whole"``, ξ in s.
    """
    w = np.asarray(omega_ud, dtype=complex).ravel()
    if w.size and (not np.isfinite(w).all() or (w == 0).any()):
        raise ValueError("underdamped modes must be finite and non-zero")
    num_u = 2.0 * np.abs(w.imag)            # −2 Im ω per mode: ξ_n |ω|²
    den_u = np.abs(w) ** 2
    s = _axis_array([] if absw_od is None else absw_od, "absw_od")
    if s.size:
        if xi_od is None or minus is None:
            raise ValueError("the whole estimator needs xi_od and the branch split of the "
                             "overdamped roots")
        plus_r, fast_r = _pairs(s, np.asarray(minus, dtype=bool))
        num_p = plus_r + fast_r
        den_p = _g(xi_od, fast_r)
        # roots without a partner of the other branch still enter the sums
        extra_num = float(s.sum() - num_p.sum())
        extra_den = float(_g(xi_od, s[minus]).sum() - den_p.sum())
    else:
        num_p = den_p = np.zeros(0)
        extra_num = extra_den = 0.0
    num = np.concatenate([num_u, num_p])
    den = np.concatenate([den_u, den_p])
    if num.size < 2:
        raise ValueError(f"{num.size} mode(s); the whole estimator needs at least 2")
    value = (num.sum() + extra_num) / (den.sum() + extra_den)
    reps = None
    if n_boot:
        rng = _rng(seed)
        chunks = []
        for W in _boot_counts(rng, num.size, int(n_boot)):
            chunks.append((W @ num + extra_num) / (W @ den + extra_den))
        reps = np.concatenate(chunks)
    se, ci68, ci95, det = _interval(float(value), reps, math.nan)
    details = {"n_underdamped": int(w.size), "n_overdamped_roots": int(s.size),
               "n_boot": int(n_boot),
               "seed": int(seed) if isinstance(seed, (int, np.integer)) else None,
               "equation": "sum of -Im over all roots / sum of omega0^2 (trace of Eq. 23)",
               **det}
    return XiEstimate(value=float(value), stderr=se, ci68=ci68, ci95=ci95, estimator="whole",
                      n_modes=int(w.size + s.size), details=details, replicates=reps)


def fit_xi_median(xi_n) -> XiEstimate:
    """Median of the underdamped modes' ξ_n = −2 Im ω/|ω|² with its order-statistic interval.

    The interval [ξ_(l), ξ_(u)] of the sorted ξ_n with binomial ranks holds the
    median with at least the stated probability for any continuous
    distribution of ξ_n (no bootstrap, no normality).

    Parameters
    ----------
    xi_n : array_like of float
        Per-mode ξ_n in s (:attr:`invert.xi.data.CircleData.xi_n`).

    Returns
    -------
    XiEstimate
        ``estimator="median"``, ξ in s; stderr from the 68 % interval's half-width.
    """
    x = np.sort(np.asarray(xi_n, dtype=float).ravel())
    n = x.size
    if n < 2:
        raise ValueError(f"{n} mode(s); the median estimator needs at least 2")
    value = float(np.median(x))

    def ranks(p):
        lo = int(stats.binom.ppf((1 - p) / 2, n, 0.5))
        hi = int(stats.binom.isf((1 - p) / 2, n, 0.5))
        return x[max(lo - 1, 0)], x[min(hi, n - 1)]

    ci68, ci95 = ranks(P68), ranks(0.95)
    se = 0.5 * (ci68[1] - ci68[0])
    return XiEstimate(value=value, stderr=float(se), ci68=tuple(map(float, ci68)),
                      ci95=tuple(map(float, ci95)), estimator="median", n_modes=n,
                      details={"ci_method": "order statistics of the median (binomial ranks)",
                               "statistic": "median of xi_n = -2 Im w/|w|^2"})
