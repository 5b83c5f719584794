"""Figures of an inversion, in the input's units (matplotlib, no screen needed).

Johnson, Hu & Makse, Phys. Rev. E 91, 062208 (2015):

1. :func:`complex_plane_figure` — the paper's Fig. 1: measured modes, the
   circle of Eq. 11, |ω + i/ξ| = 1/ξ, with a band from ξ's 68 % interval, the
   circles |ω| = ω_n0 of Eq. 10 for a few modes, overdamped roots on the axis.
2. :func:`dos_figure` — Figs. 2–4: the undamped DOS from underdamped modes
   (Eq. 18), from overdamped ones (Eq. 25) and the total, overlaid across
   datasets.
3. :func:`deviation_figure` — Fig. 6: ΔB̃_nn (Eq. 17) against ω0 with the
   bounds of the method (dashed).
4. :func:`xi_figure` — per-mode ξ_n = −2 Im ω_n/|ω_n|² (Eq. 11 solved for ξ)
   against |ω|, with the fitted ξ and the Rayleigh curve ξ_n = β + α/|ω|²
   (−2 Im ω = α + β|ω|²): flat means proportional damping.

Every function takes plain data — the per-mode table (modes.csv columns, SI),
the DOS table (dos.csv columns, SI) and the report's dataset entries (SI) —
and a :class:`invert.common.units.DisplayUnits`, so figures can be redrawn from the
written files alone. With cyclic input in kHz the axes are in kHz and ξ is
shown as 2πξ in ms, as in the paper.

Length: a little over 800 lines on purpose — the paper's figures of an inversion stay in
one module, because they share their colours, unit conversions, legends and layout rules.
The validation draws its own versions with the truth overlaid
(:mod:`simulate.plots.validation`); drawing both from one module is still to do.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import matplotlib

matplotlib.use("Agg")  # no screen; must precede any pyplot import anywhere
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import PathPatch  # noqa: E402
from matplotlib.path import Path as MplPath  # noqa: E402
from matplotlib.ticker import FuncFormatter  # noqa: E402

from invert.common.figure_files import RC, settle_layout, wrap_to_width  # noqa: E402
from invert.common.text import plain_text  # noqa: E402
from invert.common.units import DisplayUnits  # noqa: E402

#: Figure name -> file stem; the order is the report's.
FIGURES = ("complex_plane", "dos", "deviation", "xi_per_mode")
_COLORS = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#e377c2",
           "#17becf", "#7f7f7f", "#bcbd22")


def _color(i: int) -> str:
    return _COLORS[i % len(_COLORS)]


def _names(table: pd.DataFrame, datasets: Sequence[Mapping[str, Any]]) -> list[str]:
    names = [str(d.get("name")) for d in datasets]
    if not names:
        names = list(dict.fromkeys(table["dataset"].astype(str)))
    return names


def _by_dataset(table: pd.DataFrame, datasets: Sequence[Mapping[str, Any]]
                ) -> tuple[list[str], dict[str, Mapping[str, Any]], np.ndarray]:
    """(dataset names in panel order, name -> report entry, each table row's dataset name)."""
    return (_names(table, datasets), {str(d.get("name")): d for d in datasets},
            table["dataset"].astype(str).to_numpy())


def _xi_of(ds: Mapping[str, Any]) -> tuple[float, float, float]:
    """(ξ, lo68, hi68) in s; NaN where missing."""
    est = ds.get("xi") or {}
    v = est.get("value")
    v = float(v) if v is not None else np.nan
    lo, hi = (est.get("ci68") or [None, None])[:2]
    lo = float(lo) if lo is not None else v
    hi = float(hi) if hi is not None else v
    return v, lo, hi


def _legend_label(name: str, ds: Mapping[str, Any], units: DisplayUnits) -> str:
    v, lo, hi = _xi_of(ds)
    if not np.isfinite(v):
        return name
    f = units.xi_factor
    return f"{name}: {units.xi_symbol} = {v * f:.4g} {units.xi_unit}"


#: At most this many counted modes per dataset get the few-modes DOS view (sticks with σ
#: and the cumulative count instead of histograms).
FEW_MODES = 40
#: Above this many datasets the overlaid DOS histograms carry no error bars (dos.csv does).
MAX_ERRORBAR_DATASETS = 3
#: What a cup measurement sees (said beside a DOS of few modes).
FEW_MODES_NOTE = ("A cup shaken vertically sees only the modes that couple to vertical "
                  "shaking: counts from a few poles are not the 3N-mode DOS of the grains.")


def _circle_xy(cx: float, cy: float, r: float, t0: float, t1: float, n: int = 721
               ) -> tuple[np.ndarray, np.ndarray]:
    t = np.linspace(t0, t1, n)
    return cx + r * np.cos(t), cy + r * np.sin(t)


# --------------------------------------------------------------------------- 1. complex plane


def complex_plane_figure(
    table: pd.DataFrame,
    datasets: Sequence[Mapping[str, Any]],
    units: DisplayUnits,
    *,
    n_const_circles: int = 3,
    sigma: tuple[np.ndarray, np.ndarray] | None = None,
) -> Figure:
    """The complex plane of the measured modes (the paper's Fig. 1), and each level apart.

    Left, the paper's view (equal axes); right, −Im on a log scale against Re, so that
    lightly damped levels (Im ≈ 0 on the left) and a handful of poles are readable,
    with the given 1σ as error bars.

    Parameters
    ----------
    table : DataFrame
        Per-mode table with columns ``dataset``, ``re``, ``im`` (rad/s),
        ``class`` and ``branch`` (modes.csv).
    datasets : sequence of dict
        Report dataset entries: ``name`` and ``xi`` (``value``, ``ci68`` in s).
    units : DisplayUnits
        Axes in the input's unit (e.g. kHz for cyclic input).
    n_const_circles : int
        How many circles |ω| = |ω_n| (Eq. 10) to draw, for modes spread over
        the frequency range of the most damped dataset.
    sigma : (ndarray, ndarray), optional
        σ(Re ω), σ(Im ω) in rad/s of each row of ``table`` (NaN: none), drawn as error bars.

    Returns
    -------
    matplotlib.figure.Figure
    """
    f = units.freq_factor
    s, u = units.freq_symbol, units.freq_unit
    fig = Figure(figsize=(12.0, 6.6), layout="constrained")
    ax, axl = fig.subplots(1, 2)
    names, by_name, lab = _by_dataset(table, datasets)
    cls = table["class"].astype(str).to_numpy()
    re = table["re"].to_numpy(float) * f
    im = table["im"].to_numpy(float) * f
    branch = table["branch"].fillna("").astype(str).to_numpy() if "branch" in table else \
        np.full(len(table), "")
    absw = np.hypot(re, im)
    under = cls == "underdamped"
    over = cls == "overdamped"
    zero = cls == "zero"
    # plotted extent: underdamped modes and + branch roots; far − roots are clipped
    keep = under | (over & (branch != "-"))
    big = float(np.max(absw[keep | over], initial=0.0))
    R = float(np.max(absw[keep], initial=0.0)) or big or 1.0
    ymin = -1.08 * R
    xneg = bool(np.any(re[under] < 0))
    xmin = -1.05 * R if xneg else -0.03 * R
    xmax = 1.05 * R
    handles: list[Any] = []
    for i, name in enumerate(names):
        c = _color(i)
        sel = lab == name
        ds = by_name.get(name, {})
        xi, lo, hi = _xi_of(ds)
        ax.plot(re[sel & under], im[sel & under], "o", ms=3.2, mec="none", color=c, alpha=0.85,
                zorder=3)
        ax.plot(re[sel & over], im[sel & over], "D", ms=4.0, mfc="none", mew=1.0, color=c,
                zorder=3)
        _log_panel(axl, re, im, sel & under, sel & over, c, xi, f, sigma, xneg)
        handles.append(Line2D([], [], marker="o", ls="-", ms=4, color=c,
                              label=_legend_label(name, ds, units)))
        if np.isfinite(xi) and xi > 0:
            # Eq. 11 in display units: centre −i/ξ', radius 1/ξ' with 1/ξ' = f/ξ (rad/s -> unit)
            r = f / xi
            # parametrised about its centre (0, −r): the right half is t in [−π/2, π/2]
            x, y = _circle_xy(0.0, -r, r, *((0.0, 2 * np.pi) if xneg else
                                            (-np.pi / 2, np.pi / 2)))
            ax.plot(x, y, "-", lw=1.2, color=c, zorder=2)
            if np.isfinite(lo) and np.isfinite(hi) and lo > 0 and hi > lo:
                r_out, r_in = f / lo, f / hi
                xo, yo = _circle_xy(0.0, -r_out, r_out, 0, 2 * np.pi)
                xi_, yi_ = _circle_xy(0.0, -r_in, r_in, 2 * np.pi, 0)
                verts = np.concatenate([np.c_[xo, yo], np.c_[xi_, yi_]])
                codes = np.full(len(verts), MplPath.LINETO)
                codes[0] = codes[len(xo)] = MplPath.MOVETO
                ax.add_patch(PathPatch(MplPath(verts, codes), fc=c, ec="none", alpha=0.22,
                                       zorder=1))
    if np.any(over):
        handles.append(Line2D([], [], marker="D", mfc="none", ls="none", color="0.25",
                              label="overdamped roots (on the −Im axis)"))
    if np.any(zero):
        ax.plot(re[zero], im[zero], "x", ms=5, color="0.4", zorder=3)
        handles.append(Line2D([], [], marker="x", ls="none", color="0.4",
                              label="near-zero modes (not counted)"))
    eq11 = ("|f + i/(2πξ)| = 1/(2πξ)" if units.cyclic else "|ω + i/ξ| = 1/ξ")
    handles.append(Line2D([], [], ls="-", color="0.25", lw=1.2,
                          label=f"Eq. 11: {eq11} (fit; band: 68 % of ξ)"))
    # Eq. 10 circles for a few underdamped modes of the most damped dataset
    if n_const_circles > 0 and np.any(under):
        xis = [(_xi_of(by_name.get(n, {}))[0], n) for n in names]
        xis = [(x, n) for x, n in xis if np.isfinite(x)]
        pick_name = max(xis)[1] if xis else names[0]
        cand = np.sort(absw[under & (lab == pick_name)])
        if cand.size == 0:
            cand = np.sort(absw[under])
        q = np.linspace(0.25, 0.9, n_const_circles)
        radii = np.unique(cand[np.clip((q * (cand.size - 1)).round().astype(int), 0,
                                       cand.size - 1)])
        for rad in radii:
            x, y = _circle_xy(0.0, 0.0, rad, -np.pi if xneg else -np.pi / 2, 0.0)
            ax.plot(x, y, "--", lw=0.9, color="0.45", zorder=1.5)
        handles.append(Line2D([], [], ls="--", lw=0.9, color="0.45",
                              label=f"Eq. 10: |{s}| = const for {radii.size} modes of "
                                    f"{pick_name}"))
    below = over & (im < ymin)
    if np.any(below):
        nb = int(below.sum())
        ax.plot(np.zeros(nb), np.full(nb, ymin * 0.995), "v", ms=5, color="0.25",
                clip_on=False, zorder=4)
        handles.append(Line2D([], [], marker="v", ls="none", color="0.25",
                              label=f"{nb} overdamped roots below, down to "
                                    f"{im[below].min():.3g} {u}"))
    ax.axhline(0, color="0.6", lw=0.6, zorder=0)
    ax.axvline(0, color="0.6", lw=0.6, zorder=0)
    ax.set_xlim(xmin, xmax)
    ax.set_ylim(ymin, 0.05 * R)
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel(f"Re {s}  ({u})")
    ax.set_ylabel(f"Im {s}  ({u})")
    ax.set_title("as the paper's Fig. 1 (equal axes)", loc="left", fontsize=9.5)
    ax.grid(alpha=0.25)
    axl.set_yscale("log")
    axl.set_xlabel(f"Re {s}  ({u})")
    axl.set_ylabel(f"−Im {s}  ({u}, log scale)")
    axl.set_title("each level apart: −Im on a log scale" + (", ±1σ as given" if sigma is not
                                                            None else ""),
                  loc="left", fontsize=9.5)
    axl.grid(alpha=0.25)
    fig.legend(handles=handles, loc="outside lower center", ncol=2, framealpha=0.92,
               fontsize=8.5)
    fig.suptitle(f"Measured complex frequencies (convention e$^{{-i\\omega t}}$) and the circle "
                 f"of Eq. 11 fitted per dataset ({units.xi_symbol} in {units.xi_unit})",
                 fontsize=10.5)
    return fig


def _log_panel(ax: Any, re: np.ndarray, im: np.ndarray, under: np.ndarray, over: np.ndarray,
               c: str, xi: float, f: float, sigma: tuple[np.ndarray, np.ndarray] | None,
               xneg: bool) -> None:
    """−Im ω on a log axis against Re ω for one dataset, with its circle of Eq. 11."""
    pos = (under | over) & (im < 0)
    if sigma is not None:
        sre = np.asarray(sigma[0], dtype=float) * f
        sim = np.asarray(sigma[1], dtype=float) * f
        has = pos & (np.isfinite(sre) | np.isfinite(sim))
        if np.any(has):
            y = -im[has]
            lo = np.minimum(np.nan_to_num(sim[has]), 0.999 * y)   # the log axis keeps y > 0
            ax.errorbar(re[has], y, xerr=np.nan_to_num(sre[has]),
                        yerr=[lo, np.nan_to_num(sim[has])], fmt="none", ecolor=c,
                        elinewidth=0.8, capsize=1.5, alpha=0.8, zorder=2)
    ax.plot(re[under & pos], -im[under & pos], "o", ms=3.2, mec="none", color=c, alpha=0.85,
            zorder=3)
    ax.plot(re[over & pos], -im[over & pos], "D", ms=4.0, mfc="none", mew=1.0, color=c,
            zorder=3)
    if np.isfinite(xi) and xi > 0 and np.any(pos):
        r = f / xi
        top = float(np.max(-im[pos]))
        lo = float(np.min(-im[pos]))
        xmax = min(r, 1.15 * float(np.max(np.abs(re[pos]), initial=0.0)))
        x = np.linspace(0.0, xmax, 1500)[1:]
        root = np.sqrt(np.maximum(r * r - x * x, 0.0))
        upper = x * x / (r + root)            # −Im of the arc near 0, r − √(r² − x²), stable
        lower = r + root                      # −Im of the far arc (ξ|ω| > √2)
        for yy in (upper, lower):
            keep = (yy >= 0.3 * lo) & (yy <= 3 * max(top, lo))
            for sign in ((1.0, -1.0) if xneg else (1.0,)):
                ax.plot(sign * np.where(keep, x, np.nan), np.where(keep, yy, np.nan), "-",
                        lw=1.0, color=c, zorder=1)


# --------------------------------------------------------------------------- 2. DOS


def _plain_tick(v: float, _pos: int) -> str:
    return f"{v:g}"


def _minor_tick(v: float, _pos: int) -> str:
    if v <= 0:
        return ""
    lead = round(v / 10 ** np.floor(np.log10(v)), 6)
    return f"{v:g}" if lead in (2.0, 5.0) else ""


def _density_label(norm: str, units: DisplayUnits) -> str:
    u = units.freq_unit
    return {"count": "modes per bin", "density": f"modes per {u}",
            "area": f"fraction of modes per {u}"}.get(norm, "DOS")


def dos_figure(
    dos: pd.DataFrame,
    units: DisplayUnits,
    *,
    norm: str = "count",
    log_bins: bool = False,
    collapse: Mapping[str, Any] | None = None,
    datasets: Sequence[str] | None = None,
    table: pd.DataFrame | None = None,
) -> Figure:
    """Undamped DOS: underdamped part, overdamped part and total (Figs. 2, 3, 4).

    With at most :data:`FEW_MODES` counted modes per dataset (and ``table`` given) a
    histogram says little: the figure shows instead each mode as a stick at ω0 with its
    1σ and the cumulative count, and says what a cup measurement sees
    (:data:`FEW_MODES_NOTE`). With more than :data:`MAX_ERRORBAR_DATASETS` datasets the
    overlaid histograms carry no error bars (their Poisson σ is in dos.csv).

    Parameters
    ----------
    dos : DataFrame
        dos.csv columns: ``dataset``, ``part``, ``omega0_lo``, ``omega0_hi``
        (rad/s), ``count``, ``density``, ``density_err`` (per rad/s unless
        ``norm`` is ``count``), optionally ``density_lo``, ``density_hi`` (the
        68 % band, drawn shaded).
    units : DisplayUnits
        x axis in the input's unit; densities per that unit.
    norm : {"count", "density", "area"}
        How ``density`` was normalised.
    log_bins : bool
        Log-scaled frequency axis.
    collapse : dict, optional
        ``{"ks", "pair"}``: the largest pairwise KS distance, shown in the title.
    datasets : sequence of str, optional
        Dataset order (default: order of appearance).
    table : DataFrame, optional
        modes.csv columns (``dataset``, ``class``, ``omega0``, ``omega0_err``), for the
        few-modes view.

    Returns
    -------
    matplotlib.figure.Figure
    """
    f = units.freq_factor
    yscale = 1.0 if norm == "count" else 1.0 / f  # per rad/s -> per display unit
    names = list(datasets) if datasets else list(dict.fromkeys(dos["dataset"].astype(str)))
    if table is not None and len(table):
        counted = table[np.isfinite(table["omega0"].to_numpy(float))]
        per = counted.groupby(counted["dataset"].astype(str)).size()
        if len(per) and int(per.max()) <= FEW_MODES:
            return _few_modes_dos(counted, names, units)
    errorbars = len(names) <= MAX_ERRORBAR_DATASETS
    fig = Figure(figsize=(7.2, 8.4), layout="constrained")
    axes = fig.subplots(3, 1, sharex=True)
    titles = {"underdamped": "from underdamped modes, ω0 = |ω| (Eq. 18; Fig. 2)",
              "overdamped": "from overdamped roots, − branch, Eq. 25 (Fig. 3)",
              "total": "total = underdamped + overdamped (Fig. 4)"}
    lab = dos["dataset"].astype(str).to_numpy()
    part = dos["part"].astype(str).to_numpy()
    banded = False
    for ax, p in zip(axes, ("underdamped", "overdamped", "total"), strict=True):
        drawn = False
        for i, name in enumerate(names):
            d = dos[(lab == name) & (part == p)]
            if d.empty or not np.any(d["count"].to_numpy(float) > 0):
                continue
            lo = d["omega0_lo"].to_numpy(float) * f
            hi = d["omega0_hi"].to_numpy(float) * f
            y = d["density"].to_numpy(float) * yscale
            e = d["density_err"].to_numpy(float) * yscale
            c = _color(i)
            # earlier datasets drawn wider, so identical histograms (a collapse) stay visible
            lw = max(1.0, 2.6 - 1.6 * i / max(len(names) - 1, 1))
            ax.stairs(y, np.append(lo, hi[-1]), color=c, lw=lw, label=name)
            drawn = True
            if not errorbars:
                continue
            if "density_lo" in d and np.isfinite(d["density_lo"].to_numpy(float)).any():
                ax.stairs(d["density_hi"].to_numpy(float) * yscale, np.append(lo, hi[-1]),
                          baseline=d["density_lo"].to_numpy(float) * yscale, fill=True,
                          color=c, alpha=0.2, lw=0)
                banded = True
            # error bars dodged within the bin, one position per dataset
            shift = (i - (len(names) - 1) / 2) / max(len(names), 1) * 0.5
            if log_bins:
                mid = np.sqrt(lo * hi) * (hi / lo) ** shift
            else:
                mid = 0.5 * (lo + hi) + shift * (hi - lo)
            ax.errorbar(mid, y, yerr=e, fmt="none", ecolor=c, elinewidth=0.9, capsize=1.5,
                        alpha=0.9)
            drawn = True
        ax.set_title(titles[p], loc="left")
        ax.set_ylabel(_density_label(norm, units))
        if not drawn:
            ax.text(0.5, 0.5, f"no {p} modes", transform=ax.transAxes, ha="center",
                    va="center", color="0.4")
        ax.set_ylim(bottom=0)
        ax.grid(alpha=0.25)
        if log_bins:
            ax.set_xscale("log")
            ax.xaxis.set_major_formatter(FuncFormatter(_plain_tick))
            ax.xaxis.set_minor_formatter(FuncFormatter(_minor_tick))
    handles = [Line2D([], [], color=_color(i), lw=max(1.0, 2.6 - 1.6 * i / max(len(names) - 1, 1)),
                      label=name) for i, name in enumerate(names)]
    if handles:
        fig.legend(handles=handles, loc="outside lower center", ncol=min(len(handles), 4),
                   title="dataset", fontsize=8.5)
    axes[-1].set_xlabel(f"undamped frequency {units.freq_symbol}0  ({units.freq_unit})")
    title = ("Undamped density of states deduced from the damped modes"
             + (" (error bars: Poisson 1σ" + ("; shaded: 68 % band from the ξ of Eq. 25 and "
                                              "the modes' σ)" if banded else ")")
                if errorbars else
                f"\n({len(names)} datasets: their Poisson 1σ and 68 % band are in dos.csv, "
                "not drawn)"))
    if collapse and collapse.get("ks") is not None:
        pair = collapse.get("pair") or []
        title += (f"\ncollapse: largest Kolmogorov–Smirnov distance of ω0 between datasets "
                  f"D = {collapse['ks']:.3f}" + (f" ({' vs '.join(map(str, pair))})"
                                                 if pair else ""))
    fig.suptitle(wrap_to_width(title, 7.0), fontsize=10.5)
    return fig


def _few_modes_dos(counted: pd.DataFrame, names: Sequence[str], units: DisplayUnits) -> Figure:
    """Few modes: each counted mode a stick at ω0 ± 1σ, and the cumulative count."""
    f = units.freq_factor
    fig = Figure(figsize=(7.2, 4.6 + 0.35 * len(names)), layout="constrained")
    ax, axc = fig.subplots(2, 1, sharex=True,
                           height_ratios=[0.45 + 0.25 * len(names), 1.3])
    lab = counted["dataset"].astype(str).to_numpy()
    cls = counted["class"].astype(str).to_numpy()
    w0 = counted["omega0"].to_numpy(float) * f
    err = (counted["omega0_err"].to_numpy(float) * f if "omega0_err" in counted
           else np.full(w0.size, np.nan))
    for i, name in enumerate(names):
        c = _color(i)
        for klass, mk in (("underdamped", "o"), ("overdamped", "D")):
            sel = (lab == name) & (cls == klass)
            if not np.any(sel):
                continue
            ax.vlines(w0[sel], i - 0.32, i + 0.32, color=c, lw=1.6)
            ax.errorbar(w0[sel], np.full(sel.sum(), float(i)),
                        xerr=np.nan_to_num(err[sel]), fmt=mk, ms=4,
                        mfc=c if klass == "underdamped" else "white", color=c,
                        elinewidth=1.0, capsize=2.5)
        sel = lab == name
        xs = np.sort(w0[sel])
        if xs.size:
            axc.step(np.r_[xs[0], xs], np.r_[0, np.arange(1, xs.size + 1)], where="post",
                     color=c, lw=1.6, label=f"{name} ({xs.size} modes)")
    ax.set_yticks(range(len(names)), [str(n) for n in names])
    ax.set_ylim(-0.7, len(names) - 0.3)
    ax.set_title("each counted mode at its undamped frequency, ±1σ (filled: underdamped, "
                 "Eq. 18; open: overdamped)", loc="left", fontsize=9)
    ax.grid(alpha=0.25, axis="x")
    axc.set_ylabel(f"modes below {units.freq_symbol}0 (cumulative)")
    axc.set_xlabel(f"undamped frequency {units.freq_symbol}0  ({units.freq_unit})")
    axc.grid(alpha=0.25)
    axc.legend(loc="upper left", fontsize=8.5)
    axc.text(0.99, 0.03, wrap_to_width(FEW_MODES_NOTE, 3.6, 8), transform=axc.transAxes, ha="right",
             va="bottom", fontsize=8, color="0.25",
             bbox={"fc": "white", "ec": "0.8", "alpha": 0.9})
    fig.suptitle("Undamped modes deduced from a few damped poles (a histogram would say "
                 "little)", fontsize=10.5)
    return fig


# --------------------------------------------------------------------------- 3. deviation


def deviation_figure(
    table: pd.DataFrame,
    datasets: Sequence[Mapping[str, Any]],
    units: DisplayUnits,
) -> Figure:
    """ΔB̃_nn from Eq. 17 against ω0 with the Fig. 6 bounds dashed, one panel per dataset.

    Parameters
    ----------
    table : DataFrame
        modes.csv columns ``dataset``, ``class``, ``omega0`` (rad/s), ``dB_nn``,
        ``dB_nn_err``, ``dB_nn_lo``, ``dB_nn_hi`` ((rad/s)²), ``mode_flags``.
    datasets : sequence of dict
        Report dataset entries (for names and ξ in the panel titles).
    units : DisplayUnits
        Axes in the input's units (ΔB̃_nn/(2π)² in unit² for cyclic input).

    Returns
    -------
    matplotlib.figure.Figure
    """
    f, g = units.freq_factor, units.db_factor
    fig, axes, (names, by_name, lab) = _dataset_panels(table, datasets)
    for k, ax in enumerate(axes):
        if k >= len(names):
            ax.set_visible(False)
            continue
        name = names[k]
        c = _color(k)
        d = table[lab == name]
        w0 = d["omega0"].to_numpy(float) * f
        db = d["dB_nn"].to_numpy(float) * g
        err = d["dB_nn_err"].to_numpy(float) * g if "dB_nn_err" in d else np.zeros_like(db)
        blo = d["dB_nn_lo"].to_numpy(float) * g
        bhi = d["dB_nn_hi"].to_numpy(float) * g
        flags = d["mode_flags"].fillna("").astype(str).to_numpy() if "mode_flags" in d else \
            np.full(len(d), "")
        ok = np.isfinite(w0) & np.isfinite(db)
        flagged = ok & (np.char.find(flags.astype(str), "first_order_doubt") >= 0)
        plain = ok & ~flagged
        err = np.where(np.isfinite(err), err, 0.0)
        if np.any(plain):
            ax.errorbar(w0[plain], db[plain], yerr=err[plain], fmt="o", ms=3, color=c,
                        mec="none", elinewidth=0.7, label="ΔB̃ₙₙ (Eq. 17), ±1σ")
        if np.any(flagged):
            ax.errorbar(w0[flagged], db[flagged], yerr=err[flagged], fmt="o", ms=3.5,
                        mfc="none", color=c, elinewidth=0.7,
                        label="flagged: first order doubtful")
        b = np.isfinite(w0) & np.isfinite(blo) & np.isfinite(bhi)
        if np.any(b):
            order = np.argsort(w0[b])
            ax.plot(w0[b][order], bhi[b][order], "--", color="0.3", lw=1.0,
                    label="bounds of the method (Fig. 6)")
            ax.plot(w0[b][order], blo[b][order], "--", color="0.3", lw=1.0)
        ax.axhline(0, color="0.6", lw=0.6)
        if np.any(ok):
            span = float(np.max(np.abs(db[ok]) + err[ok]))
            bound = float(np.max(np.abs(np.r_[blo[b], bhi[b]]), initial=0.0)) if np.any(b) \
                else 0.0
            top = span * 1.25 if span > 0 else 1.0
            if 0 < bound <= 4 * top:
                top = bound * 1.08
            elif bound > 4 * top:
                ax.text(0.98, 0.03, "bounds partly off scale", transform=ax.transAxes,
                        ha="right", va="bottom", fontsize=7.5, color="0.3")
            ax.set_ylim(-top, top)
            ax.legend(loc="upper left", fontsize=7.5)
        else:
            ax.text(0.5, 0.5, "no mode with a deducible ΔB̃ₙₙ\n(circles of Eqs. 10, 11 do not "
                    "intersect)", transform=ax.transAxes, ha="center", va="center",
                    color="0.4", fontsize=8.5)
        v = _xi_of(by_name.get(name, {}))[0]
        xi_s = f", {units.xi_symbol} = {v * units.xi_factor:.4g} {units.xi_unit}" \
            if np.isfinite(v) else ""
        ax.set_title(f"{name}{xi_s}", loc="left", fontsize=9.5)
        ax.set_xlabel(f"{units.freq_symbol}0  ({units.freq_unit})")
        ax.set_ylabel(units.db_label)
        ax.grid(alpha=0.25)
    fig.suptitle(wrap_to_width("Deviation from proportional damping ΔB̃ₙₙ = ẽᵀΔB̃ẽ per mode, deduced "
                       "from Δθₙ (Eq. 17)", fig.get_figwidth() - 0.3), fontsize=10.5)
    return fig


# --------------------------------------------------------------------------- 4. ξ_n vs |ω|


def xi_figure(
    table: pd.DataFrame,
    datasets: Sequence[Mapping[str, Any]],
    units: DisplayUnits,
    *,
    sigma: tuple[np.ndarray, np.ndarray] | None = None,
) -> Figure:
    """Per-mode ξ_n = −2 Im ω/|ω|² against |ω|: the proportional-damping diagnostic.

    Parameters
    ----------
    table : DataFrame
        modes.csv columns ``dataset``, ``re``, ``im`` (rad/s), ``class``.
    datasets : sequence of dict
        Report dataset entries: ``xi`` (value, ci68 in s) and ``rayleigh``
        (``alpha`` in 1/s, ``beta`` in s).
    units : DisplayUnits
        |ω| in the input's unit, ξ as 2πξ (cyclic) or ξ in the reciprocal unit.
    sigma : (ndarray, ndarray), optional
        σ(Re ω), σ(Im ω) in rad/s per row of ``table``: error bars on ξ_n, propagated to
        first order (∂ξ_n/∂Re = 4 Re Im/|ω|⁴, ∂ξ_n/∂Im = 2(Im² − Re²)/|ω|⁴).

    Returns
    -------
    matplotlib.figure.Figure
    """
    f, fx = units.freq_factor, units.xi_factor
    fig, axes, (names, by_name, lab) = _dataset_panels(table, datasets)
    under = table["class"].astype(str).to_numpy() == "underdamped"
    w = table["re"].to_numpy(float) + 1j * table["im"].to_numpy(float)
    absw = np.abs(w)
    with np.errstate(divide="ignore", invalid="ignore"):
        xin = -2.0 * w.imag / absw**2
        if sigma is not None:
            sre, sim = (np.asarray(a, dtype=float) for a in sigma)
            xin_err = np.hypot(4 * w.real * w.imag * sre,
                               2 * (w.imag**2 - w.real**2) * sim) / absw**4
        else:
            xin_err = np.full(w.size, np.nan)
    for i, (ax, name) in enumerate(zip(axes, names, strict=False)):
        c = _color(i)
        sel = under & (lab == name) & np.isfinite(xin)
        ds = by_name.get(name, {})
        v, lo, hi = _xi_of(ds)
        y = xin[sel] * fx
        ye = xin_err[sel] * fx
        if np.any(np.isfinite(ye)):
            ax.errorbar(absw[sel] * f, y, yerr=np.nan_to_num(ye), fmt="none", ecolor=c,
                        elinewidth=0.7, alpha=0.6)
        ax.plot(absw[sel] * f, y, "o", ms=3, mec="none", color=c, alpha=0.8,
                label="ξₙ of each underdamped mode" + (" ±1σ" if np.any(np.isfinite(ye))
                                                       else ""))
        est = (ds.get("xi") or {}).get("estimator", "")
        ax.set_title(_legend_label(name, ds, units) + (f" ({est})" if est else ""), loc="left",
                     fontsize=9.5)
        if not np.any(sel):
            ax.text(0.5, 0.5, "no underdamped modes", transform=ax.transAxes, ha="center",
                    va="center", color="0.4")
            continue
        x = np.linspace(absw[sel].min(), absw[sel].max(), 300)
        span = [np.percentile(y, 1), np.percentile(y, 99)]
        if np.isfinite(v):
            ax.plot(x * f, np.full_like(x, v * fx), "-", color="0.15", lw=1.3,
                    label=f"fitted {units.xi_symbol} (band: 68 % interval)")
            if np.isfinite(lo) and np.isfinite(hi) and hi > lo:
                ax.fill_between(x * f, lo * fx, hi * fx, color="0.15", alpha=0.2, lw=0)
            span += [lo * fx, hi * fx]
        r = ds.get("rayleigh") or {}
        a, b = r.get("alpha"), r.get("beta")
        if a is not None and b is not None and np.isfinite(a) and np.isfinite(b):
            ax.plot(x * f, (b + a / x**2) * fx, ":", color="0.15", lw=1.6,
                    label="Rayleigh fit: ξₙ = β + α/|ω|²")
        low, top = float(np.min(span)), float(np.max(span))
        pad = 0.15 * (top - low) if top > low else 0.05 * abs(top) or 1.0
        ax.set_ylim(low - pad, top + pad)
        ax.set_xlabel(f"|{units.freq_symbol}|  ({units.freq_unit})")
        ax.set_ylabel(f"{units.xi_symbol}ₙ  ({units.xi_unit})")
        ax.grid(alpha=0.25)
    for ax in axes[len(names):]:
        ax.set_visible(False)
    handles, labels = axes[0].get_legend_handles_labels()
    if handles:
        fig.legend(handles, labels, loc="outside lower center", ncol=min(len(handles), 2),
                   fontsize=8)
    fig.suptitle(wrap_to_width("Per-mode damping ξₙ = −2 Im ωₙ/|ωₙ|² (Eq. 11 solved for ξ) against "
                       "|ω|:\nflat at the fitted ξ under proportional damping; a slope, or a "
                       "Rayleigh α ≠ 0, means it is not", fig.get_figwidth() - 0.3),
                 fontsize=10.5)
    return fig


def _dataset_panels(table: pd.DataFrame, datasets: Sequence[Mapping[str, Any]]
                    ) -> tuple[Figure, list[Any], tuple[list[str], dict, np.ndarray]]:
    """(figure, its panels, :func:`_by_dataset`'s triple): one panel per dataset."""
    named = _by_dataset(table, datasets)
    return (*_panels(len(named[0])), named)


def _panels(n: int) -> tuple[Figure, list[Any]]:
    """A figure with one panel per dataset (1 or 2 columns)."""
    n = max(n, 1)
    ncol = 1 if n == 1 else 2
    nrow = int(np.ceil(n / ncol))
    fig = Figure(figsize=(7.2, 2.9 * nrow + 1.3), layout="constrained")
    axes = np.atleast_1d(fig.subplots(nrow, ncol, squeeze=False)).ravel()
    return fig, list(axes)


# --------------------------------------------------------------------------- output


def _text_artists(fig: Figure) -> list[Any]:
    """Every text a draw of ``fig`` puts on the canvas (titles, labels, drawn tick labels,
    offset texts, annotations, legend entries and titles, figure texts)."""
    out: list[Any] = list(fig.texts)
    legends = list(fig.legends)
    for ax in fig.axes:
        if not ax.get_visible():
            continue
        out += [ax.title, ax._left_title, ax._right_title, ax.xaxis.label, ax.yaxis.label,
                ax.xaxis.offsetText, ax.yaxis.offsetText]
        for axis in (ax.xaxis, ax.yaxis):
            if not axis.get_visible():
                continue
            for tick in axis._update_ticks():
                out += [tick.label1, tick.label2]
        out += list(ax.texts)
        if ax.get_legend() is not None:
            legends.append(ax.get_legend())
    for leg in legends:
        if leg.get_visible():
            out += [*leg.get_texts(), leg.get_title()]
    return [t for t in out if t.get_visible() and str(t.get_text()).strip()]


def clipped_texts(fig: Figure, *, tol: float = 0.5) -> list[str]:
    """The texts of ``fig`` that a save would cut at the canvas edge (empty: nothing cut).

    Draws the figure as :func:`save_figure` does (its rcParams, layout settled) and
    compares each text's window extent (matplotlib's ``get_window_extent`` with the
    renderer) with the canvas.

    Parameters
    ----------
    fig : Figure
        The figure.
    tol : float
        Allowed overhang in pixels.

    Returns
    -------
    list of str
        ``"'text' at x0..x1 x y0..y1 px of W x H"`` for each text not wholly inside.
    """
    with matplotlib.rc_context(RC):
        if not isinstance(fig.canvas, FigureCanvasAgg):
            FigureCanvasAgg(fig)
        settle_layout(fig)
        fig.canvas.draw()
        renderer = fig.canvas.get_renderer()
        W, H = fig.bbox.width, fig.bbox.height
        bad = []
        for t in _text_artists(fig):
            bb = t.get_window_extent(renderer)
            if bb.x0 < -tol or bb.y0 < -tol or bb.x1 > W + tol or bb.y1 > H + tol:
                text = " ".join(str(t.get_text()).split())
                bad.append(f"{text[:60]!r} at {bb.x0:.0f}..{bb.x1:.0f} x {bb.y0:.0f}..{bb.y1:.0f}"
                           f" px of {W:.0f} x {H:.0f}")
    return bad


def collapse_figure(table: pd.DataFrame, joint: Mapping[str, Any], units: DisplayUnits
                    ) -> Figure:
    """``--joint``: the levels' cumulative DOS on top of each other, and every pair's KS D.

    Parameters
    ----------
    table : DataFrame
        modes.csv content (SI): the counted ``omega0`` per ``dataset``.
    joint : dict
        :func:`invert.joint.joint_summary` (``levels``, ``pairs``, ``verdict``).
    units : DisplayUnits
        x axis in the input's unit.

    Returns
    -------
    matplotlib.figure.Figure
    """
    f = units.freq_factor
    levels = [str(v) for v in joint.get("levels", [])]
    fig = Figure(figsize=(11.0, 4.9), layout="constrained")
    ax, axm = fig.subplots(1, 2, width_ratios=[1.6, 1.0])
    lab = table["dataset"].astype(str).to_numpy()
    w0 = table["omega0"].to_numpy(float)
    grid = []
    for i, name in enumerate(levels):
        x = np.sort(w0[(lab == name) & np.isfinite(w0)]) * f
        if x.size == 0:
            continue
        ax.step(x, np.arange(1, x.size + 1) / x.size, where="post", color=_color(i),
                lw=1.4, label=name)
        grid.append(x)
    if grid:
        xs = np.unique(np.concatenate(grid))
        mean = np.mean([np.searchsorted(g, xs, side="right") / g.size for g in grid], axis=0)
        ax.step(xs, mean, where="post", color="k", lw=2.2, ls="--", label="joint (mean)")
    ax.set_xlabel(f"undamped frequency {units.freq_symbol}0  ({units.freq_unit})")
    ax.set_ylabel("fraction of modes below (cumulative DOS)")
    ax.grid(alpha=0.25)
    ax.legend(fontsize=8, loc="lower right", title="level")
    n = len(levels)
    D = np.full((n, n), np.nan)
    for q in joint.get("pairs", []):
        a, b = (levels.index(str(v)) for v in q["pair"])
        D[a, b] = D[b, a] = q["ks"]
    np.fill_diagonal(D, 0.0)
    im = axm.imshow(D, cmap="viridis", vmin=0.0, vmax=max(0.1, float(np.nanmax(D))))
    axm.set_xticks(range(n), levels, rotation=45, ha="right", fontsize=8)
    axm.set_yticks(range(n), levels, fontsize=8)
    if n <= 12:
        for a in range(n):
            for b in range(n):
                if a != b and np.isfinite(D[a, b]):
                    axm.text(b, a, f"{D[a, b]:.2f}", ha="center", va="center", fontsize=7,
                             color="w" if D[a, b] < 0.6 * im.get_clim()[1] else "k")
    fig.colorbar(im, ax=axm, label="Kolmogorov–Smirnov D")
    axm.set_title("KS distance of every pair of levels", fontsize=10)
    verdict = "collapse: yes" if joint.get("collapse") else "collapse: no"
    fig.suptitle(f"Levels of one medium inverted together — {verdict} (largest D = "
                 f"{joint.get('ks_max', float('nan')):.3f}, p = "
                 f"{joint.get('pvalue_of_max', float('nan')):.2g})", fontsize=10.5)
    return fig


def make_figures(
    table: pd.DataFrame,
    dos: pd.DataFrame,
    datasets: Sequence[Mapping[str, Any]],
    units: DisplayUnits,
    *,
    norm: str = "count",
    log_bins: bool = False,
    collapse: Mapping[str, Any] | None = None,
    joint: Mapping[str, Any] | None = None,
    sigma: tuple[np.ndarray, np.ndarray] | None = None,
) -> dict[str, Figure]:
    """All four figures, keyed by :data:`FIGURES` names, and ``collapse`` with ``joint``.

    Parameters
    ----------
    table, dos : DataFrame
        modes.csv and dos.csv content (SI).
    datasets : sequence of dict
        Report dataset entries (SI).
    units : DisplayUnits
        The input's units.
    norm, log_bins, collapse
        As for :func:`dos_figure`.
    joint : dict, optional
        ``--joint``'s collapse test: adds :func:`collapse_figure`.
    sigma : (ndarray, ndarray), optional
        σ(Re ω), σ(Im ω) in rad/s of each row of ``table`` (the input's), drawn as
        error bars in the complex plane and on ξ_n.

    Returns
    -------
    dict of str to Figure
    """
    # user text is plain text in a figure: no mathtext ($), no control characters
    table, dos = table.copy(), dos.copy()
    table["dataset"] = [plain_text(x) for x in table["dataset"]]
    dos["dataset"] = [plain_text(x) for x in dos["dataset"]]
    datasets = [{**d, "name": plain_text(d.get("name"))} for d in datasets]
    with matplotlib.rc_context(RC):
        names = [str(d.get("name")) for d in datasets] or None
        out = {
            "complex_plane": complex_plane_figure(table, datasets, units, sigma=sigma),
            "dos": dos_figure(dos, units, norm=norm, log_bins=log_bins, collapse=collapse,
                              datasets=names, table=table),
            "deviation": deviation_figure(table, datasets, units),
            "xi_per_mode": xi_figure(table, datasets, units, sigma=sigma),
        }
        if joint:
            out["collapse"] = collapse_figure(table, joint, units)
        return out
