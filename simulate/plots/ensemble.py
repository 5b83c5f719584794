"""The figure of a validation ensemble: comparison metrics over packings against 2πξ.

For every damping level of :mod:`simulate.validation.ensemble` (K packings × the ξ list of
Johnson, Hu & Makse, Phys. Rev. E 91, 062208 (2015)) the member values and
their mean ± standard error of the mean:

(a) ξ̂/ξ − 1 (circle of Eq. 11 against the simulated ξ) and ξ̂/median(ξₙ) − 1
    against the true per-mode ξ_n = ξ B̃ₙₙ/ω_n0² (Eq. 6);
(b) KS and L1 distances of the recovered total DOS to the true one;
(c) median |Δω0|/ω0 of the underdamped (Eq. 18) and overdamped (Eq. 25) modes;
(d) Pearson r of the deduced ΔB̃ₙₙ (Eq. 17) against the truth at ξ̂.

Input: the ``ensemble.json`` dict (2πξ in ms, metrics dimensionless). Agg backend.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from invert.common.figure_files import save_figure  # noqa: E402

#: panel -> [(metric, label, colour)]
PANELS = (
    ("ξ̂ bias", "relative error", False,
     (("xi_rel_err", "ξ̂/ξ − 1 (simulated ξ)", "C0"),
      ("xi_rel_err_vs_per_mode_median", "ξ̂/median(ξₙ) − 1 (Eq. 6)", "C1"))),
    ("DOS error (total)", "distance to the true ω0", False,
     (("dos_ks", "KS", "C0"), ("dos_l1", "L1 of histograms", "C3"))),
    ("undamped frequencies", "median |Δω0|/ω0", True,
     (("omega0_under_median_abs", "underdamped (Eq. 18)", "C2"),
      ("omega0_over_median_abs", "overdamped (Eq. 25)", "C4"))),
    ("ΔB̃ₙₙ (Eq. 17) at ξ̂", "Pearson r vs truth", False,
     (("dB_pearson_at_xi_hat", "r", "C5"),)),
)


def ensemble_axes_data(result: Mapping[str, Any], metric: str
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[np.ndarray]]:
    """One metric over the levels, ready to draw.

    Parameters
    ----------
    result : dict
        ``ensemble.json``.
    metric : str
        A key of :data:`simulate.validation.ensemble.METRICS`.

    Returns
    -------
    two_pi_xi_ms, mean, sem : ndarray
        2πξ (ms) of each level, the mean and its standard error (NaN: none).
    values : list of ndarray
        The members' finite values per level.
    """
    levels = sorted(result["statistics"]["levels"], key=lambda lev: lev["two_pi_xi_ms"])
    tp = np.array([float(lev["two_pi_xi_ms"]) for lev in levels])
    mean, sem, values = [], [], []
    for lev in levels:
        d = lev["metrics"].get(metric) or {}
        mean.append(np.nan if d.get("mean") is None else d["mean"])
        sem.append(np.nan if d.get("sem") is None else d["sem"])
        values.append(np.array([v for v in d.get("values") or [] if v is not None], float))
    return tp, np.array(mean, float), np.array(sem, float), values


def ensemble_figure(result: Mapping[str, Any], path: str | os.PathLike | None = None
                    ) -> Figure:
    """Draw (and optionally save) the ensemble figure.

    Parameters
    ----------
    result : dict
        ``ensemble.json`` (2πξ in ms, metrics dimensionless).
    path : path-like, optional
        Where to save it (format from the suffix; reproducible bytes).

    Returns
    -------
    Figure
        2 × 2 panels against 2πξ (ms, log axis): member values (dots), mean ±
        standard error of the mean (error bars).
    """
    fig = Figure(figsize=(10.0, 7.2), layout="constrained")
    axes = fig.subplots(2, 2, sharex=True).ravel()
    n = result["statistics"]["n_members"]
    for ax, (title, ylabel, logy, series) in zip(axes, PANELS, strict=True):
        drawn = False
        for j, (metric, label, color) in enumerate(series):
            tp, mean, sem, values = ensemble_axes_data(result, metric)
            if not np.isfinite(mean).any():
                continue
            drawn = True
            # members spread a little sideways (log axis) so that dots do not hide each other
            shift = 1.0 + 0.04 * (j - 0.5 * (len(series) - 1))
            for x, v in zip(tp, values, strict=True):
                if v.size:
                    ax.plot(np.full(v.size, x * shift), v, ".", color=color, alpha=0.35,
                            ms=4)
            ok = np.isfinite(mean)
            ax.errorbar(tp[ok] * shift, mean[ok], yerr=np.nan_to_num(sem[ok]), fmt="o-",
                        color=color, capsize=3, ms=5, label=f"{label}: mean ± sem")
        if not drawn:
            ax.text(0.5, 0.5, "not available", transform=ax.transAxes, ha="center",
                    va="center", color="0.5")
        elif "bias" in title:
            ax.axhline(0.0, color="0.4", lw=0.8, ls="--")
        ax.set_xscale("log")
        if logy and drawn:
            ax.set_yscale("log")
        ax.set_title(title)
        ax.set_ylabel(ylabel)
        if drawn:
            ax.legend(fontsize=8)
    for ax in axes[2:]:
        ax.set_xlabel("2πξ (ms)")
    fig.suptitle(f"Validation ensemble: {n} packings (dots: members)")
    if path is not None:
        save_figure(fig, Path(path))
    return fig
