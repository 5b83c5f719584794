"""Figures of a pole extraction: data against model, stabilisation chart, complex plane.

* ``fit``: Re M̃ and Im M̃ (data with the model of :mod:`invert.poles.model`)
  against frequency, the normalised residuals below; the poles' Re ω marked.
* ``stabilisation``: every pole of every order of the scan
  (:mod:`invert.poles.order`) against frequency, stable ones filled, the
  chosen order marked, |M̃| behind.
* ``poles``: the poles in the complex plane (e^{-iωt}: Im < 0 is decay, the
  convention of Johnson, Hu & Makse, PRE 91, 062208 (2015)) with their 95 %
  error ellipses from the fit covariance; background and removed poles in grey.

All in the input's frequency units (:class:`invert.report.DisplayUnits`).
Figures are built with :class:`matplotlib.figure.Figure` (no pyplot state) and
saved by :func:`invert.figures.figure_bytes`.
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Ellipse

from invert.common.units import DisplayUnits
from invert.poles.extract import PoleResult
from invert.poles.order import stabilisation

__all__ = ["fit_figure", "stabilisation_figure", "poles_figure", "make_figures", "ELLIPSE_K"]

#: Scale of the 1σ ellipse giving a 95 % region for two Gaussian numbers (√χ²₂(0.95)).
ELLIPSE_K = float(np.sqrt(-2.0 * np.log(0.05)))


def _flabel(units: DisplayUnits) -> str:
    return f"{units.freq_symbol} ({units.freq_unit})"


def fit_figure(res: PoleResult, units: DisplayUnits) -> Figure:
    """Data and model, Re and Im of M̃, with residuals.

    Parameters
    ----------
    res : PoleResult
        The extraction.
    units : DisplayUnits
        Frequency units of the axes.

    Returns
    -------
    matplotlib.figure.Figure
    """
    spec = res.spectrum
    f = units.freq(spec.omega)
    model = res.model(spec.omega)
    fig = Figure(figsize=(8.0, 6.0), layout="constrained")
    ax1, ax2 = fig.subplots(2, 1, sharex=True, height_ratios=[3, 1.3])
    ax1.plot(f, spec.mass.real, ".", ms=2.5, color="C0", alpha=0.6, label="data Re M̃")
    ax1.plot(f, spec.mass.imag, ".", ms=2.5, color="C1", alpha=0.6, label="data Im M̃")
    ax1.plot(f, model.real, "-", lw=1.0, color="C0", label="model Re M̃")
    ax1.plot(f, model.imag, "-", lw=1.0, color="C1", label="model Im M̃")
    keep = res.physical
    for x in units.freq(np.abs(res.model.poles[keep])):
        ax1.axvline(x, color="0.8", lw=0.6, zorder=0)
    ax1.set_ylabel(f"M̃ ({spec.mass_unit})")
    ax1.set_title(f"{spec.name}: {int(keep.sum())} poles in the band "
                  f"(grey lines: |ω_p|), χ²/dof = {res.fit.redchi:.3g}", fontsize=10)
    ax1.legend(fontsize=8, ncol=2, loc="best")
    r = model - spec.mass
    if res.fit.info.get("sigma_given"):
        sr, si, lab = spec.sigma_re, spec.sigma_im, "residual / σ"
    else:
        sr = si = np.full(r.size, max(res.noise, 1e-300))
        lab = "residual / RMS"
    ax2.plot(f, r.real / sr, ".", ms=2, color="C0", label="Re")
    ax2.plot(f, r.imag / si, ".", ms=2, color="C1", label="Im")
    ax2.axhline(0, color="k", lw=0.6)
    ax2.set_ylabel(lab)
    ax2.set_xlabel(_flabel(units))
    ax2.legend(fontsize=8, ncol=2, loc="upper right")
    return fig


def stabilisation_figure(res: PoleResult, units: DisplayUnits) -> Figure:
    """The stabilisation chart of the order scan.

    Parameters
    ----------
    res : PoleResult
        The extraction (its ``orders`` scan; AAA runs have none).
    units : DisplayUnits
        Frequency units of the x axis.

    Returns
    -------
    matplotlib.figure.Figure
    """
    spec = res.spectrum
    fig = Figure(figsize=(8.0, 5.4), layout="constrained")
    ax = fig.subplots()
    if not res.orders:
        ax.text(0.5, 0.5, "no order scan (poles started from AAA)", ha="center",
                transform=ax.transAxes)
        return fig
    st = stabilisation(res.orders)
    lo, hi = spec.band
    inb = (st["abs"] >= 0.5 * lo) & (st["abs"] <= 1.2 * hi)
    st = st[inb]
    x = units.freq(st["abs"].to_numpy())
    y = st["order"].to_numpy()
    groups = [
        (~st["stable_f"] & st["kept"], "o", "none", "C7", "new (kept)"),
        (st["stable_f"] & ~st["stable"] & st["kept"], "o", "none", "C0",
         "stable in |ω| (1 %)"),
        (st["stable"] & st["kept"], "o", "C0", "C0", "stable in |ω| and ζ (5 %)"),
        (~st["kept"], "x", "C3", None, "removed by the clean-up"),
    ]
    for mask, marker, face, edge, label in groups:
        m = mask.to_numpy()
        if m.any():
            kw = {"c": face} if edge is None else {"facecolors": face, "edgecolors": edge}
            ax.scatter(x[m], y[m], s=14, marker=marker, linewidths=0.8, label=label,
                       zorder=3, **kw)
    ax.axhline(res.chosen_order, color="C2", lw=1.0, ls="--",
               label=f"chosen order {res.chosen_order} ({res.criterion.upper()})")
    ax.set_xlabel(_flabel(units))
    ax.set_ylabel("model order (trial pairs)")
    ax.set_xlim(units.freq(lo), units.freq(hi))
    ax2 = ax.twinx()
    ax2.semilogy(units.freq(spec.omega), np.abs(spec.mass), color="0.75", lw=0.8, zorder=0)
    ax2.set_ylabel(f"|M̃| ({spec.mass_unit}), grey")
    ax.set_zorder(ax2.get_zorder() + 1)
    ax.patch.set_visible(False)
    fig.legend(*ax.get_legend_handles_labels(), fontsize=8, loc="outside lower center",
               ncol=3)
    ax.set_title(f"{spec.name}: stabilisation chart", fontsize=10)
    return fig


def poles_figure(res: PoleResult, units: DisplayUnits) -> Figure:
    """The poles in the complex plane with their 95 % error ellipses.

    Parameters
    ----------
    res : PoleResult
        The extraction.
    units : DisplayUnits
        Frequency units of both axes.

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig = Figure(figsize=(8.0, 4.8), layout="constrained")
    ax = fig.subplots()
    m = res.model
    c = units.freq_factor
    keep = res.physical
    p = m.poles * c
    ax.plot(p[keep].real, p[keep].imag, "o", ms=3.5, color="C0",
            label="poles in the band (95 % ellipses)")
    for j in np.flatnonzero(keep):
        cov = res.fit.cov_pole[j] * c * c
        if not np.all(np.isfinite(cov)):
            continue
        vals, vecs = np.linalg.eigh(cov)
        vals = np.maximum(vals, 0.0)
        ang = float(np.degrees(np.arctan2(vecs[1, 1], vecs[0, 1])))
        ax.add_patch(Ellipse((p[j].real, p[j].imag), 2 * ELLIPSE_K * np.sqrt(vals[1]),
                             2 * ELLIPSE_K * np.sqrt(vals[0]), angle=ang, fill=False,
                             color="C0", lw=0.8))
    if (~keep).any():
        ax.plot(p[~keep].real, p[~keep].imag, "s", ms=3.5, color="0.55",
                label="background (out of band)")
    lo, hi = res.spectrum.band
    deep = float(np.min(p.imag, initial=0.0))
    bottom = 1.25 * deep if deep < 0 else -0.1 * hi * c
    rem = np.array([r["pole"] for r in res.removed], dtype=complex) * c
    if rem.size:
        show = (rem.imag >= bottom) & (rem.real >= -0.05 * hi * c) & (rem.real <= 1.1 * hi * c)
        hidden = int(rem.size - np.count_nonzero(show))
        if show.any() or hidden:
            ax.plot(rem[show].real, rem[show].imag, "x", ms=4, color="C3", alpha=0.7,
                    label="removed (spurious)" + (f"; {hidden} more outside the view"
                                                  if hidden else ""))
    ax.set_ylim(bottom, -0.08 * bottom)
    ax.set_xlim(-0.03 * hi * c, 1.05 * hi * c)
    ax.axvspan(lo * c, hi * c, color="0.95", zorder=0, label="measured band")
    ax.axhline(0, color="k", lw=0.5)
    ax.set_xlabel(f"Re {_flabel(units)}")
    ax.set_ylabel(f"Im {_flabel(units)}  (decay: < 0)")
    ax.legend(fontsize=8, loc="lower left")
    ax.set_title(f"{res.spectrum.name}: poles (e^(-iωt)); ellipses are 95 % regions "
                 "(enlarge: often smaller than the marker)", fontsize=9)
    return fig


def make_figures(res: PoleResult, units: DisplayUnits) -> dict[str, Figure]:
    """The three figures of one extraction, keyed ``fit``, ``stabilisation``, ``poles``."""
    return {"fit": fit_figure(res, units), "stabilisation": stabilisation_figure(res, units),
            "poles": poles_figure(res, units)}
