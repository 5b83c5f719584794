"""``granular-dos validate``: simulate → measured-frequencies CSV → invert → compare with the truth.

A validation run of the whole method of Johnson, Hu & Makse, Phys. Rev. E 91,
062208 (2015), on synthetic data whose answer is known:

1. a packing of frictionless Hertz spheres under gravity (Sec. III, Eqs. 19-20)
   is settled (:func:`simulate.packing.settle.settle`) or loaded;
2. the spectrum stage (:mod:`simulate.cli.spectrum`, the same code as
   ``granular-dos simulate spectrum``) builds K (Eq. 21) and B (Eq. 22, or
   B = K), solves Eq. 23 at every ξ and WRITES the measured-frequencies CSVs a
   user would bring, with the truth beside them (``truth.csv``: ω0 and
   ΔB̃_nn of Eq. 15 per undamped mode; ``roots_xiK.csv``: which undamped mode
   each listed root belongs to);
3. those CSV files are READ back with :func:`invert.io.read_modes` and inverted
   with :func:`invert.analysis.analyze` (ξ from the circle of Eq. 11, ω0 from
   Eqs. 18 and 25, ΔB̃_nn from Eq. 17, the DOS of Figs. 2-4);
4. the result is compared with the truth, per damping level:

   * ξ: the recovered ξ against the simulated one. With Eq. 22 damping the
     circle's ξ is an effective one: to first order (Eq. 6) each mode lies on
     the circle of ξ_n = ξ B̃_nn/ω_n0², so the run also reports the
     distribution of these true ξ_n (all modes, and the modes underdamped at
     that ξ: median, p05/p16/p84/p95), the same estimator run on the
     first-order roots (ξ_eff), and checks that the 95 % interval of ξ̂
     overlaps the p16–p84 band and contains ξ_eff. With B = K (Eq. 8) ξ must
     be recovered to rounding;
   * ω0 per mode, matched through the root ↔ mode map of the spectrum stage
     (eigenvector overlap) and, independent of that map, by sorting within
     each class; median and largest relative errors for underdamped (Eq. 18,
     error O(ΔB²)) and overdamped (Eq. 25, error O(ΔB)) modes apart;
   * ΔB̃_nn deduced (Eq. 17) against the true ẽ_n0ᵀ ΔB̃ ẽ_n0 (Eq. 15):
     correlation and errors relative to ω_n0²;
   * the DOS: KS and L1 distances (L1 of the normalised histograms on common
     bins: 0 same, 2 disjoint) of each level's counted ω0 to the true ω0, in
     total and per class (true class: both damped roots of the mode, through
     the root ↔ mode map), and the largest pairwise KS distance between levels
     (the collapse of Fig. 4);
   * ΔB̃_nn against the truth re-expressed at ξ̂: RMS error, and the fractions
     of deduced and of true values inside the bounds of Fig. 6 at ξ̂;
   * counts: zero modes are left out of the CSVs; each undamped mode must be
     counted once (one ``−`` root per overdamped pair);
   * heavy damping (:mod:`simulate.validation.heavy_damping`, ``heavy_damping`` in
     validation.json, ``heavy_damping.csv``): KS and L1 of the total DOS for
     every ξ estimator, the median-ξ_n baseline and the best single ξ (oracle),
     the oracle gap, the collapse across levels and the targets, pass/fail.

5. ``validation.json`` (numbers, SI), ``validation.md`` and the self-contained
   ``validation.html`` (the same tables for people, kHz and 2πξ in ms;
   :mod:`simulate.validation.report`) and the paper's Figs. 1-6 redrawn from the
   inverted data plus two truth-comparison figures
   (:mod:`simulate.plots.validation`); with ``--paper`` the paper's claims
   beside ours and the animation (:mod:`simulate.validation.paper`). ``--packings K``
   or ``--scheduler`` run an ensemble instead (:mod:`simulate.validation.ensemble`).

Output folder (built in a temporary folder beside ``--out``, then renamed)::

    validation.json  validation.md  validation.html  comparison.csv  heavy_damping.csv
    fig1_complex_plane.png ... fig6_deviation.png  fig_truth.png  fig_degradation.png
    animation.gif (--paper)
    packing/    packing.npz, packing.json (when settled here; truth.json names it
                relative, ../packing)
    spectrum/   K.npz, B.npz, frequencies_xiK.csv, roots_xiK.csv, truth.csv, truth.json
    inversion/  modes.csv, dos.csv (the inversion's per-mode table and DOS)

Exit status 0 on success, 2 on bad input (one line on stderr), 1 when the
packing does not converge.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from invert.common.files import file_sha256
from invert.common.output import check_out, interruptible, one_line_usage_errors, publish
from invert.common.text import error_line
from invert.deviation import DOUBT_THRESHOLD
from simulate.validation.heavy_damping import exact_numbers, heavy_damping_measures, level_rows
from simulate.validation.poles import check_poles_args, poles_stage
from simulate.validation.report import render_html, render_markdown

PROG = "granular-dos validate"
#: The command recorded in the output folder's marker (:mod:`invert.common.output`).
COMMAND = "validate"
SCHEMA = "granular-dos/validation/1"
#: The paper's damping levels 2πξ in ms: 0.0008, 0.008, 0.08 (Fig. 6a) and 0.4 (Fig. 5)
#: are quoted; "a factor of 2000" overall fixes the largest at 1.6; 0.8 is our choice.
PAPER_TWO_PI_XI_MS = (0.0008, 0.008, 0.08, 0.4, 0.8, 1.6)
#: A root ↔ mode match with a squared eigenvector overlap below this is called unreliable.
RELIABLE_OVERLAP = 0.5
CSV_UNITS = ("kHz", "Hz", "MHz", "rad/s")


# --------------------------------------------------------------------------- statistics


def error_stats(rel: np.ndarray) -> dict[str, Any]:
    """Summary of relative errors.

    Parameters
    ----------
    rel : array_like of float
        Signed relative errors (dimensionless); NaN entries are ignored.

    Returns
    -------
    dict
        ``n``, ``median_abs``, ``max_abs``, ``rms``, ``median`` (signed); None
        values when there is no finite entry.
    """
    r = np.asarray(rel, dtype=float).ravel()
    r = r[np.isfinite(r)]
    if r.size == 0:
        return {"n": 0, "median_abs": None, "max_abs": None, "rms": None, "median": None}
    a = np.abs(r)
    return {"n": int(r.size), "median_abs": float(np.median(a)), "max_abs": float(a.max()),
            "rms": float(np.sqrt(np.mean(r * r))), "median": float(np.median(r))}


def sorted_relative_errors(recovered: np.ndarray, true: np.ndarray) -> np.ndarray:
    """Relative errors after sorting both sets (rank matching, no mode map needed).

    Parameters
    ----------
    recovered, true : array_like of float
        ω0 in rad/s, the same number of each.

    Returns
    -------
    ndarray of float
        (sort(recovered) − sort(true)) / sort(true).

    Raises
    ------
    ValueError
        If the sizes differ.
    """
    a = np.sort(np.asarray(recovered, dtype=float).ravel())
    b = np.sort(np.asarray(true, dtype=float).ravel())
    if a.size != b.size:
        raise ValueError(f"sorted comparison needs equal sizes, got {a.size} and {b.size}")
    return (a - b) / b


def deviation_stats(db: np.ndarray, db_true: np.ndarray, omega0_true: np.ndarray
                    ) -> dict[str, Any]:
    """Deduced ΔB̃_nn (Eq. 17) against the true ΔB̃_nn (Eq. 15).

    Parameters
    ----------
    db, db_true : array_like of float
        Deduced and true ΔB̃_nn in (rad/s)² (pairs with a NaN are ignored).
    omega0_true : array_like of float
        True ω_n0 in rad/s (the scale: errors are given relative to ω_n0²).

    Returns
    -------
    dict
        ``n``; ``pearson`` and ``spearman`` correlation (None when either side
        is constant); ``slope`` of the least-squares line db = slope · db_true
        through the origin; ``median_abs_err_rel``, ``max_abs_err_rel`` and
        ``rms_err_rel`` of |db − db_true|/ω0²; ``median_abs_true_rel`` of |db_true|/ω0² and
        ``median_abs_rel`` of |db|/ω0² (the sizes compared).
    """
    from scipy import stats

    d = np.asarray(db, dtype=float).ravel()
    t = np.asarray(db_true, dtype=float).ravel()
    w2 = np.asarray(omega0_true, dtype=float).ravel() ** 2
    ok = np.isfinite(d) & np.isfinite(t) & np.isfinite(w2) & (w2 > 0)
    d, t, w2 = d[ok], t[ok], w2[ok]
    out: dict[str, Any] = {"n": int(d.size), "pearson": None, "spearman": None, "slope": None,
                           "median_abs_err_rel": None, "max_abs_err_rel": None,
                           "rms_err_rel": None,
                           "median_abs_true_rel": None, "median_abs_rel": None}
    if d.size == 0:
        return out
    err = np.abs(d - t) / w2
    out.update(median_abs_err_rel=float(np.median(err)), max_abs_err_rel=float(err.max()),
               rms_err_rel=float(np.sqrt(np.mean(err * err))),
               median_abs_true_rel=float(np.median(np.abs(t) / w2)),
               median_abs_rel=float(np.median(np.abs(d) / w2)))
    tt = float(t @ t)
    if tt > 0:
        out["slope"] = float(d @ t / tt)
    # correlation only where both sides vary beyond rounding (B = K gives ΔB̃ ~ 1e-16 ω0²)
    scale = float(np.median(w2))
    if d.size >= 3 and np.std(t) > 1e-12 * scale and np.std(d) > 1e-12 * scale:
        out["pearson"] = float(np.corrcoef(d, t)[0, 1])
        out["spearman"] = float(stats.spearmanr(d, t).statistic)
    return out


def first_order_xi(omega0: np.ndarray, b_nn: np.ndarray, xi: float, estimator: str
                   ) -> tuple[float | None, float | None]:
    """The circle's ξ that first-order theory predicts (Eq. 6) for the given modes.

    To first order in ξ each mode sits at ω_n ≈ ω_n0 − iξB̃_nn/2 (Eq. 6), on the
    circle of ξ_n = ξ B̃_nn/ω_n0². The same estimator the inversion used is run
    on those predicted roots, so that its weighting and outlier rejection are
    the same as for the measured ones.

    Parameters
    ----------
    omega0 : array_like of float
        True ω_n0 in rad/s of the modes that entered the circle fit.
    b_nn : array_like of float
        Their true B̃_nn in (rad/s)².
    xi : float
        The simulated ξ in s.
    estimator : str
        ``wls``, ``robust``, ``bootstrap`` (run as ``wls``) or ``fixed`` (no fit).

    Returns
    -------
    same_estimator, median : float or None
        ξ in s from the estimator on the first-order roots, and ξ · median(B̃_nn/ω_n0²);
        None with too few usable modes.
    """
    from invert import xi as circle

    w = np.asarray(omega0, dtype=float)
    b = np.asarray(b_nn, dtype=float)
    ok = np.isfinite(w) & np.isfinite(b) & (w > 0) & (b > 0)
    w, b = w[ok], b[ok]
    if w.size < circle.MIN_MODES["xi"]:
        return None, None
    median = float(xi * np.median(b / w ** 2))
    roots = w - 0.5j * xi * b
    fit = circle.fit_xi_robust if estimator == "robust" else circle.fit_xi_wls
    if estimator == "fixed":
        return None, median
    try:
        return float(fit(roots).value), median
    except ValueError:
        return None, median


PER_MODE_XI_DEFINITION = (
    "xi_n = xi * B_nn / omega_n0^2 over the true nonzero undamped modes (B_nn = e_n0^T B~ e_n0 "
    "of truth.csv): to first order (Eq. 6) mode n lies on the circle of Eq. 11 with xi_n; the "
    "simulated xi only scales B. A circle estimate can honestly be compared with the spread "
    "of xi_n (p16-p84), not with the simulated xi alone.")
#: Number of DOS bins for the L1 distance: ceil(sqrt(n_true)) clipped to this range.
L1_BINS = (5, 40)


def per_mode_xi_stats(xi: float, omega0: np.ndarray, b_nn: np.ndarray) -> dict[str, Any]:
    """Distribution of the true per-mode ξ_n = ξ B̃_nn / ω_n0² (Eq. 6).

    Parameters
    ----------
    xi : float
        The simulated ξ in s (the factor that scales B).
    omega0 : array_like of float
        True ω_n0 in rad/s.
    b_nn : array_like of float
        True B̃_nn = ẽ_n0ᵀ B̃ ẽ_n0 in (rad/s)², same length.

    Returns
    -------
    dict
        ``definition`` (text), ``n``, and in s: ``mean``, ``median``, ``p05``,
        ``p16``, ``p84``, ``p95`` (linear-interpolated percentiles); None values
        when no mode is given. Entries with a non-finite value or ω_n0 ≤ 0 are
        left out.
    """
    w = np.asarray(omega0, dtype=float).ravel()
    b = np.asarray(b_nn, dtype=float).ravel()
    if w.shape != b.shape:
        raise ValueError(f"omega0 and b_nn differ in length: {w.size} and {b.size}")
    ok = np.isfinite(w) & np.isfinite(b) & (w > 0)
    x = float(xi) * b[ok] / w[ok] ** 2
    out: dict[str, Any] = {"definition": PER_MODE_XI_DEFINITION, "n": int(x.size)}
    keys = ("mean", "median", "p05", "p16", "p84", "p95")
    if x.size == 0:
        return {**out, **dict.fromkeys(keys)}
    q = np.percentile(x, [50, 5, 16, 84, 95])
    return {**out, "mean": float(x.mean()), "median": float(q[0]), "p05": float(q[1]),
            "p16": float(q[2]), "p84": float(q[3]), "p95": float(q[4])}


def l1_distance(a: np.ndarray, b: np.ndarray, edges: np.ndarray) -> float:
    """L1 distance between the normalised histograms of two sets on common bins.

    L1 = Σ_k |h_a,k − h_b,k| Δω_k with h = count/(n Δω) the normalised density,
    i.e. Σ_k |c_a,k/n_a − c_b,k/n_b|: 0 for the same distribution on these bins,
    2 for sets that share no bin.

    Parameters
    ----------
    a, b : array_like of float
        The two sets (e.g. ω0 in rad/s), at least one value each.
    edges : array_like of float
        Strictly increasing bin edges, same unit; they must cover every value
        (the last bin is closed).

    Returns
    -------
    float
        Dimensionless, in [0, 2].

    Raises
    ------
    ValueError
        An empty set, non-finite values, bad edges, or a value outside the edges.
    """
    e = np.asarray(edges, dtype=float).ravel()
    if e.size < 2 or not np.all(np.isfinite(e)) or np.any(np.diff(e) <= 0):
        raise ValueError("edges must be at least two finite, strictly increasing values")
    hs = []
    for name, v in (("a", a), ("b", b)):
        x = np.asarray(v, dtype=float).ravel()
        if x.size == 0:
            raise ValueError(f"l1_distance: set {name} is empty")
        if not np.all(np.isfinite(x)):
            raise ValueError(f"l1_distance: set {name} has non-finite values")
        if x.min() < e[0] or x.max() > e[-1]:
            raise ValueError(f"l1_distance: set {name} has values outside the edges "
                             f"[{e[0]!r}, {e[-1]!r}]")
        hs.append(np.histogram(x, e)[0] / x.size)
    return float(np.abs(hs[0] - hs[1]).sum())


def l1_edges(omega0_true: np.ndarray, *others: np.ndarray, n_bins: int | None = None
             ) -> np.ndarray:
    """Common DOS bins for the L1 distance: equal widths set by the truth.

    ``n_bins`` bins of equal width Δω from 0 to 1.02 max(ω0_true); extended with
    bins of the same width to cover the other sets up to twice that range, and
    one last, wider bin beyond (Eq. 25 can overshoot far at large ξ). Where a
    value falls beyond does not change the L1 distance's meaning: it is a sum
    over bins of differences in probability.

    Parameters
    ----------
    omega0_true : array_like of float
        True ω0 in rad/s (positive, at least one).
    *others : array_like of float
        Other sets (rad/s) that must fall inside the edges; non-finite values
        are ignored.
    n_bins : int, optional
        Bins over the true range; default ceil(sqrt(n_true)) clipped to
        :data:`L1_BINS`.

    Returns
    -------
    ndarray of float
        Edges in rad/s.
    """
    t = np.asarray(omega0_true, dtype=float).ravel()
    t = t[np.isfinite(t)]
    if t.size == 0 or t.max() <= 0:
        raise ValueError("l1_edges needs at least one positive true omega0")
    if n_bins is None:
        n_bins = int(np.clip(math.ceil(math.sqrt(t.size)), *L1_BINS))
    if n_bins < 1:
        raise ValueError(f"n_bins must be >= 1, got {n_bins}")
    top = 1.02 * float(t.max())
    width = top / n_bins
    rest = [np.asarray(o, dtype=float).ravel() for o in others]
    rest = [o[np.isfinite(o)] for o in rest]
    reach = max([top] + [float(o.max()) for o in rest if o.size])
    lowest = min([0.0] + [float(o.min()) for o in rest if o.size])
    if lowest < 0:
        raise ValueError("l1_edges: the other sets must hold omega0 >= 0")
    n = n_bins + max(0, math.ceil((min(reach, 2.0 * top) - top) / width - 1e-9))
    edges = np.arange(n + 1) * width
    if reach > edges[-1]:
        edges = np.append(edges, reach * (1 + 1e-12))
    return edges


def true_classes(roots: pd.DataFrame) -> pd.Series:
    """The class of every undamped mode at one ξ, from the spectrum stage's roots table.

    Each nonzero undamped mode owns two damped roots (a ± underdamped pair or
    two overdamped roots on the −Im axis), assigned by eigenvector overlap.

    Parameters
    ----------
    roots : DataFrame
        ``roots_xiK.csv``: ``class`` of every one of the 6N roots
        (``underdamped``, ``overdamped``, ``zero``) and ``mode`` (−1: none).

    Returns
    -------
    Series of str
        Indexed by mode: ``underdamped`` or ``overdamped`` when every root
        assigned to the mode has that class, ``mixed`` otherwise.
    """
    r = roots.loc[roots["mode"].to_numpy() >= 0, ["mode", "class"]]
    if r.empty:
        return pd.Series([], dtype=object, name="class")
    g = r.groupby("mode")["class"].agg(lambda c: c.iloc[0] if c.nunique() == 1 else "mixed")
    g.name = "class"
    return g.astype(object)


def bounds_fraction(db: np.ndarray, omega0: np.ndarray, xi: float) -> float | None:
    """Fraction of ΔB̃_nn values inside the bounds of Fig. 6 at ξ.

    Parameters
    ----------
    db : array_like of float
        ΔB̃_nn in (rad/s)²; non-finite entries are left out.
    omega0 : array_like of float
        The ω0 (rad/s) at which each value's bounds are taken.
    xi : float
        ξ in s of the bounds (:func:`invert.deviation.delta_b_bounds`).

    Returns
    -------
    float or None
        lo ≤ ΔB̃ ≤ hi counted as inside; a mode with ξω0 > 2 (no bound: it
        cannot be underdamped) counts as outside. None when no value is given.
    """
    from invert.deviation import delta_b_bounds

    d = np.asarray(db, dtype=float).ravel()
    w = np.asarray(omega0, dtype=float).ravel()
    ok = np.isfinite(d) & np.isfinite(w)
    if not ok.any():
        return None
    lo, hi = delta_b_bounds(w[ok], float(xi))
    inside = (d[ok] >= lo) & (d[ok] <= hi)          # False where the bounds are NaN
    return float(np.mean(inside))


def dos_comparison(recovered: dict[str, np.ndarray], true: dict[str, np.ndarray],
                   edges: np.ndarray) -> dict[str, Any]:
    """KS and L1 distances of recovered against true ω0, in total and per class.

    Parameters
    ----------
    recovered, true : dict
        ``total``, ``underdamped``, ``overdamped`` → ω0 in rad/s.
    edges : ndarray
        Common bins (rad/s) covering every value (:func:`l1_edges`).

    Returns
    -------
    dict
        ``ks_total_vs_truth``, ``pvalue``, ``l1_total_vs_truth``,
        ``ks_underdamped``, ``l1_underdamped``, ``ks_overdamped``,
        ``l1_overdamped`` (None when either side of a part is empty),
        ``n`` ({part: {"recovered", "true"}}), ``bins`` (edges, rad/s).
    """
    from invert.dos import ks_distance

    out: dict[str, Any] = {}
    counts = {}
    for part in ("total", "underdamped", "overdamped"):
        a = np.asarray(recovered.get(part, []), dtype=float)
        b = np.asarray(true.get(part, []), dtype=float)
        counts[part] = {"recovered": int(a.size), "true": int(b.size)}
        ks = l1 = p = None
        if a.size and b.size:
            ks, p = ks_distance(a, b)
            l1 = l1_distance(a, b, edges)
        key = "total_vs_truth" if part == "total" else part
        out[f"ks_{key}"], out[f"l1_{key}"] = ks, l1
        if part == "total":
            out["pvalue"] = p
    out["n"] = counts
    out["bins"] = [float(x) for x in edges]
    return out


#: Relative slack of the interval checks of :func:`xi_claims`: rounding and the ξ fits'
#: convergence (ξ̂ is recovered to ~1e-10 under B = K, where the band has zero width).
CLAIM_RTOL = 1e-8


def _overlaps(a: Sequence[float], lo: float | None, hi: float | None) -> bool | None:
    if lo is None or hi is None or not np.all(np.isfinite([a[0], a[1], lo, hi])):
        return None
    slack = CLAIM_RTOL * max(abs(a[0]), abs(a[1]), abs(lo), abs(hi))
    return bool(a[0] <= hi + slack and lo <= a[1] + slack)


def xi_claims(xi_entry: dict[str, Any]) -> dict[str, bool | None]:
    """The two statements the report makes about the recovered ξ, checked.

    Parameters
    ----------
    xi_entry : dict
        A dataset's ``xi`` entry (``ci95``, ``first_order_effective``,
        ``per_mode_true_underdamped`` in s).

    Returns
    -------
    dict
        ``ci95_overlaps_band``: the 95 % interval of ξ̂ overlaps the p16–p84
        band of the true ξ_n of the modes underdamped at that ξ (None without
        such modes); ``ci95_contains_first_order``: it contains the
        first-order effective ξ (None where first order is not claimed). Both
        with a relative slack of :data:`CLAIM_RTOL`.
    """
    ci = xi_entry["ci95"]
    band = xi_entry.get("per_mode_true_underdamped") or {}
    fo = xi_entry.get("first_order_effective")
    return {"ci95_overlaps_band": _overlaps(ci, band.get("p16"), band.get("p84")),
            "ci95_contains_first_order": _overlaps(ci, fo, fo)}


# --------------------------------------------------------------------------- per dataset


@dataclass(frozen=True)
class DatasetComparison:
    """One damping level: the inversion against the truth.

    Attributes
    ----------
    name : str
        Dataset label (``xi0``, ``xi1``, ...).
    xi_true : float
        Simulated ξ in s.
    rows : pandas.DataFrame
        One row per listed mode (the CSV's data rows): ``dataset``,
        ``two_pi_xi_ms``, ``row``, ``class``, ``branch``, ``counted``,
        ``mode``, ``overlap``, ``omega0_true``, ``omega0``, ``omega0_rel_err``,
        ``B_nn_true``, ``dB_nn_true``, ``dB_nn``, ``dB_nn_err_rel``
        ((ΔB̃ − ΔB̃_true)/ω0_true²), ``delta_theta`` (rad). SI units.
    summary : dict
        The dataset's entry of ``validation.json``.
    """

    name: str
    xi_true: float
    rows: pd.DataFrame
    summary: dict


def row_truth(roots: pd.DataFrame, truth: pd.DataFrame) -> pd.DataFrame:
    """The truth of every listed CSV row, through the spectrum stage's root ↔ mode map.

    Parameters
    ----------
    roots : DataFrame
        ``roots_xiK.csv``: ``row`` (1-based CSV data row, 0 = not listed),
        ``mode`` (undamped mode index, −1 = none), ``overlap``.
    truth : DataFrame
        ``truth.csv``: ``mode``, ``omega0`` (rad/s), ``B_nn``, ``dB_nn`` ((rad/s)²).

    Returns
    -------
    DataFrame
        Indexed by ``row``: ``mode``, ``overlap``, ``omega0_true``, ``B_nn_true``,
        ``dB_nn_true`` (NaN where the root has no mode).
    """
    listed = roots.loc[roots["row"] > 0, ["row", "mode", "overlap"]].set_index("row")
    tr = truth.set_index("mode")[["omega0", "B_nn", "dB_nn"]]
    tr.columns = ["omega0_true", "B_nn_true", "dB_nn_true"]
    return listed.join(tr, on="mode")


def compare_dataset(ds: Any, xi_true: float, roots: pd.DataFrame, truth: pd.DataFrame
                    ) -> DatasetComparison:
    """Compare one inverted dataset with the truth.

    Parameters
    ----------
    ds : invert.analysis.DatasetAnalysis
        The inversion of one CSV (one damping level).
    xi_true : float
        The simulated ξ in s.
    roots : DataFrame
        That level's ``roots_xiK.csv`` (root ↔ mode map, CSV rows).
    truth : DataFrame
        ``truth.csv`` (one row per nonzero undamped mode).

    Returns
    -------
    DatasetComparison
    """
    t = ds.table
    rt = row_truth(roots, truth)
    missing = np.setdiff1d(t["row"].to_numpy(), rt.index.to_numpy())
    if missing.size:
        raise ValueError(f"dataset {ds.name!r}: CSV rows {missing[:5].tolist()} are not in "
                         "the spectrum stage's roots table")
    m = rt.loc[t["row"].to_numpy()].reset_index()
    cls = t["class"].astype(str).to_numpy()
    w0 = t["omega0"].to_numpy(dtype=float)
    counted = np.isfinite(w0)
    w0_true = m["omega0_true"].to_numpy(dtype=float)
    db = t["dB_nn"].to_numpy(dtype=float)
    db_true = m["dB_nn_true"].to_numpy(dtype=float)
    est = ds.xi
    xi_rec = float(est.value)
    b_true = m["B_nn_true"].to_numpy(dtype=float)
    # only the product ξB is observable: the truth the method can reach is ΔB̃ referred to
    # the recovered ξ, (ξ/ξ_rec) B̃_nn − ω0²  (equal to dB_nn_true when ξ_rec = ξ)
    db_ref = (xi_true / xi_rec) * b_true - w0_true ** 2 if xi_rec > 0 else np.nan * b_true
    rows = pd.DataFrame({
        "dataset": ds.name, "two_pi_xi_ms": 2e3 * np.pi * xi_true,
        "row": t["row"].to_numpy(), "class": cls, "branch": t["branch"].astype(str).to_numpy(),
        "counted": counted, "mode": m["mode"].to_numpy(dtype=int),
        "overlap": m["overlap"].to_numpy(dtype=float), "omega0_true": w0_true,
        "omega0": w0, "omega0_rel_err": (w0 - w0_true) / w0_true,
        "B_nn_true": b_true, "dB_nn_true": db_true, "dB_nn_true_at_xi_rec": db_ref,
        "dB_nn": db, "dB_nn_err_rel": (db - db_true) / w0_true ** 2,
        "delta_theta": t["delta_theta"].to_numpy(dtype=float),
    })
    n_true = int(len(truth))
    ud = counted & (cls == "underdamped")
    od = counted & (cls == "overdamped")
    modes_counted = rows.loc[counted, "mode"].to_numpy()
    modes_valid = modes_counted[modes_counted >= 0]
    distinct = np.unique(modes_valid)

    omega0: dict[str, Any] = {}
    for part, sel in (("underdamped", ud), ("overdamped", od)):
        entry = {"matched": error_stats(rows["omega0_rel_err"].to_numpy()[sel])}
        ok = sel & np.isfinite(w0_true)
        entry["sorted_within_class"] = (
            error_stats(sorted_relative_errors(w0[ok], w0_true[ok])) if ok.any()
            else error_stats(np.array([])))
        ov = rows["overlap"].to_numpy()[sel]
        entry["median_overlap"] = float(np.median(ov)) if ov.size else None
        entry["fraction_reliable_match"] = (float(np.mean(ov >= RELIABLE_OVERLAP))
                                            if ov.size else None)
        omega0[part] = entry
    if int(counted.sum()) == n_true:
        omega0["total_sorted"] = error_stats(
            sorted_relative_errors(w0[counted], truth["omega0"].to_numpy()))
    else:
        omega0["total_sorted"] = {**error_stats(np.array([])),
                                  "why_none": f"{int(counted.sum())} counted vs {n_true} true"}

    # first order (Eq. 6) means something only while every mode is underdamped and ξω0/2 is
    # small for all of them; then the fit sees every true mode (no root ↔ mode map needed)
    w_all, b_all = truth["omega0"].to_numpy(float), truth["B_nn"].to_numpy(float)
    fo_valid = bool(not np.any(cls == "overdamped")
                    and np.max(0.5 * xi_true * w_all) <= DOUBT_THRESHOLD)
    xi_fo, xi_fo_median = (first_order_xi(w_all, b_all, xi_true, est.estimator)
                           if fo_valid else (None, None))
    xi_entry = {
        "true": xi_true, "recovered": xi_rec, "stderr": float(est.stderr),
        "ci68": [float(v) for v in est.ci68], "ci95": [float(v) for v in est.ci95],
        "estimator": est.estimator, "rel_err": xi_rec / xi_true - 1.0,
        "first_order_effective": xi_fo, "first_order_median": xi_fo_median,
        "rel_err_vs_first_order": (xi_rec / xi_fo - 1.0) if xi_fo else None,
        "estimators": {k: {"value": float(v.value), "rel_err": float(v.value) / xi_true - 1.0}
                       for k, v in ds.xi_estimators.items()},
        "unit": "s",
    }
    # the truth a circle estimate can be held to: the spread of the per-mode xi_n (Eq. 6)
    tcls = true_classes(roots)
    tmode = truth["mode"].to_numpy()
    tclass = tcls.reindex(tmode).fillna("unmatched").to_numpy(dtype=object)
    t_ud = tclass == "underdamped"
    t_od = tclass == "overdamped"
    pm = per_mode_xi_stats(xi_true, w_all, b_all)
    pm_ud = per_mode_xi_stats(xi_true, w_all[t_ud], b_all[t_ud])
    xi_entry["per_mode_true"] = pm
    xi_entry["per_mode_true_underdamped"] = pm_ud
    xi_entry["rel_err_vs_per_mode_median"] = (xi_rec / pm["median"] - 1.0
                                             if pm["median"] else None)
    xi_entry.update(xi_claims(xi_entry))
    branch = rows["branch"].to_numpy()
    counts = {
        "listed": int(len(t)),
        "underdamped": int(np.sum(cls == "underdamped")),
        "overdamped": int(np.sum(cls == "overdamped")),
        "overdamped_plus": int(np.sum((cls == "overdamped") & (branch == "+"))),
        "overdamped_minus": int(np.sum((cls == "overdamped") & (branch == "-"))),
        "zero": int(np.sum(cls == "zero")),
        "counted": int(counted.sum()),
        "true_modes": n_true,
        "counted_minus_true": int(counted.sum()) - n_true,
        "distinct_modes_counted": int(distinct.size),
        "modes_counted_twice": int(modes_valid.size - distinct.size),
        "counted_without_mode": int(np.sum(modes_counted < 0)),
    }
    dev = deviation_stats(db[ud], db_true[ud], w0_true[ud])
    at = deviation_stats(db[ud], db_ref[ud], w0_true[ud])
    # Fig. 6 bounds at the recovered xi: deduced values at their own omega0 = |omega_n|,
    # the re-expressed truth of the same modes at the true omega0
    have = ud & np.isfinite(db) & np.isfinite(db_ref)
    good_xi = xi_rec > 0 and math.isfinite(xi_rec)
    at["n_bounds"] = int(have.sum())
    at["fraction_inside_bounds"] = bounds_fraction(db[have], w0[have], xi_rec) if good_xi \
        else None
    at["fraction_true_inside_bounds"] = (bounds_fraction(db_ref[have], w0_true[have], xi_rec)
                                         if good_xi else None)
    ref_all = (xi_true / xi_rec) * b_all - w_all ** 2 if good_xi else None
    at["fraction_all_true_inside_bounds"] = (bounds_fraction(ref_all, w_all, xi_rec)
                                             if good_xi else None)
    dev["at_recovered_xi"] = at
    flags = t["mode_flags"].astype(str)
    dev["n_no_intersection"] = int(flags.str.contains("no_intersection").sum())
    dev["n_first_order_doubt"] = int(flags.str.contains("first_order_doubt").sum())
    rec = {"total": w0[counted], "underdamped": w0[ud], "overdamped": w0[od]}
    tru = {"total": w_all, "underdamped": w_all[t_ud], "overdamped": w_all[t_od]}
    dos = dos_comparison(rec, tru, l1_edges(w_all, w0[counted]))
    dos["true_classes"] = {c: int(np.sum(tclass == c))
                           for c in ("underdamped", "overdamped", "mixed", "unmatched")}
    dos["l1_meaning"] = ("sum over common bins of |h_rec - h_true| * d_omega of the normalised "
                         "densities: 0 = the same histogram, 2 = no bin in common")
    summary = {
        "name": ds.name, "two_pi_xi_ms": 2e3 * np.pi * xi_true, "xi": xi_entry,
        "counts": counts, "omega0": omega0, "dB_nn": dev, "dos": dos,
        "proportional_damping_verdict": {"consistent": ds.proportional.consistent,
                                         "reason": ds.proportional.reason},
    }
    return DatasetComparison(name=ds.name, xi_true=xi_true, rows=rows, summary=summary)


# --------------------------------------------------------------------------- command line


def get_parser() -> argparse.ArgumentParser:
    """The argument parser of ``granular-dos validate``."""
    from invert.cli.common import (
        add_standard_options,
        add_threads_option,
        add_xi_unit_option,
        exit_status_text,
    )

    p = argparse.ArgumentParser(
        prog=PROG,
        description="Validation run: settle (or load) a Hertz packing, simulate its damped "
                    "spectrum at each xi, write the measured-frequencies CSVs, read them back, "
                    "invert them and compare with the truth (Johnson, Hu & Makse 2015).",
        epilog="examples: granular-dos validate --paper --seed 1 --out validation; "
               "granular-dos validate --spheres 60 --radius 4e-3 --width 0.032 --length 0.032 "
               "--xi 0.0008 0.08 --out small   (2*pi*xi in ms). " + exit_status_text(
                   {1: "the packing did not settle (nothing written), or any other failure"}))
    p.add_argument("packing", metavar="PACKING_DIR", nargs="?", default=None,
                   help="folder with packing.npz and packing.json (default: settle one "
                        "from --spheres, --seed, ...)")
    g = p.add_argument_group("packing (when no PACKING_DIR is given)")
    g.add_argument("--spheres", type=int, default=314, help="number of spheres (default 314)")
    g.add_argument("--radius", type=float, default=1e-3, help="mean radius in m (default 1e-3)")
    g.add_argument("--width", type=float, default=None,
                   help="distance between the walls in m (default 20 radii)")
    g.add_argument("--length", type=float, default=None,
                   help="periodic length along y in m (default 20 radii)")
    from simulate.model.material import PRESETS

    g.add_argument("--material", default="glass", choices=sorted(PRESETS),
                   help="grain material preset (default glass)")
    g.add_argument("--polydispersity", type=float, default=0.0,
                   help="relative standard deviation of the radii (default 0)")
    g.add_argument("--tol", type=float, default=1e-10,
                   help="force tolerance in units of m_i g (default 1e-10)")
    p.add_argument("--seed", type=int, default=1,
                   help="seed of the packing and of the bootstrap (default 1)")
    p.add_argument("--xi", type=float, nargs="+", default=list(PAPER_TWO_PI_XI_MS),
                   help="damping levels in --xi-unit (default: the paper's 2*pi*xi = 0.0008 "
                        "0.008 0.08 0.4 0.8 1.6 ms)")
    add_xi_unit_option(p, dest="xi_form")
    p.add_argument("--damping", choices=("eq22", "proportional"), default="eq22",
                   help="B of Eq. 22 (default) or B = K exactly")
    p.add_argument("--unit", choices=CSV_UNITS, default="kHz",
                   help="unit of the written CSVs (default kHz, cyclic f as the paper)")
    from invert.analysis import ESTIMATOR_CHOICES

    p.add_argument("--estimator", choices=ESTIMATOR_CHOICES,
                   default="auto", help="estimate of xi used downstream (default auto)")
    p.add_argument("--n-boot", type=int, default=200,
                   help="bootstrap replicates of the xi fit (default 200; 0: none)")
    p.add_argument("--trajectories", type=int, default=3,
                   help="mode trajectories drawn in Fig. 1 (default 3; 0: none)")
    p.add_argument("--no-figures", action="store_true", help="write no figures")
    p.add_argument("--poles-noise", type=float, nargs="+", default=None, metavar="EPS",
                   help="also take the experimental path at each level: M~(omega) with "
                        "complex noise EPS*|M~| (e.g. 0.001 0.01 0.05), its poles by "
                        "granular-dos poles, their inversion (poles_path/; small packings)")
    p.add_argument("--poles-freq", type=int, default=1000, metavar="N",
                   help="frequencies of the pole path's M~ grid [default: %(default)s]")
    p.add_argument("--out", required=True,
                   help="output folder: new, empty, or an earlier output of this command "
                        "(replaced); never PACKING_DIR, the current folder or a parent of "
                        "either")
    p.add_argument("--force", action="store_true",
                   help="replace a non-empty folder granular-dos did not write for this "
                        "command (only once the new output is complete)")
    add_threads_option(p)
    add_standard_options(p, quiet_help="no progress bars or summary (warnings and errors still "
                                       "go to stderr)")
    p.add_argument("--paper", action="store_true",
                   help="the paper's case (314 spheres, its six damping levels, kHz material), "
                        "its claims beside ours and the animation; flags given explicitly win")
    try:
        from simulate.validation.ensemble import add_ensemble_arguments
    except ImportError:  # pragma: no cover - the ensemble module is optional at import time
        pass
    else:
        add_ensemble_arguments(p)
    return one_line_usage_errors(p)


def explicit_dests(parser: argparse.ArgumentParser, argv: Sequence[str]) -> set[str]:
    """The destinations the user set on the command line (so that presets do not override them).

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The parser ``argv`` was parsed with (it is not modified).
    argv : sequence of str
        The arguments.

    Returns
    -------
    set of str
        ``dest`` names of every argument that appears in ``argv`` (with any value,
        the default included).
    """
    import copy

    probe = copy.deepcopy(parser)
    for action in probe._actions:
        action.default = argparse.SUPPRESS
        action.required = False
    probe._defaults.clear()
    ns, _ = probe.parse_known_args(list(argv))
    return set(vars(ns))


def _progress(args: argparse.Namespace) -> bool:
    """Progress bars: not with --quiet, and only on a terminal."""
    from invert.cli.common import progress_enabled

    return progress_enabled(bool(getattr(args, "quiet", False)))


def check_args(args: argparse.Namespace) -> None:
    """Raise ValueError naming the first bad parameter (before any work)."""
    if args.packing is not None:
        folder = Path(args.packing)
        for name in ("packing.npz", "packing.json"):
            if not (folder / name).is_file():
                raise ValueError(f"PACKING_DIR {folder}: no {name} (not a packing folder)")
    if args.spheres < 2:
        raise ValueError(f"--spheres must be >= 2, got {args.spheres}")
    from simulate.limits import check_packing_options, check_xi_seconds
    from simulate.spectrum.solvers import xi_to_seconds

    if args.packing is None:
        check_packing_options(args)
    bad = [x for x in args.xi if not (math.isfinite(x) and x > 0)]
    if bad:
        raise ValueError(f"--xi values must be finite and > 0, got {bad[0]!r}")
    if len(set(args.xi)) != len(args.xi):
        raise ValueError("--xi values must be distinct")
    check_xi_seconds(list(xi_to_seconds(args.xi, args.xi_form)))
    if args.n_boot < 0:
        raise ValueError(f"--n-boot must be >= 0, got {args.n_boot}")
    if args.estimator == "bootstrap" and args.n_boot == 0:
        raise ValueError("--estimator bootstrap needs --n-boot > 0")
    if args.trajectories < 0:
        raise ValueError(f"--trajectories must be >= 0, got {args.trajectories}")
    if getattr(args, "poles_noise", None) is not None:
        check_poles_args(args.poles_noise, args.poles_freq)
    check_out(args.out, command=COMMAND, force=args.force, protect=protected_inputs(args))


def protected_inputs(args: argparse.Namespace) -> list[Path]:
    """The input files of a validation run, which ``--out`` may never replace."""
    if args.packing is None:
        return []
    return [Path(args.packing) / "packing.npz", Path(args.packing) / "packing.json"]


def _settle_packing(args: argparse.Namespace, folder: Path) -> None:
    from simulate.cli.packing import shallow_bed_note
    from simulate.model.container import Container
    from simulate.model.material import get_material
    from simulate.packing.params import PackingParams
    from simulate.packing.settle import settle

    side = 20.0 * args.radius if args.radius > 0 else 1.0
    container = Container(args.width if args.width is not None else side,
                          args.length if args.length is not None else side)
    params = PackingParams(n_spheres=args.spheres, radius=args.radius, container=container,
                           material=get_material(args.material),
                           polydispersity=args.polydispersity, seed=args.seed, tol=args.tol)
    packing = settle(params, progress=_progress(args))
    folder.mkdir()
    packing.write_files(folder)
    note = shallow_bed_note(packing)
    if note and not args.quiet:
        sys.stderr.write(f"{PROG}: note: {note}\n")


def _spectrum(args: argparse.Namespace, packing_dir: Path, out: Path) -> dict:
    from simulate.cli import spectrum as cli_spectrum

    argv = [str(packing_dir), "--xi", *[repr(float(x)) for x in args.xi],
            "--xi-unit", args.xi_form, "--damping", args.damping, "--unit", args.unit,
            "--no-figures", "--out", str(out)]
    if args.quiet:
        argv.append("--no-progress")
    return cli_spectrum.run(cli_spectrum.get_parser().parse_args(argv))


def _usable_underdamped(ms: Any) -> int:
    """Underdamped modes of one read-back CSV that the circle fit of ξ can use."""
    from invert.modes import classify

    code = classify(ms).code
    return int(np.count_nonzero((code == 0) & (ms.partner < 0)))


def _read_inversion(spec_dir: Path, doc: dict):
    """Read every measured-frequencies CSV back with invert.io.read_modes; one ModeSet.

    A damping level with fewer underdamped modes than the fit of ξ needs
    (:data:`invert.circle.MIN_MODES`) cannot be inverted without being told ξ; it
    is left out of the inversion and listed in ``skipped`` (never handed the truth).

    Returns
    -------
    modes : ModeSet
        The invertible levels, one dataset each.
    inputs : list of dict
        One entry per CSV read (file, sha256, unit, ...).
    skipped : list of dict
        ``dataset``, ``two_pi_xi_ms``, ``file``, ``reason`` of every level left out.

    Raises
    ------
    ValueError
        When no level can be inverted.
    """
    from dataclasses import replace

    from invert.io import read_modes
    from invert.xi import MIN_MODES

    parts, inputs, skipped = [], [], []
    for e in doc["xi"]:
        path = spec_dir / e["file"]
        ms = read_modes(path)
        inputs.append({"file": f"spectrum/{e['file']}", "sha256": file_sha256(path),
                       "unit": ms.unit, "quantity": ms.quantity, "convention": ms.convention,
                       "n_rows": len(ms), "datasets": ms.names})
        n_ud = _usable_underdamped(ms)
        if n_ud < MIN_MODES["xi"]:
            skipped.append({
                "dataset": e["dataset"], "two_pi_xi_ms": 2e3 * np.pi * float(e["xi"]),
                "file": f"spectrum/{e['file']}",
                "reason": f"{n_ud} underdamped mode(s): the circle fit of ξ needs at least "
                          f"{MIN_MODES['xi']}, and the inversion is not told ξ"})
            continue
        parts.append(ms)
    if not parts:
        files = ", ".join(str(spec_dir / e["file"]) for e in doc["xi"])
        raise ValueError(f"no damping level can be inverted: {files}: each has fewer than "
                         f"{MIN_MODES['xi']} underdamped modes for the circle fit of ξ (give "
                         "smaller --xi values)")
    offsets = np.cumsum([0] + [len(m) for m in parts[:-1]])
    partner = np.concatenate([np.where(m.partner >= 0, m.partner + o, -1)
                              for m, o in zip(parts, offsets, strict=True)])
    modes = replace(
        parts[0],
        omega=np.concatenate([m.omega for m in parts]),
        sigma_re=np.concatenate([m.sigma_re for m in parts]),
        sigma_im=np.concatenate([m.sigma_im for m in parts]),
        dataset=np.concatenate([m.dataset.astype(object) for m in parts]),
        row=np.concatenate([m.row for m in parts]),
        mode_id=np.concatenate([m.mode_id.astype(object) for m in parts]),
        partner=partner.astype(int), source="; ".join(m.source for m in parts),
        meta={"sources": [m.source for m in parts]})
    return modes, inputs, skipped


def run(args: argparse.Namespace) -> dict:
    """Do the validation run into ``args.out`` (built in a temporary folder, then renamed).

    Parameters
    ----------
    args : argparse.Namespace
        From :func:`get_parser`.

    Returns
    -------
    dict
        The content of ``validation.json``.

    Raises
    ------
    ValueError
        Bad parameters or input files (also :class:`invert.io.InputError`).
    simulate.packing.settle.NotConvergedError
        The packing did not settle.
    """
    from tqdm.auto import tqdm

    check_args(args)
    t_start = time.perf_counter()
    out = Path(args.out)
    stages = ["packing", "spectrum", "inversion", "comparison", "heavy_damping"]
    paper = bool(getattr(args, "paper", False))
    if paper:
        stages.append("paper")
    if not args.no_figures:
        stages.append("figures")
    timing: dict[str, float] = {}
    from invert.cli.common import progress_enabled

    bar = tqdm(total=len(stages), desc="validate", unit="stage",
               disable=not progress_enabled(args.quiet), leave=False)
    tmps: list[Path] = []

    def build(tmp: Path) -> dict:
        tmps.append(tmp)

        def stage(name: str) -> float:
            bar.set_postfix_str(name)
            return time.perf_counter()

        t0 = stage("packing")
        if args.packing is None:
            _settle_packing(args, tmp / "packing")
            packing_dir, packing_src = tmp / "packing", "settled"
        else:
            packing_dir, packing_src = Path(args.packing), "loaded"
        packing_info = {"source": packing_src,
                        "path": "packing" if packing_src == "settled" else str(packing_dir),
                        "sha256": {f: file_sha256(packing_dir / f)
                                   for f in ("packing.npz", "packing.json")}}
        timing["packing"] = time.perf_counter() - t0
        bar.update()

        t0 = stage("spectrum")
        spec_dir = tmp / "spectrum"
        spec_dir.mkdir()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            doc = _spectrum(args, packing_dir, spec_dir)
        doc = _relocate_truth_json(spec_dir, doc, tmp, out, settled=packing_src == "settled")
        timing["spectrum"] = time.perf_counter() - t0
        bar.update()

        t0 = stage("inversion")
        from invert.analysis import analyze
        from invert.common.files import write_text
        from invert.io.columns import DOS_COLUMNS, MODES_COLUMNS
        from invert.report import table_csv

        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            modes, inputs, skipped = _read_inversion(spec_dir, doc)
            analysis = analyze(modes, estimator=args.estimator, n_boot=args.n_boot,
                               seed=args.seed, progress=_progress(args))
        messages = list(dict.fromkeys(
            " ".join(str(w.message).replace(str(tmp), str(out)).split()) for w in caught
            if issubclass(w.category, UserWarning)))
        inv_dir = tmp / "inversion"
        inv_dir.mkdir()
        write_text(inv_dir / "modes.csv", table_csv(analysis.table, MODES_COLUMNS))
        write_text(inv_dir / "dos.csv", table_csv(analysis.dos, DOS_COLUMNS))
        timing["inversion"] = time.perf_counter() - t0
        bar.update()

        t0 = stage("comparison")
        truth = pd.read_csv(spec_dir / "truth.csv")
        comps = []
        left_out = {d["dataset"] for d in skipped}
        for e in doc["xi"]:
            if e["dataset"] in left_out:
                continue
            roots = pd.read_csv(spec_dir / e["roots_file"])
            comp = compare_dataset(analysis.datasets[e["dataset"]], float(e["xi"]), roots,
                                   truth)
            comp.summary["csv"] = f"spectrum/{e['file']}"
            match = e.get("matching") or {}
            comp.summary["matching"] = {"method": match.get("method"),
                                        "median_overlap": match.get("median_overlap"),
                                        "n_inconsistent": match.get("n_inconsistent")}
            comp.summary["truth_root_counts"] = e["counts"]
            comps.append(comp)
        rows = pd.concat([c.rows for c in comps], ignore_index=True)
        write_text(tmp / "comparison.csv", table_csv(rows, list(rows.columns)))
        timing["comparison"] = time.perf_counter() - t0
        bar.update()
        poles_path = None
        if getattr(args, "poles_noise", None):
            t0 = time.perf_counter()
            poles_path = poles_stage(tmp / "poles_path", packing_dir, doc["xi"],
                                     damping=args.damping, noise=list(args.poles_noise),
                                     n_freq=args.poles_freq, seed=args.seed,
                                     progress=not args.quiet)
            timing["poles_path"] = time.perf_counter() - t0

        result = {
            "schema": SCHEMA,
            "software": doc.get("software"),
            "setup": {
                "packing": {**packing_info, "n_spheres": int(doc["packing"]["n_spheres"])},
                "damping": args.damping, "xi_given": [float(x) for x in args.xi],
                "xi_form": args.xi_form, "csv_unit": args.unit, "estimator": args.estimator,
                "paper": paper,
                "n_boot": args.n_boot, "seed": args.seed,
                "inputs": inputs,
            },
            "truth": {
                "n_modes": int(len(truth)), "zero_modes": doc["zero_modes"],
                "omega0_range": [float(truth["omega0"].min()), float(truth["omega0"].max())],
                "dB_nn_over_omega0_sq_median_abs":
                    float(np.median(np.abs(truth["dB_nn"] / truth["omega0"] ** 2))),
            },
            "datasets": [c.summary for c in comps],
            "skipped_levels": skipped,
            "collapse": analysis.collapse,
            "inversion_warnings": messages,
            "spectrum_warnings": ([doc["critical_damping_warning"]]
                                  if doc.get("critical_damping_warning") else []),
            "units": {"xi": "s", "omega0": "rad/s", "dB_nn": "(rad/s)^2",
                      "errors": "relative (dimensionless); dB_nn errors relative to omega0^2"},
            "files": {},
        }
        if poles_path is not None:
            result["poles_path"] = poles_path
            result["files"]["poles_path"] = "poles_path/summary.md"

        t0 = stage("heavy_damping")
        result["heavy_damping"] = heavy_damping_measures(
            analysis, {c.name: c.xi_true for c in comps}, truth["omega0"].to_numpy(float),
            n_boot=args.n_boot, seed=args.seed, progress=not args.quiet,
            exact=exact_numbers(result["datasets"]) if args.damping == "proportional" else None)
        heavy_rows = level_rows(result["heavy_damping"])
        write_text(tmp / "heavy_damping.csv", table_csv(heavy_rows, list(heavy_rows.columns)))
        timing["heavy_damping"] = time.perf_counter() - t0
        bar.update()

        if paper:
            t0 = stage("paper")
            try:
                from simulate.validation.paper import paper_extras
            except ImportError as exc:
                raise ValueError(
                    f"--paper: simulate.validation.paper is not available ({exc})") from exc
            result["paper"] = paper_extras(tmp, args, spec_dir, packing_dir, result,
                                           progress=_progress(args))
            timing["paper"] = time.perf_counter() - t0
            bar.update()
        if not args.no_figures:
            t0 = stage("figures")
            from simulate.plots.validation import make_validation_figures

            traj = _trajectories(args, spec_dir, packing_dir, truth, doc, result)
            written = make_validation_figures(tmp, analysis, rows, truth, result,
                                              trajectories=traj)
            result["files"]["figures"] = written
            timing["figures"] = time.perf_counter() - t0
            bar.update()
        result["files"].update({"comparison": "comparison.csv",
                                "heavy_damping": "heavy_damping.csv",
                                "inversion": ["inversion/modes.csv",
                                "inversion/dos.csv"], "spectrum": "spectrum/",
                                "markdown": "validation.md", "html": "validation.html"})
        timing["total"] = time.perf_counter() - t_start
        result["timing_s"] = timing
        from invert.common.jsonio import jsonable

        result = jsonable(result)
        write_text(tmp / "validation.json",
                   json.dumps(result, indent=1, allow_nan=False) + "\n")
        write_text(tmp / "validation.md", render_markdown(result))
        write_text(tmp / "validation.html", render_html(result, tmp))
        bar.close()
        return result

    import simulate

    try:
        return publish(out, build, command=COMMAND, version=simulate.__version__,
                       force=args.force, protect=protected_inputs(args))
    except BaseException as exc:
        bar.close()
        # the files a message names were in the temporary folder, which is gone: name them
        # as they would have been in --out
        text = str(exc)
        if isinstance(exc, ValueError) and tmps and str(tmps[0]) in text:
            raise ValueError(text.replace(str(tmps[0]), str(out))
                             + " (nothing was written)") from exc
        raise


def summary_lines(result: dict[str, Any]) -> list[str]:
    """The short terminal summary of a validation run: one line per damping level.

    Parameters
    ----------
    result : dict
        The ``validation.json`` dict.

    Returns
    -------
    list of str
        A heading, then per level 2πξ (ms), ξ̂/ξ − 1, the median |ω0| error of the
        under- and overdamped modes, the KS distance of the total DOS to the truth, the
        ΔB̃_nn correlation and whether the 95 % interval of ξ̂ holds the first-order ξ.
    """
    def pct(x: Any) -> str:
        return "–" if x is None else f"{100 * float(x):+.1f} %"

    def num(x: Any, f: str = ".2g") -> str:
        return "–" if x is None else format(float(x), f)

    n_true = (result.get("truth") or {}).get("n_modes")
    lines = [f"{PROG}: {len(result.get('datasets', []))} damping level(s), {n_true} true modes;"
             " per level: 2πξ, ξ̂/ξ−1, median |ω0 error| under/over, KS(total DOS, truth), "
             "r(ΔB̃)"]
    for d in result.get("datasets", []):
        xi = d.get("xi") or {}
        om = d.get("omega0") or {}
        med = [((om.get(p) or {}).get("matched") or {}).get("median_abs")
               for p in ("underdamped", "overdamped")]
        ks = (d.get("dos") or {}).get("ks_total_vs_truth")
        r = (d.get("dB_nn") or {}).get("pearson")
        lines.append(f"  2πξ = {float(d['two_pi_xi_ms']):g} ms: ξ̂/ξ−1 {pct(xi.get('rel_err'))},"
                     f" ω0 err {num(med[0])}/{num(med[1])}, KS {num(ks, '.3f')}, r {num(r, '.3f')}")
    for s in result.get("skipped_levels") or []:
        lines.append(f"  2πξ = {float(s['two_pi_xi_ms']):g} ms: left out ({s['reason']})")
    return lines


def _relocate(obj: Any, old: str, new: str) -> Any:
    """``obj`` with every string that starts with the path ``old`` re-rooted at ``new``."""
    if isinstance(obj, dict):
        return {k: _relocate(v, old, new) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_relocate(v, old, new) for v in obj]
    if isinstance(obj, str) and (obj == old or obj.startswith(old + os.sep)):
        return new + obj[len(old):]
    return obj


def _relocate_truth_json(spec_dir: Path, doc: dict, tmp: Path, out: Path, *,
                         settled: bool) -> dict:
    """Rewrite ``spectrum/truth.json`` so that it names no path of the temporary folder.

    The spectrum stage records the packing folder and its own arguments with
    absolute paths; while the run builds its output in ``tmp`` those point into
    a folder that is renamed at the end. A packing settled by the run is
    recorded relative to truth.json (``../packing``), every other path inside
    ``tmp`` as the same path inside the final ``out``.
    """
    final = str(out.resolve())
    olds = list(dict.fromkeys([str(tmp.resolve()), str(tmp)]))
    on_disk = json.loads((spec_dir / "truth.json").read_text())
    fixed = []
    for d in (on_disk, doc):
        for old in olds:
            d = _relocate(d, old, final)
        if settled and isinstance(d.get("packing"), dict):
            d["packing"] = {**d["packing"], "path": "../packing",
                            "path_relative_to": "the folder of truth.json"}
        fixed.append(d)
    from invert.common.files import write_text

    write_text(spec_dir / "truth.json", json.dumps(fixed[0], indent=1) + "\n")
    return fixed[1]


def _trajectories(args: argparse.Namespace, spec_dir: Path, packing_dir: Path,
                  truth: pd.DataFrame, doc: dict, result: dict) -> list:
    """Paths ω_n(ξ) (rad/s) of ``args.trajectories`` modes for Fig. 1, or [] with a note."""
    if args.trajectories == 0:
        return []
    try:
        from simulate.packing.result import Packing
        from simulate.spectrum.matrices import load_matrix
        from simulate.spectrum.trajectories import trajectories
    except ImportError as exc:  # pragma: no cover - depends on the other helpers' files
        result["trajectories"] = {"note": f"simulate.spectrum.trajectories not usable: {exc}"}
        return []
    masses = Packing.load(packing_dir).masses
    K = load_matrix(spec_dir / "K.npz", 3 * masses.size)
    B = load_matrix(spec_dir / "B.npz", 3 * masses.size)
    w = truth.sort_values("omega0")
    # modes spread over the lower half of the spectrum: they reach critical damping
    # inside the xi range and stay in the frame of Fig. 1
    pick = [int(w["mode"].iloc[int(q * (len(w) - 1))]) for q in
            np.linspace(0.1, 0.5, args.trajectories)]
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            # each followed through its own critical damping to 1.5 ξ_nc (Fig. 1's dashes)
            trs = trajectories(K, B, masses, modes=pick, progress=_progress(args))
    except (ValueError, RuntimeError, np.linalg.LinAlgError) as exc:
        result["trajectories"] = {"note": f"trajectories failed: {exc}"}
        return []
    result["trajectories"] = {"modes": pick, "xi_max": [float(t.xi_max) for t in trs],
                              "xi_nc": [float(t.xi_nc) for t in trs],
                              "omega0": [float(t.omega0) for t in trs]}
    return trs


@interruptible(PROG)
def main(argv: Sequence[str] | None = None) -> int:
    """Run ``granular-dos validate``.

    Parameters
    ----------
    argv : sequence of str, optional
        Arguments after ``validate``; None: ``sys.argv[1:]``.

    Returns
    -------
    int
        0 success, 2 bad input (one-line message), 1 packing not converged.
    """
    parser = get_parser()
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:
        return int(exc.code or 0)
    from invert.cli.common import limit_threads

    try:
        with limit_threads(args.threads):
            return _main(args, parser, argv)
    except ValueError as exc:            # --threads < 0
        sys.stderr.write(f"{PROG}: error: {exc}\n")
        return 2
    except Exception as exc:  # noqa: BLE001 - the CLI's last line of defence
        if args.verbose:
            raise
        sys.stderr.write(f"{PROG}: failed: {type(exc).__name__}: {error_line(exc)} (run with "
                         "--verbose for details)\n")
        return 1


def _main(args: argparse.Namespace, parser: argparse.ArgumentParser, argv: list[str]) -> int:
    from simulate.packing.settle import NotConvergedError

    try:
        if args.paper:
            try:
                from simulate.validation.paper import apply_paper_preset
            except ImportError as exc:
                raise ValueError(f"--paper needs simulate.validation.paper, which is not available "
                                 f"({exc})") from exc
            apply_paper_preset(args, explicit_dests(parser, argv))
        if getattr(args, "packings", 1) > 1 or getattr(args, "scheduler", None):
            from simulate.validation.ensemble import run_ensemble

            run_ensemble(args)
            if not args.quiet:
                sys.stdout.write(f"wrote {args.out}\n")
            return 0
        if getattr(args, "workers", 1) > 1 and not args.quiet:
            sys.stderr.write(f"{PROG}: note: --workers {args.workers} has no effect on a single "
                             "packing (--packings 1); it runs in this process\n")
        result = run(args)
    except NotConvergedError as exc:
        sys.stderr.write(f"{PROG}: {exc}; nothing written\n")
        return 1
    except (ValueError, OSError) as exc:
        from invert.common.text import error_line

        msg = error_line(exc)
        sys.stderr.write(f"{PROG}: error: {msg}\n")
        return 2
    except (MemoryError, ArithmeticError, RuntimeError, np.linalg.LinAlgError) as exc:
        from invert.common.text import error_line

        sys.stderr.write(f"{PROG}: failed: {type(exc).__name__}: {error_line(exc)}\n")
        return 1
    for text in result.get("spectrum_warnings") or []:
        sys.stderr.write(f"{PROG}: warning: {text}\n")
    if not args.quiet:
        sys.stdout.write("\n".join(summary_lines(result)) + "\n")
        tg = (result.get("heavy_damping") or {}).get("targets")
        if tg:
            def pf(v: Any) -> str:
                return "–" if v is None else ("pass" if v else "FAIL")
            sys.stdout.write(
                f"heavy damping (validation.md, 'Heavy damping'): recommended not worse than "
                f"the median-xi_n baseline {pf(tg['overall'].get('not_worse_than_baseline'))}, "
                f"oracle gap <= 0.01 {pf(tg['overall'].get('gap_ok'))}, collapse "
                f"{pf(tg['collapse'].get('pass'))}\n")
        sys.stdout.write(f"wrote {args.out}/validation.json, validation.md, "
                         "validation.html (all the numbers)\n")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
