"""A validation run's figures: the paper's, with the truth of the simulator overlaid.

Johnson, Hu & Makse, Phys. Rev. E 91, 062208 (2015), Figs. 1-6, drawn from the
INVERTED data (the per-mode table of :func:`invert.analysis.analyze` on the
CSVs read back). Figs. 1-4 and 6 are drawn by the inversion's own functions
(:mod:`invert.figures`), with the validation's layers passed in:

* Fig. 1 — :func:`invert.figures.complex_plane_figure`: complex frequencies
  f = ω/2π (kHz) at every ξ, both members of each underdamped pair (ω and −ω*),
  overdamped roots on the −Im axis, the circles of Eq. 11 with the recovered ξ
  (band: its 68 % interval) and the trajectories ωₙ(ξ) of a few modes (dashed,
  from :mod:`simulate.spectrum.trajectories`);
* Figs. 2, 3, 4 — :func:`invert.figures.dos_part_figure` on the DOS of
  :func:`invert.dos.dos_histogram` (common bins, :func:`dos_edges`): from the
  underdamped modes (Eq. 18), from the overdamped ``−`` roots (Eq. 25) and the
  total, all levels overlaid (they should coincide), the true DOS in grey;
* Fig. 6 — :func:`invert.figures.deviation_figure`: ΔB̃ₙₙ (Eq. 17) against ω0
  with the bounds of the method (dashed), one panel per level, the true ΔB̃ₙₙ
  re-expressed at the recovered ξ (Eq. 15) as grey crosses.

What only a validation draws lives here:

* Fig. 5 — Δθ_n of one mode at 2πξ ≈ 0.4 ms: the circle |ω| = |ω_n| (Eq. 10,
  dashed), the circle of Eq. 11 (solid), their intersection (Eq. 26) and the
  angle to the measured root (Eqs. 16-17);
* truth figure — deduced against true ΔB̃ₙₙ (Eq. 15), recovered against true
  ω0, recovered ξ against the simulated one;
* degradation figure — the comparison metrics against 2πξ (log axis): ξ̂/ξ
  with the p16–p84 band of the true per-mode ξₙ/ξ (Eq. 6), KS and L1
  distances of the DOS to the truth, ΔB̃ₙₙ (Eq. 17) correlation and RMS error
  against the truth re-expressed at ξ̂, fractions inside the Fig. 6 bounds,
  median |Δω0|/ω0 of Eqs. 18 and 25 — the paper's discussion of Fig. 6; with
  the heavy-damping measurements (:mod:`simulate.validation.heavy_damping`) also the KS
  of the total DOS for every ξ estimator, the median-ξ_n baseline and the best
  single ξ, and the oracle gap.

A band validation (``validate --method arnoldi --band LO HI``) draws the same
figures with every frequency axis zoomed to the band (:func:`zoom_to_band`: f0 axes
to LO..HI, the complex planes' Re f to ±HI, with a margin of :data:`BAND_MARGIN` of
the band's width) and a second title line saying what was validated; Fig. 2's marks of
2/ξ̂ that fall outside the band are legend entries with their value and side
(:func:`band_marks`) instead of lines outside the frame.

Units on the axes as the paper: f in kHz, 2πξ in ms, ΔB̃ₙₙ/(2π)² in kHz²
(the data come in SI: rad/s, s, (rad/s)²). Every function takes plain tables
and returns a :class:`matplotlib.figure.Figure` (Agg, no screen).
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from functools import partial
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.ticker as mticker  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from invert.common.figure_files import save_figure  # noqa: E402
from invert.common.units import KHZ, DisplayUnits  # noqa: E402
from invert.deviation import critical_angle  # noqa: E402
from invert.dos import dos_histogram  # noqa: E402
from invert.figures import (  # noqa: E402
    complex_plane_figure,
    deviation_figure,
    dos_part_figure,
)
from invert.figures.layout import circle_xy, log_minor_label, plain_tick  # noqa: E402
from invert.figures.layout import color as level_color  # noqa: E402

#: The paper's axes: cyclic frequencies in kHz, 2πξ in ms, ΔB̃ₙₙ/(2π)² in kHz².
UNITS = DisplayUnits.from_input("kHz", "f")
FIGURE_FILES = ("fig1_complex_plane.png", "fig2_dos_underdamped.png",
                "fig3_dos_overdamped.png", "fig4_dos_total.png", "fig5_delta_theta.png",
                "fig6_deviation.png", "fig_truth.png", "fig_degradation.png")
#: A band validation's frequency axes extend this fraction of the band's width beyond it.
BAND_MARGIN = 0.05


def band_limits(lo: float, hi: float, *, symmetric: bool = False) -> tuple[float, float]:
    """Axis limits of a band validation: the band LO..HI and :data:`BAND_MARGIN` of its width.

    Parameters
    ----------
    lo, hi : float
        The band, in the axis's unit (kHz on the figures).
    symmetric : bool
        A complex plane's Re f axis with both members ω, −ω*: ±(HI + margin).

    Returns
    -------
    (float, float)
        The limits, in the unit of ``lo`` and ``hi``.
    """
    m = BAND_MARGIN * (hi - lo)
    return (-(hi + m), hi + m) if symmetric else (lo - m, hi + m)


def zoom_to_band(fig: Figure, lo: float, hi: float) -> int:
    """Zoom every frequency axis of ``fig`` to the band (:func:`band_limits`).

    The frequency axes are told by their labels: an x label naming ``f0`` gets
    LO..HI, one starting with ``Re f`` (a complex plane with both members) ±HI.

    Parameters
    ----------
    fig : Figure
    lo, hi : float
        The band in kHz (the figures' unit).

    Returns
    -------
    int
        The number of axes zoomed.
    """
    n = 0
    for ax in fig.axes:
        label = ax.get_xlabel()
        if label.startswith("Re f"):
            ax.set_xlim(*band_limits(lo, hi, symmetric=True))
        elif "f0" in label.split():
            ax.set_xlim(*band_limits(lo, hi))
        else:
            continue
        n += 1
    return n


def _levels(datasets: Sequence[Mapping[str, Any]]) -> list[tuple[str, float, float]]:
    """(name, true ξ, recovered ξ) in s, in the order given."""
    return [(str(d["name"]), float(d["xi"]["true"]), float(d["xi"]["recovered"]))
            for d in datasets]


def _label(two_pi_xi_ms: float) -> str:
    return f"2πξ = {two_pi_xi_ms:.4g} ms"


def _entries(datasets: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """``validation.json`` dataset entries as the inversion's report entries (ξ̂, its 68 %)."""
    return [{"name": str(d["name"]),
             "xi": {"value": d["xi"]["recovered"], "ci68": d["xi"].get("ci68")}}
            for d in datasets]


def _level_labels(datasets: Sequence[Mapping[str, Any]]) -> dict[str, str]:
    """Level name -> ``"2πξ = t ms (recovered r ms)"``: the simulated and the recovered ξ."""
    return {name: f"{_label(2e3 * np.pi * xt)} (recovered {2e3 * np.pi * xr:.4g} ms)"
            for name, xt, xr in _levels(datasets)}


# --------------------------------------------------------------------------- Fig. 1


def validation_complex_plane(table: pd.DataFrame, datasets: Sequence[Mapping[str, Any]], *,
                             trajectories: Sequence[Any] = ()) -> Figure:
    """Fig. 1 of a validation run: :func:`invert.figures.complex_plane_figure` with its layers.

    Parameters
    ----------
    table : DataFrame
        The inversion's per-mode table (``dataset``, ``re``, ``im`` in rad/s,
        ``class``, ``branch``).
    datasets : sequence of dict
        ``validation.json`` dataset entries (``name``, ``xi.true``,
        ``xi.recovered``, ``xi.ci68`` in s).
    trajectories : sequence of simulate.spectrum.trajectories.Trajectory
        Drawn dashed, both quadrants.

    Returns
    -------
    Figure
    """
    paths = [[*tr.segments(mirror=False), *tr.segments(mirror=True)] for tr in trajectories]
    return complex_plane_figure(
        table, _entries(datasets), UNITS, mirror=True, trajectories=paths,
        labels=_level_labels(datasets),
        title="Fig. 1: complex frequencies read back from the CSVs (both members ω, −ω* of "
              "each pair); solid: circles of Eq. 11 with the recovered ξ")


# --------------------------------------------------------------------------- Figs. 2-4


def dos_edges(table: pd.DataFrame, n_bins: int = 40) -> np.ndarray:
    """Common bin edges in kHz: widths from the least damped level's underdamped ω0.

    ``n_bins`` bins from 0 to the largest underdamped ω0 of the least damped
    level (the first), extended with bins of the same width to cover every
    counted ω0 up to twice that range (Eq. 25 overshoots at large ξ).

    Parameters
    ----------
    table : DataFrame
        Per-mode table (``dataset``, ``class``, ``omega0`` in rad/s), datasets in
        increasing ξ order.
    n_bins : int
        Number of bins.

    Returns
    -------
    ndarray
        Edges in kHz.
    """
    first = table["dataset"].astype(str).iloc[0]
    sel = (table["dataset"].astype(str) == first) & (table["class"] == "underdamped")
    w = table.loc[sel, "omega0"].to_numpy(float)
    w = w[np.isfinite(w)]
    if w.size == 0:
        w = table["omega0"].to_numpy(float)
        w = w[np.isfinite(w)]
    top = 1.02 * float(w.max()) / KHZ if w.size else 1.0
    width = top / n_bins
    allw = table["omega0"].to_numpy(float)
    allw = allw[np.isfinite(allw)] / KHZ
    reach = min(float(allw.max(initial=0.0)) * 1.02, 2.0 * top)
    n = max(n_bins, int(np.ceil(reach / width)))
    return np.arange(n + 1) * width



_FIG_OF_PART = {"underdamped": "Fig. 2", "overdamped": "Fig. 3", "total": "Fig. 4"}


def validation_dos(table: pd.DataFrame, datasets: Sequence[Mapping[str, Any]], part: str, *,
                   truth_omega0: np.ndarray | None = None, edges: np.ndarray | None = None,
                   band_khz: tuple[float, float] | None = None) -> Figure:
    """Figs. 2-4 of a validation run (modes per kHz): :func:`invert.figures.dos_part_figure`.

    Parameters
    ----------
    table : DataFrame
        Per-mode table (``dataset``, ``class``, ``omega0`` in rad/s; rows with
        an ω0 are the counted modes).
    datasets : sequence of dict
        ``validation.json`` dataset entries.
    part : {"underdamped", "overdamped", "total"}
        Fig. 2 (Eq. 18), Fig. 3 (Eq. 25) or Fig. 4 (their sum).
    truth_omega0 : ndarray, optional
        True ω0 in rad/s, drawn as a grey filled histogram.
    edges : ndarray, optional
        Bin edges in kHz (default :func:`dos_edges`).
    band_khz : (float, float), optional
        A band validation's band in kHz: the frame is the band (:func:`band_limits`), and
        Fig. 2's marks of 2/ξ̂ (the critical frequency of B = K, Eq. 9: overdamped above) are
        drawn as lines only where they fall inside it; each level's mark outside the frame
        is a legend entry instead, giving 2/ξ̂ in kHz and on which side of the band it
        lies (:func:`band_marks`). With a band, every part's legend is below the axes
        (:func:`legend_below`), not over the bars that fill the band's frame.

    Returns
    -------
    Figure
    """
    if part not in _FIG_OF_PART:
        raise ValueError(f"part must be underdamped, overdamped or total, got {part!r}")
    edges = dos_edges(table) if edges is None else np.asarray(edges, float)
    lab = table["dataset"].astype(str).to_numpy()
    cls = table["class"].astype(str).to_numpy()
    w0 = table["omega0"].to_numpy(float)
    ok = np.isfinite(w0)
    levels = _levels(datasets)
    data = {name: {k: w0[ok & (lab == name) & (cls == k)] for k in ("underdamped", "overdamped")}
            for name, _, _ in levels}
    dos = dos_histogram(data, bins=edges * KHZ, norm="density")
    outside = 0
    labels = {}
    for name, xt, _ in levels:
        v = np.concatenate(list(data[name].values())) if part == "total" else data[name][part]
        outside += int(np.sum((v < edges[0] * KHZ) | (v > edges[-1] * KHZ)))
        labels[name] = f"{_label(2e3 * np.pi * xt)} ({v.size} modes)"
    title = (f"{_FIG_OF_PART[part]}: undamped DOS read back at every level"
             + (", the truth in grey" if truth_omega0 is not None else ""))
    if outside:
        title += f" ({outside} values outside the frame)"
    marks = {n: 2.0 / xr for n, _, xr in levels} if part == "underdamped" else None
    fig = dos_part_figure(
        dos, part, UNITS, norm="density", datasets=[n for n, _, _ in levels], labels=labels,
        truth_omega0=truth_omega0, truth_label="truth (eigenvalues of K̃)",
        marks=marks if band_khz is None else None,
        marks_label="2/ξ̂ (overdamped above)", title=title)
    if band_khz is not None and marks:
        band_marks(fig.axes[0], [(n, marks[n]) for n, _, _ in levels], band_khz)
    if band_khz is not None:
        legend_below(fig, fig.axes[0])
    return fig


def legend_below(fig: Figure, ax: Any, *, ncol: int = 2) -> bool:
    """Move ``ax``'s legend out of the axes, below them (a band validation's DOS figures).

    A band validation's frame is the band, which its histograms fill, and Fig. 2 adds one
    legend entry per level whose 2/ξ̂ lies outside it: an in-axes legend of that many
    entries covers the bars. The entries go into a figure legend in ``ncol`` columns under
    the axes instead (``loc="outside lower center"`` of the constrained layout, which makes
    room for it: nothing covered, nothing clipped), the figure taller by the legend's rows
    so that the axes keep their height.

    Parameters
    ----------
    fig : Figure
        With the constrained layout.
    ax : matplotlib Axes
        The panel whose legend is moved.
    ncol : int
        Columns of the moved legend.

    Returns
    -------
    bool
        Whether there was a legend to move.
    """
    handles, labels = ax.get_legend_handles_labels()
    if ax.get_legend() is not None:
        ax.get_legend().remove()
    if not handles:
        return False
    ncol = min(ncol, len(handles))
    rows = -(-len(handles) // ncol)
    fig.set_figheight(fig.get_figheight() + 0.2 + rows * 7.5 * 1.5 / 72)   # the axes keep
    fig.legend(handles, labels, loc="outside lower center", ncol=ncol, fontsize=7.5,
               framealpha=0.9)
    return True


def band_marks(ax: Any, marks: Sequence[tuple[str, float]], band_khz: tuple[float, float]
               ) -> dict[str, str]:
    """Fig. 2's 2/ξ̂ marks in a band validation's frame (the band, :func:`band_limits`).

    A mark inside the frame is a dotted vertical line of its level's colour; a mark
    outside it, which the zoomed frame would not show, becomes a legend entry (an arrow
    towards its side) saying ``2/ξ̂ = … kHz, above the band (the band is underdamped at
    ξ̂)`` or ``below the band (… overdamped …)``, so the figure never hides it.

    Parameters
    ----------
    ax : matplotlib Axes
        Fig. 2's panel (kHz on x).
    marks : sequence of (str, float)
        (level name, 2/ξ̂ in rad/s), in the levels' colour order.
    band_khz : (float, float)
        The band in kHz.

    Returns
    -------
    dict
        Level name -> ``"inside"``, ``"above"`` or ``"below"``.
    """
    x0, x1 = band_limits(*band_khz)
    where: dict[str, str] = {}
    for i, (name, x) in enumerate(marks):
        if not np.isfinite(x):
            continue
        f = x / KHZ
        c = level_color(i)
        if x0 <= f <= x1:
            where[name] = "inside"
            ax.axvline(f, color=c, lw=0.7, ls=":")
            continue
        side = "above" if f > x1 else "below"
        where[name] = side
        says = "the band is underdamped at ξ̂" if side == "above" else \
            "the band is overdamped at ξ̂"
        ax.plot([], [], ">" if side == "above" else "<", color=c, ms=5, ls="none",
                label=f"2/ξ̂ = {f:.4g} kHz, {side} the band ({says})")
    if any(w == "inside" for w in where.values()):
        ax.plot([], [], ":", color="0.3", lw=0.7, label="2/ξ̂ (overdamped above)")
    if where:
        ax.legend(fontsize=7.5, framealpha=0.9)      # :func:`legend_below` moves it out
    return where


# --------------------------------------------------------------------------- Fig. 5


def pick_fig5_mode(table: pd.DataFrame, dataset: str) -> int | None:
    """Index (into ``table``) of the mode Fig. 5 isolates, or None.

    Among the dataset's underdamped modes with a finite Δθ and ξ|ω|/2 ≤ 0.8
    (a clear intersection of the two circles), the one whose |Δθ| is nearest
    the 75th percentile: a typical, visible deviation.
    """
    sel = ((table["dataset"].astype(str) == dataset) & (table["class"] == "underdamped")
           & np.isfinite(table["delta_theta"].to_numpy(float)))
    idx = np.flatnonzero(sel.to_numpy())
    if idx.size == 0:
        return None
    dt = np.abs(table["delta_theta"].to_numpy(float)[idx])
    q = np.quantile(dt, 0.75)
    return int(idx[np.argmin(np.abs(dt - q))])


def delta_theta_figure(table: pd.DataFrame, dataset: Mapping[str, Any], *,
                       band_khz: tuple[float, float] | None = None) -> Figure:
    """Fig. 5: Δθ_n of one mode, between the measured root and the circles' intersection.

    Parameters
    ----------
    table : DataFrame
        Per-mode table (``dataset``, ``re``, ``im`` in rad/s, ``class``,
        ``delta_theta`` in rad).
    dataset : dict
        The ``validation.json`` entry of the level shown (its recovered ξ is used).
    band_khz : (float, float), optional
        A band validation's band in kHz: Re f spans it (:func:`band_limits`), Im f
        from the mode down to the same scale, the Δθ arc drawn inside the band.

    Returns
    -------
    Figure
    """
    name = str(dataset["name"])
    xi = float(dataset["xi"]["recovered"])
    fig = Figure(figsize=(6.2, 5.6), layout="constrained")
    ax = fig.add_subplot()
    sel = (table["dataset"].astype(str) == name).to_numpy()
    cls = table["class"].astype(str).to_numpy()
    f = (table["re"].to_numpy(float) + 1j * table["im"].to_numpy(float)) / KHZ
    R = 1.0 / (KHZ * xi)                       # radius of Eq. 11 in kHz
    ax.plot(f[sel & (cls == "underdamped")].real, f[sel & (cls == "underdamped")].imag, ".",
            ms=3, color="0.6", label="underdamped modes of this level")
    cx, cy = circle_xy(0.0, -R, R, -np.pi / 2, np.pi / 2)
    ax.plot(cx, cy, "-", color="C0", lw=1.3, label=f"Eq. 11, radius 1/(2πξ) = {R:.3g} kHz")
    k = pick_fig5_mode(table, name)
    if k is not None:
        z = f[k]
        r = abs(z)
        th_c = float(critical_angle(np.array([r * KHZ]), xi)[0])
        dx, dy = circle_xy(0.0, 0.0, r, -np.pi / 2, 0.0)
        ax.plot(dx, dy, "--", color="k", lw=1.0, label=f"Eq. 10: |f| = |fₙ| = {r:.3g} kHz")
        zc = r * np.exp(1j * th_c)
        ax.plot([0, z.real], [0, z.imag], "-", color="C3", lw=0.8)
        ax.plot([0, zc.real], [0, zc.imag], "-", color="C0", lw=0.8)
        ax.plot(z.real, z.imag, "o", ms=8, color="C3", label="the measured mode ωₙ")
        ax.plot(zc.real, zc.imag, "o", ms=8, mfc="white", color="C0",
                label="intersection (B = K would put it here)")
        th = float(np.angle(z))
        a = np.linspace(th_c, th, 60)
        dtheta = float(table["delta_theta"].iloc[k])
        # the angle's value in the legend: a label on the plot would sit on the modes
        ra = 0.45 * r if band_khz is None else 0.5 * (max(band_khz[0], 0.0) + r)
        ax.plot(ra * np.cos(a), ra * np.sin(a), "-", color="C3", lw=1.5,
                label=f"Δθₙ = {np.degrees(dtheta):.2f}° (arc)")
        lim = 1.1 * max(r, 2 * R * 0.55)
    else:
        lim = 2.2 * R
    if band_khz is None:
        ax.set_xlim(-0.05 * lim, lim)
        ax.set_ylim(-min(2.05 * R, 1.05 * lim) if k is not None else -2.1 * R, 0.05 * lim)
    else:                           # the band, and as much Im f as its width (equal axes)
        x0, x1 = band_limits(*band_khz)
        low = min(float(np.min(f[sel].imag, initial=0.0)), -0.05 * (x1 - x0))
        ax.set_xlim(x0, x1)
        ax.set_ylim(min(low * 1.05, -0.8 * (x1 - x0)), 0.05 * (x1 - x0))
    ax.set_aspect("equal")
    ax.axhline(0, color="0.6", lw=0.6)
    ax.axvline(0, color="0.6", lw=0.6)
    ax.set_xlabel("Re f  (kHz)")
    ax.set_ylabel("Im f  (kHz)")
    ax.set_title(f"Fig. 5: Δθₙ of one mode, {_label(2e3 * np.pi * float(dataset['xi']['true']))}"
                 f"\n(circle of Eq. 11 from the recovered 2πξ = {2e3 * np.pi * xi:.4g} ms)")
    ax.legend(fontsize=7.5, loc="lower right", framealpha=0.9)
    return fig


# --------------------------------------------------------------------------- Fig. 6


def validation_deviation(table: pd.DataFrame, datasets: Sequence[Mapping[str, Any]],
                         rows: pd.DataFrame | None = None) -> Figure:
    """Fig. 6 of a validation run: :func:`invert.figures.deviation_figure` with the truth.

    Parameters
    ----------
    table : DataFrame
        The inversion's per-mode table (modes.csv columns, SI).
    datasets : sequence of dict
        ``validation.json`` dataset entries.
    rows : DataFrame, optional
        ``comparison.csv``: of the modes with a deduced ``dB_nn``, the true ΔB̃ₙₙ of
        Eq. 15 re-expressed at the recovered ξ (``dB_nn_true_at_xi_rec``, (rad/s)²),
        drawn as grey crosses at the deduced ``omega0`` (rad/s), above or below the
        mode's deduced value.

    Returns
    -------
    Figure
        ΔB̃ₙₙ/(2π)² in kHz² against f0 in kHz.
    """
    truth = None
    if rows is not None:
        same = np.isfinite(rows["dB_nn"].to_numpy(float))     # the modes deduced
        truth = pd.DataFrame({"dataset": rows["dataset"].astype(str)[same],
                              "omega0": rows["omega0"].to_numpy(float)[same],
                              "dB_nn": rows["dB_nn_true_at_xi_rec"].to_numpy(float)[same]})
    return deviation_figure(
        table, _entries(datasets), UNITS, truth=truth,
        truth_label="true values at ξ̂ (Eq. 15)", labels=_level_labels(datasets),
        title="Fig. 6: ΔB̃ₙₙ deduced with Eq. 17; dashed: the method's bounds; ×: the truth")


# --------------------------------------------------------------------------- truth


def _db_panel(ax: Any, rows: pd.DataFrame, levels: list, column: str, xlabel: str,
              title: str) -> None:
    lab = rows["dataset"].astype(str).to_numpy()
    vals = []
    for k, (name, xi_t, _) in enumerate(levels):
        sel = (lab == name) & np.isfinite(rows["dB_nn"].to_numpy(float))
        w2 = rows["omega0_true"].to_numpy(float)[sel] ** 2
        t = rows[column].to_numpy(float)[sel] / w2
        d = rows["dB_nn"].to_numpy(float)[sel] / w2
        ax.plot(t, d, ".", ms=3, color=level_color(k), label=_label(2e3 * np.pi * xi_t))
        vals.append(np.r_[t, d])
    v = np.concatenate(vals) if vals else np.zeros(1)
    v = v[np.isfinite(v)]
    if v.size:
        a, b = np.quantile(v, [0.01, 0.99])
        pad = 0.1 * max(b - a, 1e-12)
        lim = (min(a, 0) - pad, max(b, 0) + pad)
        ax.plot(lim, lim, "-", color="0.4", lw=0.8, label="deduced = truth")
        ax.set_xlim(lim)
        ax.set_ylim(lim)
    ax.set_xlabel(xlabel)
    ax.set_ylabel("deduced ΔB̃ₙₙ / ω0²  (Eq. 17)")
    ax.set_title(title)
    ax.legend(fontsize=7)


def truth_figure(rows: pd.DataFrame, datasets: Sequence[Mapping[str, Any]]) -> Figure:
    """Deduced against true ΔB̃ₙₙ, ω0 errors, recovered against simulated ξ.

    Parameters
    ----------
    rows : DataFrame
        ``comparison.csv`` (``dataset``, ``class``, ``counted``, ``omega0_true``,
        ``omega0_rel_err``, ``dB_nn``, ``dB_nn_true``, ``dB_nn_true_at_xi_rec``).
    datasets : sequence of dict
        ``validation.json`` dataset entries.

    Returns
    -------
    Figure
        (a) deduced ΔB̃ₙₙ/ω0² against the truth, (b) against the truth referred
        to the recovered ξ, (c) |ω0 errors| against f0, (d) ξ/ξ_true.
    """
    fig = Figure(figsize=(10.5, 8.6), layout="constrained")
    (ax1, ax2), (ax3, ax4) = fig.subplots(2, 2)
    levels = _levels(datasets)
    _db_panel(ax1, rows, levels, "dB_nn_true", "true ΔB̃ₙₙ / ω0²  (Eq. 15)",
              "(a) ΔB̃ₙₙ against the truth")
    _db_panel(ax2, rows, levels, "dB_nn_true_at_xi_rec",
              "true ((ξ/ξ̂) B̃ₙₙ − ω0²) / ω0²",
              "(b) against the truth referred to the recovered ξ")
    lab = rows["dataset"].astype(str).to_numpy()
    cls = rows["class"].astype(str).to_numpy()
    floor = 1e-17
    for k, (name, xi_t, _) in enumerate(levels):
        for part, mk in (("underdamped", "."), ("overdamped", "x")):
            sel = (lab == name) & (cls == part) & rows["counted"].to_numpy(bool)
            e = np.abs(rows["omega0_rel_err"].to_numpy(float)[sel])
            ax3.plot(rows["omega0_true"].to_numpy(float)[sel] / KHZ, np.maximum(e, floor), mk,
                     ms=3 if mk == "." else 3.5, color=level_color(k))
        ax3.plot([], [], "s", color=level_color(k), label=_label(2e3 * np.pi * xi_t))
    ax3.plot([], [], ".", color="0.3", label="underdamped (Eq. 18)")
    ax3.plot([], [], "x", color="0.3", label="overdamped (Eq. 25)")
    ax3.set_yscale("log")
    ax3.set_xlabel("true f0  (kHz)")
    ax3.set_ylabel("|ω0 − ω0_true| / ω0_true  (matched modes)")
    ax3.set_title(f"(c) undamped frequencies (floor {floor:g})")
    ax3.legend(fontsize=7, ncol=2)

    tp = np.array([2e3 * np.pi * x for _, x, _ in levels])
    xt = np.array([d["xi"]["true"] for d in datasets])
    rec = np.array([d["xi"]["recovered"] for d in datasets]) / xt
    eff = np.array([np.nan if d["xi"]["first_order_effective"] is None
                    else d["xi"]["first_order_effective"] for d in datasets]) / xt
    lo = np.array([d["xi"]["ci95"][0] for d in datasets]) / xt
    hi = np.array([d["xi"]["ci95"][1] for d in datasets]) / xt
    ax4.errorbar(tp, rec, yerr=[np.maximum(rec - lo, 0), np.maximum(hi - rec, 0)], fmt="o",
                 color="C0", capsize=3, label="recovered ξ (95 % interval)")
    ax4.plot(tp, eff, "s", mfc="none", color="C3",
             label="first order: same fit on ωₙ₀ − iξB̃ₙₙ/2 (Eq. 6)")
    ax4.axhline(1.0, color="0.4", lw=0.8)
    ax4.set_xscale("log")
    ax4.set_xlabel("simulated 2πξ  (ms)")
    ax4.set_ylabel("ξ / simulated ξ")
    ax4.set_title("(d) damping parameter")
    ax4.legend(fontsize=7)
    fig.suptitle("Inversion against the truth of the simulator")
    return fig


# --------------------------------------------------------------------------- degradation


def _series(datasets: Sequence[Mapping[str, Any]], *keys: str) -> np.ndarray:
    """One number per dataset from nested keys (NaN where missing or None)."""
    out = []
    for d in datasets:
        v: Any = d
        for k in keys:
            v = v.get(k) if isinstance(v, Mapping) else None
        out.append(np.nan if v is None else float(v))
    return np.array(out, dtype=float)


def heavy_damping_panels(ax_ks: Any, ax_gap: Any, heavy: Mapping[str, Any]) -> None:
    """KS of the total DOS per ξ estimator, baseline and oracle, and the oracle gap (2πξ axis).

    Parameters
    ----------
    ax_ks, ax_gap : matplotlib Axes
        The two panels.
    heavy : dict
        ``validation.json`` → ``heavy_damping`` (:mod:`simulate.validation.heavy_damping`).
    """
    levels = sorted(heavy["levels"], key=lambda lv: float(lv["two_pi_xi_ms"]))
    tp = np.array([float(lv["two_pi_xi_ms"]) for lv in levels])

    def vals(get_entry: Any, key: str) -> np.ndarray:
        out = []
        for lv in levels:
            e = get_entry(lv) or {}
            v = e.get(key)
            out.append(np.nan if v is None else float(v))
        return np.array(out, dtype=float)

    names = list(heavy.get("estimators") or [])
    markers = "os^vD<>ph"
    for i, name in enumerate(names):
        ks = vals(lambda lv, n=name: lv["estimators"].get(n), "ks")
        gap = vals(lambda lv, n=name: lv["estimators"].get(n), "oracle_gap")
        m = markers[i % len(markers)]
        ax_ks.plot(tp, ks, f"{m}-", color=level_color(i), ms=5, mfc="none", lw=1.0, label=name)
        ax_gap.plot(tp, gap, f"{m}-", color=level_color(i), ms=5, mfc="none", lw=1.0, label=name)
    rec = vals(lambda lv: lv.get("recommended"), "ks")
    chosen = [str((lv.get("recommended") or {}).get("chosen")) for lv in levels]
    ax_ks.plot(tp, rec, "*", color="k", ms=10, label="recommended (auto)")
    for x, y, c in zip(tp, rec, chosen, strict=True):
        if np.isfinite(y):
            ax_ks.annotate(c, (x, y), textcoords="offset points", xytext=(6, 4), fontsize=6)
    ax_gap.plot(tp, vals(lambda lv: lv, "oracle_gap"), "*", color="k", ms=10,
                label="recommended (auto)")
    ax_ks.plot(tp, vals(lambda lv: lv.get("baseline"), "ks"), "s--", color="0.35", ms=5,
               label="baseline: median ξ_n")
    ax_gap.plot(tp, vals(lambda lv: lv.get("baseline"), "oracle_gap"), "s--", color="0.35",
                ms=5, label="baseline: median ξ_n")
    ax_ks.plot(tp, vals(lambda lv: lv.get("oracle"), "ks"), "-", color="0.6", lw=3,
               alpha=0.7, label="oracle: best single ξ")
    limit = float((heavy.get("targets") or {}).get("limits", {}).get("gap_max", 0.01))
    ax_gap.axhline(limit, color="C3", ls=":", lw=1.0, label=f"target gap ≤ {limit:g}")
    ax_gap.axhline(0.0, color="0.6", lw=0.6)
    ax_ks.set_ylim(bottom=0)
    ax_ks.set_ylabel("KS, total DOS vs true ω0")
    ax_ks.set_title("(e) KS of the total DOS for every ξ (Eqs. 18, 24, 25)")
    ax_ks.legend(fontsize=7)
    ax_gap.set_ylabel("KS − KS(oracle)")
    ax_gap.set_title("(f) oracle gap")
    ax_gap.legend(fontsize=7)


def _plot_some(ax: Any, x: np.ndarray, y: np.ndarray, *args: Any, **kw: Any) -> None:
    """``ax.plot`` when ``y`` has a finite value: a series without data gets no legend entry."""
    y = np.asarray(y, dtype=float)
    if np.isfinite(y).any():
        ax.plot(x, y, *args, **kw)


def degradation_figure(datasets: Sequence[Mapping[str, Any]],
                       heavy: Mapping[str, Any] | None = None) -> Figure:
    """The comparison metrics of every level against 2πξ (log axis).

    Parameters
    ----------
    datasets : sequence of dict
        ``validation.json`` dataset entries (``xi`` with ``per_mode_true``,
        ``per_mode_true_underdamped``; ``dos``; ``dB_nn.at_recovered_xi``;
        ``omega0``), any order.

    Returns
    -------
    Figure
        (a) ξ̂/ξ (95 % interval), ξ_eff/ξ and the p16–p84 bands of ξₙ/ξ (all
        modes, underdamped modes; log when they span more than a factor 4);
        (b) KS and L1 distances, total and per class;
        (c) Pearson r of ΔB̃ at ξ̂ and the fractions inside the Fig. 6 bounds;
        (d) RMS and median |ΔB̃ error|/ω0² at ξ̂ and median |Δω0|/ω0 per class
        (log); with ``heavy`` (``validation.json`` → ``heavy_damping``) also
        (e) KS of the total DOS for every estimator, the baseline and the
        oracle and (f) the oracle gap (:func:`heavy_damping_panels`).
    """
    ds = sorted(datasets, key=lambda d: float(d["two_pi_xi_ms"]))
    tp = np.array([float(d["two_pi_xi_ms"]) for d in ds])
    xt = np.array([float(d["xi"]["true"]) for d in ds])
    if heavy:
        fig = Figure(figsize=(11.0, 12.0), layout="constrained")
        (ax1, ax2), (ax3, ax4), (ax5, ax6) = fig.subplots(3, 2, sharex=True)
        heavy_damping_panels(ax5, ax6, heavy)
        bottom = (ax5, ax6)
    else:
        fig = Figure(figsize=(11.0, 8.4), layout="constrained")
        (ax1, ax2), (ax3, ax4) = fig.subplots(2, 2, sharex=True)
        ax5 = ax6 = None
        bottom = (ax3, ax4)

    rec = _series(ds, "xi", "recovered") / xt
    lo = np.array([d["xi"]["ci95"][0] for d in ds]) / xt
    hi = np.array([d["xi"]["ci95"][1] for d in ds]) / xt
    for key, color, lab in (("per_mode_true", "0.85", "true ξₙ/ξ, all modes"),
                            ("per_mode_true_underdamped", "C2",
                             "true ξₙ/ξ, underdamped modes")):
        b0 = _series(ds, "xi", key, "p16") / xt
        b1 = _series(ds, "xi", key, "p84") / xt
        med = _series(ds, "xi", key, "median") / xt
        if key == "per_mode_true":
            ax1.fill_between(tp, b0, b1, color=color, label=f"p16–p84 of {lab}")
        else:
            _plot_some(ax1, tp, b0, "-", color=color, lw=1.0, label=f"p16–p84 of {lab}")
            _plot_some(ax1, tp, b1, "-", color=color, lw=1.0)
            _plot_some(ax1, tp, med, ":", color=color, lw=1.0, label="their median")
    ax1.errorbar(tp, rec, yerr=[np.maximum(rec - lo, 0), np.maximum(hi - rec, 0)], fmt="o",
                 color="C0", capsize=3, label="ξ̂/ξ (95 % interval)")
    _plot_some(ax1, tp, _series(ds, "xi", "first_order_effective") / xt, "s", mfc="none",
               color="C3", label="ξ_eff/ξ (first order, Eq. 6)")
    if heavy:
        hl = {lv["name"]: lv for lv in heavy["levels"]}
        for key, style, lab in (("oracle", "D", "oracle ξ/ξ (best single ξ for the DOS, "
                                                 "where ξ matters)"),
                                ("baseline", "x", "baseline ξ/ξ (median ξ_n)")):
            ents = [(hl.get(d["name"]) or {}).get(key) or {} for d in ds]
            # the oracle only where ξ changes the DOS (some root on the axis)
            y = [e.get("xi_over_true") if key != "oracle" or
                 (e.get("scan") or {}).get("xi_matters", True) else None for e in ents]
            _plot_some(ax1, tp, [np.nan if v is None else v for v in y], style, color="0.3", ms=6,
                     mfc="none", label=lab)
    ax1.axhline(1.0, color="0.4", lw=0.8)
    lo_y, hi_y = ax1.get_ylim()
    if lo_y > 0 and hi_y / lo_y > 4.0:
        # the few modes left underdamped at large ξ can have ξ_n ≫ ξ
        ax1.set_yscale("log")
        ax1.yaxis.set_minor_formatter(
            mticker.FuncFormatter(partial(log_minor_label, mantissas=(2, 3, 5, 7))))
        ax1.yaxis.set_major_formatter(mticker.FuncFormatter(plain_tick))
    ax1.set_ylabel("ξ / simulated ξ")
    ax1.set_title("(a) damping parameter against the per-mode truth")
    ax1.legend(fontsize=7)

    for key, color in (("total_vs_truth", "k"), ("underdamped", "C0"),
                       ("overdamped", "C3")):
        name = "total" if key == "total_vs_truth" else key
        _plot_some(ax2, tp, _series(ds, "dos", f"ks_{key}"), "o-", color=color, ms=4,
                 label=f"KS {name}")
        _plot_some(ax2, tp, _series(ds, "dos", f"l1_{key}"), "s--", color=color, ms=4, mfc="none",
                 label=f"L1 {name}")
    ax2.set_ylim(bottom=0)
    ax2.set_ylabel("distance to the true ω0 set")
    ax2.set_title("(b) DOS: KS (0..1) and L1 (0..2)")
    ax2.legend(fontsize=7, ncol=2)

    at = ("dB_nn", "at_recovered_xi")
    _plot_some(ax3, tp, _series(ds, *at, "pearson"), "o-", color="C0", label="Pearson r at ξ̂")
    _plot_some(ax3, tp, _series(ds, *at, "fraction_inside_bounds"), "s-", color="C1",
             label="deduced inside the bounds")
    _plot_some(ax3, tp, _series(ds, *at, "fraction_true_inside_bounds"), "^--", color="C2",
             label="re-expressed truth inside (same modes)")
    _plot_some(ax3, tp, _series(ds, *at, "fraction_all_true_inside_bounds"), "v:", color="C4",
             label="re-expressed truth inside (all modes)")
    ax3.axhline(1.0, color="0.6", lw=0.6)
    ax3.set_ylabel("r, fraction")
    ax3.set_title("(c) ΔB̃ₙₙ against the truth at ξ̂; Fig. 6 bounds")
    ax3.legend(fontsize=7)

    floor = 1e-17
    for vals, style, lab in (
            (_series(ds, *at, "rms_err_rel"), "o-C0", "ΔB̃: RMS |error|/ω0² at ξ̂"),
            (_series(ds, *at, "median_abs_err_rel"), "o--C0", "ΔB̃: median |error|/ω0² at ξ̂"),
            (_series(ds, "omega0", "underdamped", "matched", "median_abs"), "s-C2",
             "ω0: median |Δω0|/ω0, underdamped"),
            (_series(ds, "omega0", "overdamped", "matched", "median_abs"), "^-C3",
             "ω0: median |Δω0|/ω0, overdamped")):
        _plot_some(ax4, tp, np.maximum(vals, floor), style[:-2], color=style[-2:], ms=4, label=lab)
    ax4.set_yscale("log")
    ax4.set_ylabel("relative error")
    ax4.set_title(f"(d) errors (floor {floor:g})")
    ax4.legend(fontsize=7)
    for a in (ax1, ax2, ax3, ax4, ax5, ax6):
        if a is not None:
            a.set_xscale("log")
    for a in bottom:
        a.set_xlabel("simulated 2πξ  (ms)")
    fig.suptitle("How the inversion degrades as ξ grows (every number against the truth)")
    return fig


# --------------------------------------------------------------------------- all


def make_validation_figures(folder: str | os.PathLike, analysis: Any, rows: pd.DataFrame,
                            truth: pd.DataFrame, result: Mapping[str, Any], *,
                            trajectories: Sequence[Any] = ()) -> list[str]:
    """Draw and save every figure of a validation run into ``folder`` (PNG).

    Parameters
    ----------
    folder : path-like
        Existing output folder.
    analysis : invert.analysis.Analysis
        The inversion (its per-mode ``table``).
    rows : DataFrame
        ``comparison.csv``.
    truth : DataFrame
        ``truth.csv`` (``omega0`` in rad/s).
    result : dict
        ``validation.json`` content so far (``datasets``).
    trajectories : sequence of Trajectory
        For Fig. 1.

    Returns
    -------
    list of str
        File names written, :data:`FIGURE_FILES` order.
    """
    folder = Path(folder)
    band = result.get("band")
    band_khz = None if not band else tuple(v / KHZ for v in band["range_rad_s"])
    ds = list(result["datasets"])
    table = analysis.table
    edges = dos_edges(table)
    w_true = truth["omega0"].to_numpy(float)
    target = min(ds, key=lambda d: abs(np.log(d["two_pi_xi_ms"] / 0.4)))
    figs = {
        "fig1_complex_plane.png": validation_complex_plane(table, ds,
                                                           trajectories=trajectories),
        "fig2_dos_underdamped.png": validation_dos(table, ds, "underdamped", edges=edges,
                                                   truth_omega0=w_true, band_khz=band_khz),
        "fig3_dos_overdamped.png": validation_dos(table, ds, "overdamped", edges=edges,
                                                  band_khz=band_khz),
        "fig4_dos_total.png": validation_dos(table, ds, "total", edges=edges,
                                             truth_omega0=w_true, band_khz=band_khz),
        "fig5_delta_theta.png": delta_theta_figure(table, target, band_khz=band_khz),
        "fig6_deviation.png": validation_deviation(table, ds, rows),
        "fig_truth.png": truth_figure(rows, ds),
        "fig_degradation.png": degradation_figure(ds, heavy=result.get("heavy_damping")),
    }
    for fname, fig in figs.items():
        if band_khz:                      # a band validation says so on every figure
            lo, hi = band_khz
            if fname != "fig5_delta_theta.png":      # Fig. 5 zooms itself (equal axes)
                zoom_to_band(fig, lo, hi)
            sep = "\n" if fig.get_figwidth() < 6.5 else " "   # narrow: two lines
            note = (f"BAND validation (--method arnoldi):{sep}only {lo:.4g} ≤ f0, |f| ≤ "
                    f"{hi:.4g} kHz, {band['n_modes']} modes")
            title = fig.get_suptitle()
            fig.suptitle(f"{title}\n{note}" if title else note)
        save_figure(fig, folder / fname)
    return list(figs)
