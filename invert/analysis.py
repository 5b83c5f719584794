"""The one call: measured modes → ξ, ω0, DOS and deviation, per dataset.

Runs the whole method of Johnson, Hu & Makse, Phys. Rev. E 91, 062208 (2015)
on a :class:`~invert.modes.ModeSet`, for each dataset (damping level) apart:

1. classify every mode (underdamped / overdamped / zero, :func:`invert.modes.classify`);
   3rd-quadrant mirrors of listed modes (``partner >= 0``) count no mode; other
   underdamped entries are folded to the 4th quadrant (ω → −ω*);
2. ξ from the circle of Eq. 11 with every estimator of :mod:`invert.circle`
   (or a fixed ξ), the recommended one, and the diagnostics of the paper's
   assumption (Rayleigh fit, free circle, trend of ξ_n) with a verdict;
3. branches of overdamped roots (Eq. 24: ``+`` if |ω| < 2/ξ, ``−`` if > 2/ξ);
4. undamped frequencies ω0 (Eq. 18 for underdamped modes, Eq. 25 for ``−``
   roots; each undamped mode counted once) with 1σ (:mod:`invert.undamped`);
5. Δθ_n, ΔB̃_nn (Eq. 17) with 1σ and the Fig. 6 bounds (:mod:`invert.deviation`);
6. the partial and total DOS (Figs. 2-4) on bins common to all datasets, and
   the collapse measure (largest pairwise KS distance) (:mod:`invert.dos`).

All numbers are SI: ω and ω0 in rad/s (e^{-iωt}), ξ in s, ΔB̃_nn in (rad/s)²,
angles in rad.

``Analysis.table`` has one row per input row, columns as ``modes.csv`` of
DESIGN.md. ``flags`` holds ``;``-separated words:

* ``partner``           — 3rd-quadrant mirror of a listed mode (counted through it);
* ``folded``            — a 3rd-quadrant entry without a listed twin, folded to the 4th;
* ``zero``              — near-zero mode (never in a DOS);
* ``plus_branch``       — overdamped root with |ω| < 2/ξ: counts no mode;
* ``no_xi``             — ξ ≤ 0: overdamped branch and Eq. 25 undefined;
* ``no_intersection``   — underdamped with ξ|ω| > 2: no ΔB̃_nn (Fig. 5);
* ``first_order_doubt`` — ξ|ω|/2 > ``doubt_threshold``: Eq. 17 doubtful;
* ``no_sigma``          — no measurement σ: errors hold ξ's part only (or NaN).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd
from tqdm.auto import tqdm

from invert import circle
from invert.deviation import DOUBT_THRESHOLD, deviation
from invert.dos import collapse, dos_histogram
from invert.io import InputError
from invert.modes import OVERDAMPED, UNDERDAMPED, ZERO, Classification, ModeSet, classify
from invert.undamped import abs_omega_err, omega0_overdamped, omega0_underdamped

__all__ = [
    "ESTIMATOR_CHOICES",
    "FLAGS",
    "MIN_FIT_MODES",
    "TABLE_COLUMNS",
    "Analysis",
    "DatasetAnalysis",
    "analyze",
    "fixed_xi",
    "jsonable",
]

TABLE_COLUMNS = ["dataset", "row", "re", "im", "class", "branch", "omega0", "omega0_err",
                 "delta_theta", "dB_nn", "dB_nn_err", "dB_nn_lo", "dB_nn_hi", "flags"]
ESTIMATOR_CHOICES = ("auto", "wls", "robust", "bootstrap")
#: flag words in the order they are written (bit i of the internal mask = FLAGS[i])
FLAGS = ("partner", "folded", "zero", "plus_branch", "no_xi", "no_intersection",
         "first_order_doubt", "no_sigma")
#: fewest usable underdamped modes the fit of ξ needs (one parameter and one dof)
MIN_FIT_MODES = circle.MIN_MODES["xi"]


def jsonable(obj: Any) -> Any:
    """``obj`` with numpy scalars/arrays turned into Python ones and NaN/inf into None."""
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return [jsonable(v) for v in obj.tolist()]
    if isinstance(obj, (np.bool_, bool)):
        return bool(obj)
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        v = float(obj)
        return v if math.isfinite(v) else None
    if hasattr(obj, "to_dict") and not isinstance(obj, pd.DataFrame):
        return jsonable(obj.to_dict())
    return obj


def fixed_xi(xi: float, xi_err: float = 0.0, n_modes: int = 0) -> circle.XiEstimate:
    """An :class:`~invert.circle.XiEstimate` for a ξ given by the user (estimator "fixed").

    Parameters
    ----------
    xi : float
        ξ in s (> 0).
    xi_err : float
        Its 1σ in s (≥ 0); intervals are ±1σ and ±1.96σ.
    n_modes : int
        Underdamped modes of the dataset (for the record).
    """
    if not np.isfinite(xi) or xi <= 0:
        raise ValueError(f"xi must be a finite number > 0 (s), got {xi!r}")
    if not np.isfinite(xi_err) or xi_err < 0:
        raise ValueError(f"xi_err must be a finite number >= 0 (s), got {xi_err!r}")
    xi, xi_err = float(xi), float(xi_err)
    return circle.XiEstimate(
        value=xi, stderr=xi_err, ci68=(xi - xi_err, xi + xi_err),
        ci95=(xi - 1.96 * xi_err, xi + 1.96 * xi_err), estimator="fixed",
        n_modes=int(n_modes), details={"source": "given by the user"},
    )


@dataclass(frozen=True)
class DatasetAnalysis:
    """Everything deduced from one dataset (one damping level).

    Attributes
    ----------
    name : str
        Dataset label.
    modes : ModeSet
        The dataset's modes, in input order.
    classification : Classification
        Class of each mode.
    counts : dict
        Distinct modes per class (mirrored partners excluded):
        ``{"underdamped", "overdamped", "zero"}``.
    n_partners : int
        3rd-quadrant mirrors of listed modes.
    xi : XiEstimate
        The recommended estimate of ξ (s), or the fixed one (estimator "fixed").
    xi_estimators : dict
        Estimator name → XiEstimate.
    rayleigh, free_circle, trend
        Diagnostics of :mod:`invert.circle` (None with too few modes).
    proportional : Verdict
        Consistent with proportional damping? and why.
    table : pandas.DataFrame
        This dataset's rows of :attr:`Analysis.table`.
    dos : pandas.DataFrame
        This dataset's rows of :attr:`Analysis.dos`.
    summary : dict
        ``n_counted`` (undamped modes counted per part), ``deviation``
        (number of ΔB̃_nn, flags, median/mean/min/max in (rad/s)²) and
        ``diagnostics_skipped`` (diagnostic → why it could not run).
    """

    name: str
    modes: ModeSet
    classification: Classification
    counts: dict[str, int]
    n_partners: int
    xi: Any
    xi_estimators: dict[str, Any]
    rayleigh: Any
    free_circle: Any
    trend: Any
    proportional: Any
    table: pd.DataFrame
    dos: pd.DataFrame = field(default_factory=pd.DataFrame)
    summary: dict = field(default_factory=dict)

    def omega0(self, part: str = "total") -> np.ndarray:
        """Counted undamped frequencies in rad/s (``underdamped``, ``overdamped`` or ``total``)."""
        t = self.table
        ok = t["omega0"].notna().to_numpy()
        if part == "total":
            return t["omega0"].to_numpy()[ok]
        if part not in (UNDERDAMPED, OVERDAMPED):
            raise ValueError(f"part must be 'underdamped', 'overdamped' or 'total', got {part!r}")
        return t["omega0"].to_numpy()[ok & (t["class"].to_numpy() == part)]

    def to_dict(self) -> dict:
        """A ``report.json`` dataset entry (JSON-ready; SI units)."""
        w0 = self.omega0()
        xi = self.xi.value
        out = {
            "name": self.name,
            "n_modes": len(self.modes),
            "counts": dict(self.counts),
            "n_partners": self.n_partners,
            "n_counted": self.summary.get("n_counted"),
            "xi": self.xi.to_dict(),
            "xi_estimators": {k: v.to_dict() for k, v in self.xi_estimators.items()},
            "recommended_estimator": self.xi.estimator,
            "rayleigh": None if self.rayleigh is None else self.rayleigh.to_dict(),
            "proportional_damping": {"consistent": self.proportional.consistent,
                                     "reason": self.proportional.reason},
            "free_circle": None if self.free_circle is None else self.free_circle.to_dict(),
            "trend": None if self.trend is None else self.trend.to_dict(),
            "critical_frequency": {"value": 2.0 / xi if xi > 0 else None, "unit": "rad/s",
                                   "meaning": "2/xi: overdamped above, Eq. 24"},
            "omega0_range": ([float(w0.min()), float(w0.max())] if w0.size else None),
            "deviation": self.summary.get("deviation"),
            "diagnostics_skipped": self.summary.get("diagnostics_skipped") or {},
        }
        return jsonable(out)


@dataclass(frozen=True)
class Analysis:
    """Result of :func:`analyze` for all datasets.

    Attributes
    ----------
    datasets : dict of str to DatasetAnalysis
        In input order.
    modes : ModeSet
        The analysed modes.
    table : pandas.DataFrame
        One row per input row (``modes.csv``), columns :data:`TABLE_COLUMNS`.
    dos : pandas.DataFrame
        Partial and total DOS of all datasets on common bins (``dos.csv`` plus
        ``cumulative``).
    collapse : dict or None
        Largest pairwise KS distance between datasets' total ω0 and the pair
        (:func:`invert.dos.collapse`); None for one dataset.
    settings : dict
        The options the analysis ran with.
    """

    datasets: dict[str, DatasetAnalysis]
    modes: ModeSet
    table: pd.DataFrame
    dos: pd.DataFrame
    collapse: dict | None
    settings: dict

    def to_dict(self) -> dict:
        """``{"datasets": [...], "collapse": ..., "settings": ...}`` for ``report.json``."""
        return jsonable({
            "datasets": [d.to_dict() for d in self.datasets.values()],
            "collapse": self.collapse,
            "settings": self.settings,
        })


def _input_error(modes: ModeSet, reason: str) -> InputError:
    # InputError's message starts with the file name
    return InputError(reason, file=modes.source)


def _fit_xi(name: str, sub: ModeSet, w4: np.ndarray, sre: np.ndarray, sim: np.ndarray, *,
            estimator: str, n_boot: int, seed: int, progress: bool):
    if w4.size < MIN_FIT_MODES:
        raise _input_error(sub, f"dataset {name!r} has {w4.size} usable underdamped mode(s); "
                                f"the fit of xi needs at least {MIN_FIT_MODES} (or give xi)")
    ests: dict[str, Any] = {}
    try:
        ests["wls"] = circle.fit_xi_wls(w4, sre, sim)
        ests["robust"] = circle.fit_xi_robust(w4, sre, sim)
        if n_boot > 0:
            ests["bootstrap"] = circle.fit_xi_bootstrap(w4, sre, sim, n_boot=n_boot, seed=seed,
                                                        progress=progress)
    except ValueError as exc:
        raise _input_error(sub, f"dataset {name!r}: {exc}") from exc
    pick = circle.recommend(ests) if estimator == "auto" else estimator
    return ests[pick], ests


def _diagnostics(w4, sre, sim):
    """Rayleigh, free circle, trend; None (and the reason) where a fit cannot run."""
    out, skipped = [], {}
    for key, fn in (("rayleigh", circle.fit_rayleigh), ("free_circle", circle.fit_free_circle),
                    ("trend", circle.xi_trend)):
        try:
            out.append(fn(w4, sre, sim))
        except ValueError as exc:  # e.g. fewer modes than the fit needs
            out.append(None)
            skipped[key] = str(exc)
    return (*out, skipped)


def _flag_strings(mask: np.ndarray) -> np.ndarray:
    """Turn bit masks into ';'-joined flag words (a lookup table over all masks)."""
    words = np.array([";".join(f for i, f in enumerate(FLAGS) if (m >> i) & 1)
                      for m in range(1 << len(FLAGS))], dtype=object)
    return words[mask]


def analyze(
    modes: ModeSet,
    *,
    estimator: str = "auto",
    xi: float | None = None,
    xi_err: float = 0.0,
    bins: str | int | float | np.ndarray = "auto",
    log_bins: bool = False,
    norm: str = "count",
    smear: float | None = None,
    n_boot: int = 1000,
    seed: int = 0,
    progress: bool = False,
    doubt_threshold: float = DOUBT_THRESHOLD,
    **classify_kw: float,
) -> Analysis:
    """Analyse measured modes per dataset: ξ, ω0, DOS, ΔB̃_nn, diagnostics.

    Parameters
    ----------
    modes : ModeSet
        Measured modes (ω in rad/s, e^{-iωt}), one or several datasets.
    estimator : {"auto", "wls", "robust", "bootstrap"}
        Which estimate of ξ is used downstream (branches, Eq. 25, Eq. 17); all
        are computed. "auto" takes :func:`invert.circle.recommend`'s choice.
    xi : float, optional
        A known ξ in s: no fit, estimator "fixed" (the diagnostics still run).
    xi_err : float
        1σ of a given ``xi`` in s.
    bins, log_bins, norm, smear
        DOS options of :func:`invert.dos.dos_histogram` (widths, edges and
        ``smear`` in rad/s; a width with ``log_bins`` in decades).
    n_boot : int
        Bootstrap replicates (0: no bootstrap estimator).
    seed : int
        Seed of the bootstrap.
    progress : bool
        Show tqdm progress over datasets and bootstrap replicates.
    doubt_threshold : float
        Flag ``first_order_doubt`` where ξ|ω|/2 exceeds it.
    **classify_kw
        Tolerances passed to :func:`invert.modes.classify` (``axis_rtol``,
        ``axis_nsigma``, ``zero_rtol``, ``zero_atol``).

    Returns
    -------
    Analysis

    Raises
    ------
    invert.io.InputError
        A dataset has fewer usable underdamped modes than the fit needs (names
        the file and the dataset), or the fit cannot run on its modes.
    ValueError
        A bad parameter (named in the message).
    """
    if estimator not in ESTIMATOR_CHOICES:
        raise ValueError(f"estimator must be one of {ESTIMATOR_CHOICES}, got {estimator!r}")
    if isinstance(n_boot, bool) or not isinstance(n_boot, (int, np.integer)) or n_boot < 0:
        raise ValueError(f"n_boot must be an int >= 0, got {n_boot!r}")
    if estimator == "bootstrap" and n_boot == 0 and xi is None:
        raise ValueError("estimator 'bootstrap' needs n_boot > 0")
    if xi is not None:
        fixed_xi(xi, xi_err)  # validates
    if len(modes) == 0:
        raise _input_error(modes, "no modes to analyse")

    n = len(modes)
    codes, uniq = pd.factorize(np.asarray(modes.dataset, dtype=object))  # first-appearance order
    names = [str(u) for u in uniq]
    labels = np.asarray(names, dtype=object)[codes]
    col_cls = np.empty(n, dtype=object)
    col_branch = np.full(n, "", dtype=object)
    col_w0 = np.full(n, np.nan)
    col_w0e = np.full(n, np.nan)
    col_dev = {k: np.full(n, np.nan) for k in ("dt", "db", "dbe", "lo", "hi")}
    col_mask = np.zeros(n, dtype=np.int64)
    bit = {f: np.int64(1 << i) for i, f in enumerate(FLAGS)}

    results: dict[str, dict[str, Any]] = {}
    for k, name in enumerate(tqdm(names, desc="datasets", disable=not progress or len(names) < 2)):
        if len(names) == 1:
            idx, sub = None, modes
        else:
            idx = np.flatnonzero(codes == k)
            sub = modes.take(idx)
        cl = classify(sub, **classify_kw)
        cls = cl.cls
        partner = sub.partner >= 0
        om = sub.omega
        sre, sim = sub.sigma_re, sub.sigma_im
        ud = (cls == UNDERDAMPED) & ~partner
        od = (cls == OVERDAMPED) & ~partner
        zero = (cls == ZERO) & ~partner
        neg = om.real < 0
        mask = np.zeros(om.size, dtype=np.int64)
        mask[partner] |= bit["partner"]
        mask[~np.isfinite(sre) & ~np.isfinite(sim)] |= bit["no_sigma"]
        mask[cls == ZERO] |= bit["zero"]
        mask[ud & neg] |= bit["folded"]
        w4 = om[ud]
        w4 = np.where(w4.real < 0, -np.conj(w4), w4)
        u_sre, u_sim = sre[ud], sim[ud]

        if xi is None:
            est, ests = _fit_xi(name, sub, w4, u_sre, u_sim, estimator=estimator,
                                n_boot=int(n_boot), seed=seed, progress=progress)
        else:
            est = fixed_xi(xi, xi_err, w4.size)
            ests = {"fixed": est}
        rayleigh, free, trend, skipped = _diagnostics(w4, u_sre, u_sim)
        verdict = circle.proportional_verdict(rayleigh, free, trend)

        xv = float(est.value)
        xe = float(est.stderr) if np.isfinite(est.stderr) else 0.0
        have_xi = bool(np.isfinite(xv) and xv > 0)
        w0 = np.full(om.size, np.nan)
        w0e = np.full(om.size, np.nan)
        w0[ud], w0e[ud] = omega0_underdamped(w4, u_sre, u_sim)
        branch = np.full(om.size, "", dtype=object)
        n_minus = 0
        if od.any():
            if have_xi:
                od_pos = np.flatnonzero(od)
                a = np.abs(om[od_pos])
                plus = a * xv < 2.0
                n_minus = int(np.count_nonzero(~plus))
                branch[od_pos] = np.where(plus, "+", "-").astype(object)
                w0[od_pos], w0e[od_pos] = omega0_overdamped(
                    a, abs_omega_err(om[od_pos], sre[od_pos], sim[od_pos]), xv, xe)
                mask[od_pos[plus]] |= bit["plus_branch"]
            else:
                mask[od] |= bit["no_xi"]
        dev_summary = {"n": 0, "n_no_intersection": 0, "n_first_order_doubt": 0}
        dev_cols = None
        if ud.any() and have_xi:
            dev = deviation(w4, xv, sigma_re=u_sre, sigma_im=u_sim, xi_err=xe,
                            doubt_threshold=doubt_threshold)
            ud_pos = np.flatnonzero(ud)
            dev_cols = (ud_pos, dev)
            mask[ud_pos[dev.no_intersection]] |= bit["no_intersection"]
            mask[ud_pos[dev.first_order_doubt]] |= bit["first_order_doubt"]
            ok = np.isfinite(dev.dB)
            dev_summary = {"n": int(ok.sum()),
                           "n_no_intersection": int(dev.no_intersection.sum()),
                           "n_first_order_doubt": int(dev.first_order_doubt.sum())}
            if ok.any():
                db = dev.dB[ok]
                dev_summary.update({
                    "median": float(np.median(db)), "mean": float(db.mean()),
                    "min": float(db.min()), "max": float(db.max())})
        elif ud.any():
            mask[ud] |= bit["no_xi"]

        sel = slice(None) if idx is None else idx
        col_cls[sel] = cls
        col_branch[sel] = branch
        col_w0[sel] = w0
        col_w0e[sel] = w0e
        col_mask[sel] = mask
        if dev_cols is not None:
            pos = dev_cols[0] if idx is None else idx[dev_cols[0]]
            d = dev_cols[1]
            for key, val in (("dt", d.delta_theta), ("db", d.dB), ("dbe", d.dB_err),
                             ("lo", d.dB_lo), ("hi", d.dB_hi)):
                col_dev[key][pos] = val
        counts = {UNDERDAMPED: int(ud.sum()), OVERDAMPED: int(od.sum()), ZERO: int(zero.sum())}
        results[name] = dict(
            idx=idx, sub=sub, cl=cl, counts=counts, n_partners=int(partner.sum()), est=est,
            ests=ests, rayleigh=rayleigh, free=free, trend=trend, verdict=verdict,
            dos_in={UNDERDAMPED: w0[ud], OVERDAMPED: w0[od][np.isfinite(w0[od])]},
            summary={"n_counted": {UNDERDAMPED: int(ud.sum()), OVERDAMPED: n_minus,
                                   "total": int(ud.sum()) + n_minus},
                     "deviation": {**dev_summary, "unit": "(rad/s)^2"},
                     "diagnostics_skipped": skipped},
        )

    def text(a: np.ndarray) -> pd.Series:
        # object dtype as built: skips pandas' per-element conversion to its str dtype
        return pd.Series(a, dtype=object, copy=False)

    table = pd.DataFrame({
        "dataset": text(labels), "row": np.asarray(modes.row, dtype=np.int64),
        "re": modes.omega.real, "im": modes.omega.imag, "class": text(col_cls),
        "branch": text(col_branch), "omega0": col_w0, "omega0_err": col_w0e,
        "delta_theta": col_dev["dt"], "dB_nn": col_dev["db"], "dB_nn_err": col_dev["dbe"],
        "dB_nn_lo": col_dev["lo"], "dB_nn_hi": col_dev["hi"],
        "flags": text(_flag_strings(col_mask)),
    }, copy=False)  # no consolidation copy of the fresh column arrays

    dos_in = {name: r["dos_in"] for name, r in results.items()}
    dos = dos_histogram(dos_in, bins=bins, log_bins=log_bins, norm=norm, smear=smear)
    coll = collapse({k: np.concatenate(list(v.values())) for k, v in dos_in.items()})

    datasets = {}
    for name, r in results.items():
        dt = table if r["idx"] is None else table.iloc[r["idx"]].reset_index(drop=True)
        dd = dos[dos["dataset"] == name].reset_index(drop=True) if len(dos) else dos
        datasets[name] = DatasetAnalysis(
            name=name, modes=r["sub"], classification=r["cl"], counts=r["counts"],
            n_partners=r["n_partners"], xi=r["est"], xi_estimators=r["ests"],
            rayleigh=r["rayleigh"], free_circle=r["free"], trend=r["trend"],
            proportional=r["verdict"], table=dt, dos=dd, summary=r["summary"],
        )
    settings = {
        "estimator": estimator, "xi": xi, "xi_err": xi_err if xi is not None else None,
        "bins": (bins if isinstance(bins, str) else np.asarray(bins).tolist()),
        "log_bins": bool(log_bins), "norm": norm, "smear": smear, "n_boot": int(n_boot),
        "seed": int(seed), "doubt_threshold": float(doubt_threshold),
        "classify": {k: float(v) for k, v in classify_kw.items()},
    }
    return Analysis(datasets=datasets, modes=modes, table=table, dos=dos, collapse=coll,
                    settings=settings)
