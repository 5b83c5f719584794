"""Heavy damping measured against its limit: every ξ estimator, a plain baseline, the best single ξ.

Johnson, Hu & Makse, Phys. Rev. E 91, 062208 (2015) recover the undamped DOS
from damped roots with ONE damping parameter ξ: the underdamped modes give
ω0 = |ω| (Eq. 18, no ξ needed), the overdamped roots on the −Im axis are split
at |ω| = 2/ξ into the ``+`` and ``−`` branches of Eq. 24 and each ``−`` root
gives ω0 = |ω|/sqrt(ξ|ω| − 1) (Eq. 25). Where many modes are overdamped the
total DOS therefore depends on ξ, and a validation run — which knows the true
ω0 — can say how good a ξ is for it. Per damping level (dataset) of a run this
module measures, with the KS and L1 distances of the recovered TOTAL ω0 to the
true ω0 (:func:`invert.dos.ks_distance`, :func:`simulate.validation.pipeline.l1_distance`):

* every estimator of :data:`invert.analysis.ESTIMATOR_CHOICES` except "auto":
  ``analyze(level, estimator=name)`` (an estimator that raises is recorded with
  the reason, not fatal);
* the recommended one: what ``analyze(level, estimator="auto")`` chose;
* the baseline, the plainest reading of the paper: each underdamped root lies on
  the circle of Eq. 11, |ω + i/ξ| = 1/ξ, whose ξ is ξ_n = −2 Im ω/|ω|²; the
  baseline ξ is their median over the level's underdamped modes, then
  ``analyze(level, xi=baseline)`` (Eq. 18, the axis split at 2/ξ, Eq. 25);
* the oracle, the best any single ξ can do with Eqs. 18, 24 and 25: KS of
  ``analyze(level, xi=ξ)`` against the truth minimised over ξ (a log grid over
  :data:`ORACLE_SPAN` × the simulated ξ plus every estimate above, refined by
  golden section around its best local minima, ties of the
  piecewise-constant KS broken by the Wasserstein-1 distance); the oracle gap
  KS(recommended) − KS(oracle);
* across levels, the collapse of Fig. 4: the largest pairwise KS distance of
  the levels' recovered total ω0 with its p-value (:func:`invert.dos.collapse`),
  for the recommended ξ, the baseline, the oracle ξ of each level and each
  estimator;
* the targets (:data:`TARGETS`): recommended not worse than the baseline, gap ≤
  0.01 at every level, collapse ≤ 0.10 (or, where even the oracle ξ cannot
  collapse the levels to 0.10, within 0.02 of the oracle's collapse), and with
  B = K (Eq. 8) ξ̂ and every ω0 exact to 1e-8.

The scan evaluates ω0(ξ) with :class:`FixedXiOmega0`, the single-ξ path of
:func:`invert.analysis.analyze` (classes and partners taken from one
``analyze`` table; Eq. 18 and Eq. 25 via :func:`invert.undamped.omega0_overdamped`)
in microseconds instead of analyze's ~30 ms; the numbers reported at the
oracle ξ come from ``analyze(level, xi=ξ_oracle)`` itself, and the fast path is
checked against it there (the scan is redone with ``analyze`` if they differ).

``validation.json`` → ``heavy_damping`` (SI; KS in 0..1, L1 in 0..2)::

    definitions      text: what each method and number is
    estimators       the estimator names measured
    levels[]         name, two_pi_xi_ms, xi_true (s), seconds,
                     estimators{name: estimator, xi, xi_over_true, ci95, ks, pvalue, l1,
                                n_counted, oracle_gap | error}
                     recommended{chosen, estimator, xi, ..., ks, l1 | error}
                     baseline{xi, xi_over_true, n_xi_n, ks, pvalue, l1, n_counted, oracle_gap}
                     oracle{xi, xi_over_true, ks, pvalue, l1, n_counted,
                            scan{w1_rel, n_evaluations, at_edge, xi_matters,
                                 grid{xi_over_true, ks}, path, check_max_rel_diff}}
                     oracle_gap      KS(recommended) - KS(oracle)
    collapse         recommended, baseline, oracle: {ks, pvalue, pair, pairs[]};
                     estimators{name: the same}
    targets          per_level{name: not_worse_than_baseline, gap_ok[, exact]},
                     overall{...}, collapse{pass, criterion, value, oracle_value, limit},
                     all_pass, limits (TARGETS)
    seconds

``heavy_damping.csv`` holds the same per level and method (:func:`level_rows`).
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from invert.undamped import omega0_overdamped
from invert.xi.heavy import split_axis

__all__ = [
    "BASELINE_DEFINITION",
    "ORACLE_SPAN",
    "TARGETS",
    "FixedXiOmega0",
    "baseline_xi",
    "dos_distance",
    "evaluate_targets",
    "exact_numbers",
    "heavy_damping_measures",
    "ks_statistic",
    "level_rows",
    "measure_level",
    "oracle_xi",
    "report_blocks",
]

#: Range of the oracle's log grid, in units of the simulated ξ.
ORACLE_SPAN = (0.2, 5.0)
#: Points of the oracle's log grid.
ORACLE_GRID = 201
#: The oracle refines this many of the best local minima of its scan.
REFINE_MINIMA = 5
#: Absolute tolerance in ln ξ of the oracle's refinement (golden section).
ORACLE_XATOL = 1e-12
#: The targets of the heavy-damping measurements (dimensionless).
TARGETS = {
    "not_worse_slack": 1e-12,      # KS(recommended) <= KS(baseline) + this
    "gap_max": 0.01,               # KS(recommended) - KS(oracle)
    "collapse_max": 0.10,          # largest pairwise KS of the recovered total DOS
    "collapse_oracle_slack": 0.02,  # ... or within this of the oracle's, where it exceeds 0.10
    "exact_rtol": 1e-8,            # B = K: |xi/xi_true - 1| and every |d omega0|/omega0
}
BASELINE_DEFINITION = (
    "baseline xi = median over the level's underdamped modes (3rd-quadrant mirrors of listed "
    "modes left out) of xi_n = -2 Im(omega)/|omega|^2, the xi of the circle of Eq. 11 through "
    "each root; then analyze(level, xi=baseline): Eq. 18, the axis roots split at 2/xi, Eq. 25")
ORACLE_DEFINITION = (
    "oracle xi = the single xi minimising KS(total omega0 of analyze(level, xi=xi), true "
    "omega0): log grid of {n} points over [{lo:g}, {hi:g}] x the simulated xi plus every "
    "estimate of the level, refined by golden section in ln xi between the neighbours of each "
    "of the {k} best local minima (ties of the piecewise-constant KS broken by the "
    "Wasserstein-1 distance, then by closeness to the simulated xi)")


# --------------------------------------------------------------------------- distances


def get(d: Mapping[str, Any] | None, *keys: str) -> Any:
    """``d[k1][k2]...`` or None where a key is missing."""
    for k in keys:
        if not isinstance(d, Mapping):
            return None
        d = d.get(k)
    return d


def ks_statistic(a: np.ndarray, b: np.ndarray, *, rtol: float = 1e-9) -> float:
    """The statistic of :func:`invert.dos.ks_distance` (values within ``rtol`` equal), no p-value.

    scipy's exact p-value costs milliseconds on samples of a few hundred; the
    oracle scan needs only the distance, thousands of times.

    Parameters
    ----------
    a, b : array_like of float
        ω0 in rad/s (at least one value each).
    rtol : float
        Relative tolerance under which two values count as equal.

    Returns
    -------
    float
        sup |F_a − F_b| of the empirical distribution functions (0..1).
    """
    from invert.dos import _snap

    a = np.asarray(a, dtype=float).ravel()
    b = np.asarray(b, dtype=float).ravel()
    if a.size == 0 or b.size == 0:
        raise ValueError("ks_statistic needs at least one value in each sample")
    if rtol > 0:
        a, b = _snap(a, b, float(rtol))
    a, b = np.sort(a), np.sort(b)
    x = np.concatenate([a, b])
    fa = np.searchsorted(a, x, side="right") / a.size
    fb = np.searchsorted(b, x, side="right") / b.size
    return float(np.max(np.abs(fa - fb)))


def dos_distance(recovered: np.ndarray, true: np.ndarray) -> dict[str, Any]:
    """KS and L1 distances of a recovered set of ω0 to the true one.

    Parameters
    ----------
    recovered, true : array_like of float
        ω0 in rad/s (non-finite values are left out).

    Returns
    -------
    dict
        ``ks`` (0..1), ``pvalue`` (scipy.stats.ks_2samp), ``l1`` (0..2, the
        bins of :func:`simulate.validation.pipeline.l1_edges`), ``n_counted``; ks, pvalue
        and l1 are None when the recovered set is empty.
    """
    from invert.dos import ks_distance
    from simulate.validation.pipeline import l1_distance, l1_edges

    a = np.asarray(recovered, dtype=float).ravel()
    a = a[np.isfinite(a)]
    t = np.asarray(true, dtype=float).ravel()
    t = t[np.isfinite(t)]
    if a.size == 0 or t.size == 0:
        return {"ks": None, "pvalue": None, "l1": None, "n_counted": int(a.size)}
    ks, p = ks_distance(a, t)
    return {"ks": ks, "pvalue": p, "l1": l1_distance(a, t, l1_edges(t, a)),
            "n_counted": int(a.size)}


# --------------------------------------------------------------------------- single ξ


def _level_rows(table: pd.DataFrame) -> tuple[np.ndarray, np.ndarray]:
    """Masks of the counted-able underdamped and overdamped rows (mirrors left out)."""
    cls = table["class"].astype(str).to_numpy()
    partner = table["mode_flags"].astype(str).str.contains("partner").to_numpy()
    return (cls == "underdamped") & ~partner, (cls == "overdamped") & ~partner


def baseline_xi(table: pd.DataFrame) -> tuple[float | None, int]:
    """The median-ξ_n baseline ξ of one level (Eq. 11 through each underdamped root).

    Parameters
    ----------
    table : DataFrame
        One level's rows of :attr:`invert.analysis.Analysis.table` (``re``,
        ``im`` in rad/s, ``class``, ``flags``).

    Returns
    -------
    xi : float or None
        median of ξ_n = −2 Im ω/|ω|² over the underdamped rows that are not
        mirrors (``partner``), in s; None without such a row with ξ_n > 0.
    n : int
        The number of values in the median.
    """
    ud, _ = _level_rows(table)
    w = table["re"].to_numpy(float)[ud] + 1j * table["im"].to_numpy(float)[ud]
    xn = -2.0 * w.imag / np.abs(w) ** 2
    xn = xn[np.isfinite(xn) & (xn > 0)]
    if xn.size == 0:
        return None, 0
    return float(np.median(xn)), int(xn.size)


@dataclass(frozen=True)
class FixedXiOmega0:
    """The counted ω0 of one level as a function of a single ξ (analyze's fixed-ξ path).

    Attributes
    ----------
    underdamped : ndarray of float
        ω0 = |ω| of the underdamped modes (Eq. 18), rad/s; independent of ξ.
    axis : ndarray of float
        |ω| of the overdamped roots (mirrors left out), rad/s.
    """

    underdamped: np.ndarray
    axis: np.ndarray

    @classmethod
    def from_table(cls, table: pd.DataFrame) -> FixedXiOmega0:
        """From one level's rows of an :func:`invert.analysis.analyze` table."""
        ud, od = _level_rows(table)
        re, im = table["re"].to_numpy(float), table["im"].to_numpy(float)
        return cls(underdamped=np.hypot(re[ud], im[ud]), axis=np.hypot(re[od], im[od]))

    def __call__(self, xi: float) -> np.ndarray:
        """Counted ω0 (rad/s) at ξ (s): |ω| of the underdamped, Eq. 25 on the ``−`` roots.

        The branches as analyze splits them (:func:`invert.xi_heavy.split_axis`, rule
        ``auto``: by count when both roots of most pairs are listed, else at 2/ξ).
        """
        if not self.axis.size:
            return self.underdamped
        minus, _ = split_axis(self.axis, float(xi), "auto")
        w0 = omega0_overdamped(self.axis, None, float(xi), minus=minus)[0]
        return np.concatenate([self.underdamped, w0[minus]])


def _analyze_quiet(modes: Any, **kw: Any) -> Any:
    from invert.analysis import analyze

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return analyze(modes, **kw)


def _only(analysis: Any) -> Any:
    return next(iter(analysis.datasets.values()))


def _golden(f: Callable[[float], tuple], a: float, b: float, xatol: float) -> float:
    """Golden-section search for a minimum of ``f`` on [a, b] to the absolute ``xatol``.

    ``f`` returns tuples compared lexicographically (KS first, then its tie-breaks), so
    a plateau of the piecewise-constant KS does not stop the search.
    """
    inv = (math.sqrt(5.0) - 1.0) / 2.0
    c, d = b - inv * (b - a), a + inv * (b - a)
    fc, fd = f(c), f(d)
    for _ in range(200):
        if b - a <= xatol:
            break
        if fc <= fd:
            b, d, fd = d, c, fc
            c = b - inv * (b - a)
            fc = f(c)
        else:
            a, c, fc = c, d, fd
            d = a + inv * (b - a)
            fd = f(d)
    return 0.5 * (a + b)


def oracle_xi(omega0_of_xi: Callable[[float], np.ndarray], true: np.ndarray, xi_ref: float, *,
              span: tuple[float, float] = ORACLE_SPAN, n_grid: int = ORACLE_GRID,
              extra: Sequence[float] = (), xatol: float = ORACLE_XATOL) -> dict[str, Any]:
    """The single ξ whose recovered ω0 are nearest the truth in KS distance.

    Parameters
    ----------
    omega0_of_xi : callable
        ξ (s) → counted ω0 (rad/s) of the level.
    true : array_like of float
        True ω0 in rad/s.
    xi_ref : float
        The simulated ξ in s (centre of the grid, the last tie-break).
    span : (float, float)
        The grid's range in units of ``xi_ref`` (0 < lo < hi).
    n_grid : int
        Log-spaced grid points (≥ 3).
    extra : sequence of float
        More ξ (s) to evaluate (e.g. the estimates); non-finite or ≤ 0 are ignored.
    xatol : float
        Absolute tolerance in ln ξ of the refinement (golden section, ties of the
        piecewise-constant KS broken by the Wasserstein-1 distance, then by
        closeness to ``xi_ref``).

    Returns
    -------
    dict
        ``xi`` (s), ``ks``, ``w1_rel`` (Wasserstein-1 / median true ω0) at the
        best ξ found, ``n_evaluations``, ``at_edge`` (the best grid point is the
        first or last), ``xi_matters`` (False when every evaluation gave the same
        ω0 set size and KS: e.g. no overdamped root), ``grid`` (``xi_over_true``
        and ``ks`` of the grid points, for figures).
    """
    from scipy import stats

    if not (xi_ref > 0 and math.isfinite(xi_ref)):
        raise ValueError(f"xi_ref must be a finite number > 0 (s), got {xi_ref!r}")
    if not (0 < span[0] < span[1]):
        raise ValueError(f"span must be 0 < lo < hi, got {span!r}")
    if n_grid < 3:
        raise ValueError(f"n_grid must be >= 3, got {n_grid}")
    t = np.asarray(true, dtype=float).ravel()
    t = t[np.isfinite(t)]
    scale = float(np.median(t))
    log_ref = math.log(xi_ref)
    seen: dict[float, tuple[float, float, float]] = {}

    def score(log_xi: float) -> tuple[float, float, float]:
        if log_xi not in seen:
            w = np.asarray(omega0_of_xi(math.exp(log_xi)), dtype=float)
            w = w[np.isfinite(w)]
            if w.size == 0:
                seen[log_xi] = (1.0, math.inf, abs(log_xi - log_ref))
            else:
                seen[log_xi] = (ks_statistic(w, t),
                                float(stats.wasserstein_distance(w, t)) / scale,
                                abs(log_xi - log_ref))
        return seen[log_xi]

    grid = np.linspace(log_ref + math.log(span[0]), log_ref + math.log(span[1]), int(n_grid))
    grid_ks = [score(float(g))[0] for g in grid]
    for x in extra:
        if x is not None and math.isfinite(x) and x > 0:
            score(math.log(x))
    pts = np.array(sorted(seen))
    i_grid = int(np.argmin([seen[float(g)] for g in grid]))
    at_edge = i_grid in (0, grid.size - 1)
    # KS(ξ) is a noisy step function: refine the best few local minima, not only the best
    vals = [seen[float(v)] for v in pts]
    last = pts.size - 1
    local = [i for i in range(pts.size) if (i == 0 or vals[i] <= vals[i - 1])
             and (i == last or vals[i] <= vals[i + 1])]
    for i in sorted(local, key=lambda j: vals[j])[:REFINE_MINIMA]:
        lo, hi = pts[max(i - 1, 0)], pts[min(i + 1, pts.size - 1)]
        if hi > lo:
            _golden(score, float(lo), float(hi), float(xatol))
    best = min(seen, key=seen.get)
    vals = list(seen.values())
    matters = len({v[0] for v in vals}) > 1 or len({v[1] for v in vals}) > 1
    return {"xi": math.exp(best), "ks": seen[best][0], "w1_rel": seen[best][1],
            "n_evaluations": len(seen), "at_edge": bool(at_edge), "xi_matters": bool(matters),
            "grid": {"xi_over_true": np.exp(grid - log_ref).tolist(), "ks": grid_ks}}


# --------------------------------------------------------------------------- one level


def _entry(ds: Any, true: np.ndarray, xi_true: float) -> dict[str, Any]:
    est = ds.xi
    v = float(est.value)
    return {"estimator": str(est.estimator), "xi": v, "xi_over_true": v / xi_true,
            "ci95": [float(c) for c in est.ci95], **dos_distance(ds.omega0("total"), true)}


def _error(exc: BaseException) -> str:
    # an InputError's reason without its location: the file is a temporary path of the run
    text = getattr(exc, "reason", None) or str(exc)
    return f"{type(exc).__name__}: {' '.join(str(text).split())}"


def measure_level(modes: Any, true_omega0: np.ndarray, xi_true: float, *,
                  estimators: Sequence[str] | None = None, n_boot: int = 200, seed: int = 0,
                  oracle: Mapping[str, Any] | None = None
                  ) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """Every estimator, the baseline, the recommended ξ and the oracle on one damping level.

    Parameters
    ----------
    modes : invert.modes.ModeSet
        One level's measured modes (one dataset; ω in rad/s).
    true_omega0 : array_like of float
        The true nonzero undamped ω0 in rad/s.
    xi_true : float
        The simulated ξ in s.
    estimators : sequence of str, optional
        Estimator names; default every name of
        :data:`invert.analysis.ESTIMATOR_CHOICES` except "auto".
    n_boot, seed : int
        Bootstrap replicates and seed of the estimators' runs of ``analyze``.
    oracle : mapping, optional
        Keyword arguments of :func:`oracle_xi` (``span``, ``n_grid``, ``xatol``).

    Returns
    -------
    entry : dict
        ``estimators`` (name → ``estimator``, ``xi`` (s), ``xi_over_true``,
        ``ci95`` (s), ``ks``, ``pvalue``, ``l1``, ``n_counted``; or ``error``),
        ``recommended`` (the same for ``estimator="auto"``, with ``chosen``),
        ``baseline`` (``xi``, ``n_xi_n``, distances), ``oracle`` (``xi``, distances,
        the scan: :func:`oracle_xi` plus ``path``, ``check_max_rel_diff``),
        ``oracle_gap`` (KS(recommended) − KS(oracle)), ``seconds``.
    omega0 : dict
        ``recommended``, ``baseline``, ``oracle`` and each estimator that ran →
        the counted total ω0 (rad/s), for the collapse across levels.
    """
    from invert.analysis import ESTIMATOR_CHOICES

    t0 = time.perf_counter()
    true = np.asarray(true_omega0, dtype=float).ravel()
    names = [e for e in (ESTIMATOR_CHOICES if estimators is None else estimators) if e != "auto"]
    entry: dict[str, Any] = {"xi_true": float(xi_true), "estimators": {}}
    omega0: dict[str, np.ndarray] = {}
    for name in names:
        try:
            ds = _only(_analyze_quiet(modes, estimator=name, n_boot=int(n_boot), seed=seed))
        except Exception as exc:   # noqa: BLE001 - a new estimator may raise anything: record it
            entry["estimators"][name] = {"estimator": name, "error": _error(exc)}
            continue
        entry["estimators"][name] = _entry(ds, true, xi_true)
        omega0[name] = ds.omega0("total")
    try:
        ds = _only(_analyze_quiet(modes, estimator="auto", n_boot=int(n_boot), seed=seed))
        entry["recommended"] = {**_entry(ds, true, xi_true), "chosen": str(ds.xi.estimator)}
        omega0["recommended"] = ds.omega0("total")
    except Exception as exc:       # noqa: BLE001
        entry["recommended"] = {"estimator": "auto", "chosen": None, "error": _error(exc)}

    # one fixed-ξ run: the classes and partners of every row (they do not depend on ξ)
    ref = _only(_analyze_quiet(modes, xi=float(xi_true), n_boot=0))
    fast = FixedXiOmega0.from_table(ref.table)
    xb, nb = baseline_xi(ref.table)
    if xb is None:
        entry["baseline"] = {"xi": None, "n_xi_n": 0, "error": "no underdamped mode"}
    else:
        dsb = _only(_analyze_quiet(modes, xi=xb, n_boot=0))
        entry["baseline"] = {"xi": xb, "xi_over_true": xb / xi_true, "n_xi_n": nb,
                             **dos_distance(dsb.omega0("total"), true)}
        omega0["baseline"] = dsb.omega0("total")

    extra = [e.get("xi") for e in (*entry["estimators"].values(), entry["recommended"],
                                   entry["baseline"])]
    kw = dict(oracle or {})
    scan = oracle_xi(fast, true, xi_true, extra=extra, **kw)
    dso = _only(_analyze_quiet(modes, xi=scan["xi"], n_boot=0))
    w_slow = np.sort(dso.omega0("total"))
    w_fast = np.sort(fast(scan["xi"]))
    diff = (float(np.max(np.abs(w_fast - w_slow) / w_slow)) if w_fast.size == w_slow.size
            and w_slow.size else math.inf)
    path = "fast (FixedXiOmega0), checked against analyze at the oracle xi"
    if not diff <= 1e-12:           # analyze's single-ξ path is not the fast one: use it
        def slow(x: float) -> np.ndarray:
            return _only(_analyze_quiet(modes, xi=x, n_boot=0)).omega0("total")
        scan = oracle_xi(slow, true, xi_true, extra=extra, **kw)
        dso = _only(_analyze_quiet(modes, xi=scan["xi"], n_boot=0))
        path = f"analyze (the fast path differed by {diff:.3g} relative)"
    entry["oracle"] = {"xi": scan["xi"], "xi_over_true": scan["xi"] / xi_true,
                       **dos_distance(dso.omega0("total"), true),
                       "scan": {**{k: v for k, v in scan.items() if k not in ("xi", "ks")},
                                "path": path, "check_max_rel_diff": diff}}
    omega0["oracle"] = dso.omega0("total")
    ks_rec = entry["recommended"].get("ks")
    ks_or = entry["oracle"]["ks"]
    entry["oracle_gap"] = (ks_rec - ks_or) if ks_rec is not None and ks_or is not None else None
    for e in entry["estimators"].values():
        if e.get("ks") is not None and ks_or is not None:
            e["oracle_gap"] = e["ks"] - ks_or
    b = entry["baseline"].get("ks")
    entry["baseline"]["oracle_gap"] = (b - ks_or) if b is not None and ks_or is not None else None
    entry["seconds"] = time.perf_counter() - t0
    return entry, omega0


# --------------------------------------------------------------------------- all levels


def _collapse(omega0: Mapping[str, np.ndarray]) -> dict[str, Any] | None:
    from invert.dos import collapse

    c = collapse({k: v for k, v in omega0.items() if np.asarray(v).size})
    if c is None:
        return None
    return {"ks": c["ks"], "pvalue": c["pvalue"], "pair": c["pair"], "pairs": c["pairs"]}


def evaluate_targets(levels: Sequence[Mapping[str, Any]], collapse: Mapping[str, Any], *,
                     exact: Sequence[Mapping[str, Any]] | None = None) -> dict[str, Any]:
    """The targets of :data:`TARGETS`, per level and overall.

    Parameters
    ----------
    levels : sequence of dict
        Entries of :func:`measure_level` (with ``name``).
    collapse : dict
        ``recommended`` and ``oracle`` collapse entries (``ks`` or None).
    exact : sequence of dict, optional
        With B = K: per level ``name``, ``xi_rel_err``, ``omega0_max_rel_err``.

    Returns
    -------
    dict
        ``per_level`` (name → ``not_worse_than_baseline``, ``gap_ok``, and
        ``exact`` with B = K: bool or None where not measurable), ``overall``
        (the same over all levels), ``collapse`` (``pass``, ``criterion``:
        "absolute" or "within the slack of the oracle collapse", ``value``,
        ``oracle_value``, ``limit``), ``all_pass`` and ``limits`` (:data:`TARGETS`).
    """
    per: dict[str, dict[str, Any]] = {}
    for lv in levels:
        rec = get(lv, "recommended", "ks")
        base = get(lv, "baseline", "ks")
        gap = lv.get("oracle_gap")
        per[lv["name"]] = {
            "not_worse_than_baseline": (None if rec is None or base is None
                                        else bool(rec <= base + TARGETS["not_worse_slack"])),
            "gap_ok": None if gap is None else bool(gap <= TARGETS["gap_max"]),
        }
    if exact is not None:
        for e in exact:
            ok = [v for v in (e.get("xi_rel_err"), e.get("omega0_max_rel_err")) if v is not None]
            per.setdefault(e["name"], {})["exact"] = (
                bool(all(abs(v) <= TARGETS["exact_rtol"] for v in ok)) if ok else None)

    def all_of(key: str) -> bool | None:
        vals = [p.get(key) for p in per.values() if key in p]
        return None if not vals or any(v is None for v in vals) else bool(all(vals))

    overall = {k: all_of(k) for k in ("not_worse_than_baseline", "gap_ok")}
    if exact is not None:
        overall["exact"] = all_of("exact")
    rc = get(collapse, "recommended", "ks")
    oc = get(collapse, "oracle", "ks")
    limit = TARGETS["collapse_max"]
    if rc is None:
        col = {"pass": None, "criterion": None, "value": None, "oracle_value": oc,
               "limit": limit}
    elif oc is not None and oc > limit:
        lim2 = oc + TARGETS["collapse_oracle_slack"]
        col = {"pass": bool(rc <= limit or rc <= lim2),
               "criterion": "within the slack of the oracle collapse (the oracle exceeds the "
                            "absolute limit)", "value": rc, "oracle_value": oc, "limit": lim2}
    else:
        col = {"pass": bool(rc <= limit), "criterion": "absolute", "value": rc,
               "oracle_value": oc, "limit": limit}
    verdicts = [*overall.values(), col["pass"]]
    return {"per_level": per, "overall": overall, "collapse": col,
            "all_pass": None if any(v is None for v in verdicts) else bool(all(verdicts)),
            "limits": dict(TARGETS)}


def heavy_damping_measures(analysis: Any, levels: Mapping[str, float], true_omega0: np.ndarray,
                           *, n_boot: int = 200, seed: int = 0,
                           exact: Sequence[Mapping[str, Any]] | None = None,
                           oracle: Mapping[str, Any] | None = None,
                           progress: bool = False) -> dict[str, Any]:
    """All heavy-damping measurements of a validation run (``validation.json`` → ``heavy_damping``).

    Parameters
    ----------
    analysis : invert.analysis.Analysis
        The run's inversion (its datasets' modes are re-analysed level by level).
    levels : mapping of str to float
        Dataset name → simulated ξ in s (the levels to measure, in order).
    true_omega0 : array_like of float
        True nonzero undamped ω0 in rad/s.
    n_boot, seed : int
        Of the estimators' runs of ``analyze``.
    exact : sequence of dict, optional
        With B = K: the per-level exactness numbers for the targets
        (:func:`evaluate_targets`).
    oracle : mapping, optional
        Keyword arguments of :func:`oracle_xi`.
    progress : bool
        A tqdm bar over the levels.

    Returns
    -------
    dict
        ``definitions``, ``estimators`` (the names measured), ``levels`` (one
        :func:`measure_level` entry per level, with ``name`` and
        ``two_pi_xi_ms``), ``collapse`` (``recommended``, ``baseline``,
        ``oracle``, ``estimators`` → largest pairwise KS, p-value, pair),
        ``targets`` (:func:`evaluate_targets`), ``seconds``.
    """
    from tqdm.auto import tqdm

    from invert.analysis import ESTIMATOR_CHOICES

    t0 = time.perf_counter()
    names = [e for e in ESTIMATOR_CHOICES if e != "auto"]
    out_levels: list[dict[str, Any]] = []
    w0: dict[str, dict[str, np.ndarray]] = {}
    for name, xi in tqdm(list(levels.items()), desc="estimators vs oracle", unit="level",
                         disable=not progress):
        entry, om = measure_level(analysis.datasets[name].modes, true_omega0, float(xi),
                                  estimators=names, n_boot=n_boot, seed=seed, oracle=oracle)
        out_levels.append({"name": name, "two_pi_xi_ms": 2e3 * math.pi * float(xi), **entry})
        w0[name] = om
    col: dict[str, Any] = {}
    for key in ("recommended", "baseline", "oracle"):
        col[key] = _collapse({lv: om[key] for lv, om in w0.items() if key in om})
    col["estimators"] = {e: _collapse({lv: om[e] for lv, om in w0.items() if e in om})
                         for e in names}
    o = dict(oracle or {})
    span = o.get("span", ORACLE_SPAN)
    return {
        "definitions": {
            "distances": "KS and L1 (simulate.validation.pipeline.l1_distance) of the counted "
                         "total omega0 "
                         "of each method against every true nonzero omega0",
            "estimators": "analyze(level, estimator=name) for every name of "
                          "invert.analysis.ESTIMATOR_CHOICES except 'auto' (an estimator that "
                          "raises is listed with the error)",
            "recommended": "analyze(level, estimator='auto'): its chosen estimator",
            "baseline": BASELINE_DEFINITION,
            "oracle": ORACLE_DEFINITION.format(n=o.get("n_grid", ORACLE_GRID), lo=span[0],
                                               hi=span[1], k=REFINE_MINIMA),
            "oracle_gap": "KS(recommended) - KS(oracle); also given per estimator and for the "
                          "baseline",
            "collapse": "largest pairwise KS distance between the levels' recovered total "
                        "omega0 (invert.dos.collapse), with its p-value",
        },
        "estimators": names,
        "levels": out_levels,
        "collapse": col,
        "targets": evaluate_targets(out_levels, col, exact=exact),
        "seconds": time.perf_counter() - t0,
    }


def exact_numbers(datasets: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Per level ξ̂/ξ − 1 and the largest matched |Δω0|/ω0 (for the B = K target).

    Parameters
    ----------
    datasets : sequence of dict
        ``validation.json`` dataset entries (``xi.rel_err``, ``omega0``).

    Returns
    -------
    list of dict
        ``name``, ``xi_rel_err``, ``omega0_max_rel_err`` (None where no mode).
    """
    out = []
    for d in datasets:
        m = [get(d, "omega0", part, "matched", "max_abs") for part in ("underdamped",
                                                                       "overdamped")]
        m = [v for v in m if v is not None]
        out.append({"name": d["name"], "xi_rel_err": get(d, "xi", "rel_err"),
                    "omega0_max_rel_err": max(m) if m else None})
    return out


# --------------------------------------------------------------------------- tables, report


def level_rows(heavy: Mapping[str, Any]) -> pd.DataFrame:
    """One row per level and method (``heavy_damping.csv``).

    Columns: ``dataset``, ``two_pi_xi_ms``, ``method`` (an estimator name,
    ``baseline`` or ``oracle``), ``recommended`` (the estimator "auto" chose),
    ``xi`` (s), ``xi_over_true``, ``ks``, ``pvalue``, ``l1``, ``n_counted``,
    ``oracle_gap``, ``error``.
    """
    rows = []
    for lv in heavy["levels"]:
        chosen = get(lv, "recommended", "chosen")
        items = [*lv["estimators"].items(), ("baseline", lv["baseline"]),
                 ("oracle", lv["oracle"])]
        extra = chosen is not None and chosen not in lv["estimators"]
        if extra:
            items.insert(0, (f"auto ({chosen})", lv["recommended"]))
        for k, (method, e) in enumerate(items):
            rec = method == chosen or (extra and k == 0)
            rows.append({"dataset": lv["name"], "two_pi_xi_ms": lv["two_pi_xi_ms"],
                         "method": method, "recommended": rec,
                         "xi": e.get("xi"), "xi_over_true": e.get("xi_over_true"),
                         "ks": e.get("ks"), "pvalue": e.get("pvalue"), "l1": e.get("l1"),
                         "n_counted": e.get("n_counted"),
                         "oracle_gap": lv.get("oracle_gap") if rec else e.get("oracle_gap"),
                         "error": e.get("error") or ""})
    return pd.DataFrame(rows, columns=["dataset", "two_pi_xi_ms", "method", "recommended", "xi",
                                       "xi_over_true", "ks", "pvalue", "l1", "n_counted",
                                       "oracle_gap", "error"])


def _pf(x: bool | None) -> str:
    return "–" if x is None else ("pass" if x else "FAIL")


HEAVY_TEXT = (
    "How good is the ξ each estimator gives for the undamped DOS, measured against the best "
    "any single ξ can do? At heavy damping the total DOS depends on ξ through the split of "
    "the axis roots at 2/ξ (Eq. 24) and Eq. 25. Per level: KS and L1 of the recovered total "
    "ω0 against the true ω0 for every estimator (`analyze(estimator=name)`), the plain "
    "baseline (ξ = median of the underdamped modes' ξ_n = −2 Im ω/|ω|², the circle of Eq. 11 "
    "through each root) and the oracle (the single ξ minimising the KS against the truth, "
    "which only a validation run knows). ξ̂ as 2πξ̂ in ms and as ξ̂/ξ of the simulated ξ; "
    "oracle gap = KS − KS(oracle); *recommended*: the estimator `auto` chose.")


def report_blocks(heavy: Mapping[str, Any]) -> list[tuple]:
    """The heavy-damping section of ``validation.md``/``.html`` (blocks of report_validate).

    Parameters
    ----------
    heavy : dict
        ``validation.json`` → ``heavy_damping``.

    Returns
    -------
    list of tuple
        ``("h2", text)``, ``("p", text)``, ``("table", header, rows)``, ``("list", items)``.
    """
    from invert.common.render import fmt

    def n(x: Any, d: int = 3) -> str:
        return "–" if x is None else fmt(x, d)

    ms = 2e3 * math.pi
    tg = heavy.get("targets") or {}
    per = tg.get("per_level") or {}
    out: list[tuple] = [("h2", "Heavy damping: every ξ estimator against the best single ξ"),
                        ("p", HEAVY_TEXT)]
    header = ["method", "2πξ̂ (ms)", "ξ̂/ξ", "KS", "L1", "counted", "oracle gap"]
    summary = []
    for lv in heavy["levels"]:
        chosen = get(lv, "recommended", "chosen")
        rows = []
        items = list(lv["estimators"].items())
        if chosen is not None and chosen not in lv["estimators"]:
            items.insert(0, (f"auto → {chosen}", lv["recommended"]))
        for name, e in items:
            label = f"{name} (recommended)" if name == chosen else name
            if e.get("error"):
                rows.append([label, "–", "–", "–", "–", "–", f"not run: {e['error']}"])
                continue
            rows.append([label, n(e["xi"] * ms, 4), n(e["xi_over_true"]), n(e["ks"]),
                         n(e["l1"]), str(e["n_counted"]), n(e.get("oracle_gap"))])
        b, o = lv["baseline"], lv["oracle"]
        rows.append(["baseline: median ξ_n",
                     "–" if b.get("xi") is None else n(b["xi"] * ms, 4),
                     n(b.get("xi_over_true")), n(b.get("ks")), n(b.get("l1")),
                     str(b.get("n_counted", "–")), n(b.get("oracle_gap"))])
        note = "" if get(o, "scan", "xi_matters") else " (ξ does not change the DOS here)"
        rows.append([f"oracle: best single ξ{note}", n(o["xi"] * ms, 4), n(o["xi_over_true"]),
                     n(o["ks"]), n(o["l1"]), str(o["n_counted"]), "0"])
        v = per.get(lv["name"], {})
        out += [("p", f"2πξ = {n(lv['two_pi_xi_ms'], 4)} ms (`{lv['name']}`): oracle gap of "
                      f"the recommended {n(lv.get('oracle_gap'))}; not worse than the baseline: "
                      f"{_pf(v.get('not_worse_than_baseline'))}; gap ≤ "
                      f"{TARGETS['gap_max']:g}: {_pf(v.get('gap_ok'))}"
                      + (f"; exact (B = K): {_pf(v.get('exact'))}" if "exact" in v else "")
                      + "."),
                ("table", header, rows)]
        rec = lv["recommended"]
        summary.append([n(lv["two_pi_xi_ms"], 4), f"{n(rec.get('ks'))} ({chosen})",
                        n(b.get("ks")), n(o["ks"]), n(lv.get("oracle_gap")),
                        _pf(v.get("not_worse_than_baseline")), _pf(v.get("gap_ok"))])
    out += [("p", "All levels:"),
            ("table", ["2πξ (ms)", "KS recommended", "KS baseline", "KS oracle", "gap",
                       "≤ baseline", f"gap ≤ {TARGETS['gap_max']:g}"], summary)]
    col = heavy.get("collapse") or {}
    crow = []
    for key, label in (("recommended", "recommended"), ("baseline", "baseline"),
                       ("oracle", "oracle ξ per level")):
        c = col.get(key)
        crow.append([label, n(get(c, "ks")), n(get(c, "pvalue"), 2),
                     " / ".join(get(c, "pair") or [])])
    for e, c in (col.get("estimators") or {}).items():
        crow.append([e, n(get(c, "ks")), n(get(c, "pvalue"), 2), " / ".join(get(c, "pair") or [])])
    out += [("p", "Collapse of the recovered total DOS across the levels (Fig. 4): largest "
                  "pairwise KS distance and its p-value."),
            ("table", ["ξ of each level", "largest pairwise KS", "p-value", "pair"], crow)]
    c = tg.get("collapse") or {}
    ov = tg.get("overall") or {}
    items = [f"recommended never worse than the baseline: {_pf(ov.get('not_worse_than_baseline'))}",
             f"oracle gap ≤ {TARGETS['gap_max']:g} at every level: {_pf(ov.get('gap_ok'))}",
             f"collapse {n(c.get('value'))} ≤ {n(c.get('limit'))} ({c.get('criterion')}; oracle "
             f"collapse {n(c.get('oracle_value'))}): {_pf(c.get('pass'))}"]
    if "exact" in ov:
        items.append(f"B = K: ξ̂ and every ω0 exact to 1e-8 (relative): "
                     f"{_pf(ov.get('exact'))}")
    out += [("p", f"Targets (all: {_pf(tg.get('all_pass'))}):"), ("list", items)]
    return out
