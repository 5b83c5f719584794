"""Figures of a periodic compressed packing: the cell with its contact network, g(r) and P(z).

``cell_view.png``: the spheres and the contact network projected along one axis
of the cell (z by default; ``simulate packing --view-axis x|y|z``; the plane's axes
are (y, z) seen along x, (x, z) along y, (x, y) along z) — the whole cell when it
is less than twice :data:`SLAB_DIAMETERS` large diameters deep along that axis,
else a slab that thick through the middle of the cell — each
contact a segment along its minimum-image branch vector drawn from both ends
(so a contact through a face shows on both sides), its width and colour the
contact force over the mean; rattlers outlined in red.

``structure.png``: (a) the partial radial distributions g_ss, g_sl, g_ll of
:func:`simulate.packing.structure.radial_distribution` against r over the small
diameter, the three contact distances marked; (b) the contact-number
distribution P(z) (non-rattlers: contacts with non-rattlers, whose mean is the
Z of the title; rattlers stacked apart), the isostatic 2d = 6 marked.
"""

from __future__ import annotations

import functools
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.collections import LineCollection, PatchCollection  # noqa: E402
from matplotlib.colors import Normalize  # noqa: E402
from matplotlib.patches import Circle, Rectangle  # noqa: E402

from invert.common.figure_files import save_figure as _save_figure  # noqa: E402
from simulate.packing.result import Packing  # noqa: E402
from simulate.packing.structure import (  # noqa: E402
    contact_number_distribution,
    contact_numbers,
    radial_distribution,
)

#: thickness of the slab drawn of a deeper cell, in large-sphere diameters
SLAB_DIAMETERS = 2.0
#: the projection axes of :func:`cell_view_figure` and, per axis, the plane's (horizontal,
#: vertical) axes
VIEW_AXES = {"x": (1, 2), "y": (0, 2), "z": (0, 1)}
#: the largest g(r) drawn (the contact peaks, near-delta functions, go beyond; the legend
#: gives their heights)
G_CLIP = 6.0

save_figure = functools.partial(_save_figure, reproducible=False, dpi=130, close=True)

#: colours of the small and the large spheres, and of the three partial g(r)
SMALL, LARGE = "#9ecae1", "#fdae6b"
PARTIAL_COLOURS = {"small-small": "#1f77b4", "small-large": "#2ca02c",
                   "large-large": "#ff7f0e", "all": "#1f77b4"}


def _title(packing: Packing) -> str:
    counts = packing.contact_counts()
    per = packing.to_json_dict()["periodic"]
    return (f"{packing.n} {packing.params.material.name} spheres, φ = "
            f"{per['packing_fraction']:.4f}, Z = {counts['z_mean_nonrattler']:.3f}"
            f" (non-rattlers), p = {per['pressure_virial']:.3g} Pa,"
            f" {counts['rattlers']} rattlers")


def cell_view_figure(packing: Packing, axis: str = "z") -> plt.Figure:
    """The cell projected along ``axis`` with its contact network (module docstring).

    Parameters
    ----------
    packing : Packing
        A periodic packing (``packing.cell`` set).
    axis : {"x", "y", "z"}
        The projection axis (:data:`VIEW_AXES`: the plane's axes).

    Returns
    -------
    matplotlib.figure.Figure

    Raises
    ------
    ValueError
        For an ``axis`` not in :data:`VIEW_AXES`.
    """
    if axis not in VIEW_AXES:
        raise ValueError(f"axis must be one of {sorted(VIEW_AXES)}, got {axis!r}")
    h, v = VIEW_AXES[axis]
    a = "xyz".index(axis)
    cell = packing.cell
    lengths = [float(x) for x in cell.lengths]
    lh, lv, la = lengths[h], lengths[v], lengths[a]
    pos = cell.wrap(packing.positions)
    rad = packing.radii
    c = packing.contacts
    rat = packing.rattlers
    t = SLAB_DIAMETERS * 2.0 * float(rad.max())
    if la < 2.0 * t:
        z0, z1 = 0.0, la
        where = f"whole cell seen along {axis}"
    else:
        z0, z1 = 0.5 * (la - t), 0.5 * (la + t)
        where = (f"slab {z0 * 1e3:.3g} < {axis} < {z1 * 1e3:.3g} mm ({SLAB_DIAMETERS:g} large"
                 f" diameters), seen along {axis}")
    in_slab = (pos[:, a] >= z0) & (pos[:, a] <= z1)
    branch = c.normal * c.distance[:, None]
    fbar = float(c.force.mean()) if len(c) else 1.0
    rel = c.force / fbar
    # each contact from both of its ends, kept when that end is in the slab
    starts = np.concatenate([pos[c.i], pos[c.j]])
    ends = np.concatenate([pos[c.i] + branch, pos[c.j] - branch])
    weight = np.concatenate([rel, rel])
    keep = np.concatenate([in_slab[c.i], in_slab[c.j]])
    segments = np.stack([starts[keep][:, [h, v]], ends[keep][:, [h, v]]], axis=1)
    weight = weight[keep]
    aspect = lv / lh
    fig, ax = plt.subplots(figsize=(7.0, min(10.0, max(4.0, 5.4 * aspect + 1.2))))
    small = rad <= rad.min() * (1 + 1e-9)
    patches = [Circle((pos[k, h], pos[k, v]), rad[k]) for k in np.flatnonzero(in_slab)]
    faces = [SMALL if small[k] else LARGE for k in np.flatnonzero(in_slab)]
    ax.add_collection(PatchCollection(patches, facecolors=faces, edgecolors="#888888",
                                      linewidths=0.3, alpha=0.45, zorder=1))
    top = float(np.percentile(weight, 99)) if weight.size else 1.0
    norm = Normalize(vmin=0.0, vmax=max(top, 1e-12))
    cmap = plt.get_cmap("inferno_r")
    lines = LineCollection(segments, linewidths=0.4 + 2.2 * np.clip(weight / top, 0, 1),
                           colors=cmap(norm(weight)), zorder=2, capstyle="round")
    ax.add_collection(lines)
    r_idx = np.flatnonzero(in_slab & rat)
    if r_idx.size:
        ax.add_collection(PatchCollection([Circle((pos[k, h], pos[k, v]), rad[k])
                                           for k in r_idx], facecolors="none",
                                          edgecolors="#d62728", linewidths=1.2, zorder=3))
    ax.add_patch(Rectangle((0, 0), lh, lv, fill=False, lw=1.2, color="k", zorder=4))
    ax.set_xlim(0.0, lh)
    ax.set_ylim(0.0, lv)
    ax.set_aspect("equal")
    ax.set_xlabel(f"{'xyz'[h]} (m)")
    ax.set_ylabel(f"{'xyz'[v]} (m)")
    ax.set_title(f"{_title(packing)}\n{where}\nred circles: rattlers; blue, orange: small,"
                 " large spheres", fontsize=8.5)
    sm = plt.cm.ScalarMappable(norm=norm, cmap=cmap)
    fig.colorbar(sm, ax=ax, label="contact force F / mean F", shrink=0.8)
    fig.tight_layout()
    return fig


def structure_figure(packing: Packing) -> plt.Figure:
    """(a) partial g(r), (b) P(z) with the rattlers apart (module docstring).

    Parameters
    ----------
    packing : Packing
        A periodic packing.

    Returns
    -------
    matplotlib.figure.Figure
    """
    bins = int(np.clip(packing.n // 4, 50, 250))  # fewer spheres, wider bins
    rdf = radial_distribution(packing.positions, packing.radii, packing.cell, bins=bins)
    d_small = min(rdf.diameters.values())
    x = rdf.centres / d_small
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10.0, 4.3),
                                 gridspec_kw={"width_ratios": [1.5, 1.0]})
    for name, g in rdf.partials.items():
        a1.plot(x, g, lw=1.0, color=PARTIAL_COLOURS[name], drawstyle="steps-mid",
                label=f"g {name.replace('-', '–')} (highest {float(g.max()):.3g})")
    if "small" in rdf.diameters:
        ratio = rdf.diameters["large"] / d_small
        for at, name in ((1.0, "small-small"), (0.5 * (1 + ratio), "small-large"),
                         (ratio, "large-large")):
            a1.axvline(at, color=PARTIAL_COLOURS[name], ls=":", lw=0.8)
    a1.axhline(1.0, color="grey", lw=0.6)
    a1.set_xlim(0.0, float(x[-1]) + 0.5 * float(x[1] - x[0]))
    g_top = max(float(g.max()) for g in rdf.partials.values())
    a1.set_ylim(0.0, min(G_CLIP, 1.05 * g_top))
    a1.set_xlabel("r / small diameter (dotted: contact distances)")
    a1.set_ylabel("g(r)")
    a1.set_title(f"(a) partial radial distributions ({len(x)} bins)", fontsize=9)
    a1.legend(fontsize=8, loc="upper right")
    c = packing.contacts
    rat = packing.rattlers
    net = ~rat[c.i] & ~rat[c.j]
    z = np.where(rat, contact_numbers(c.i, c.j, packing.n),
                 contact_numbers(c.i[net], c.j[net], packing.n))
    values, p_nr, p_rat = contact_number_distribution(z, rat)
    a2.bar(values, p_nr, color="#1f77b4", label="non-rattlers (contacts with non-rattlers)")
    some = p_rat > 0
    a2.bar(values[some], p_rat[some], bottom=p_nr[some], color="#bbbbbb", edgecolor="#d62728",
           hatch="///", label=f"rattlers ({int(rat.sum())}: < 4 such contacts)")
    counts = packing.contact_counts()
    a2.axvline(counts["z_mean_nonrattler"], color="k", lw=1.0,
               label=f"Z = {counts['z_mean_nonrattler']:.3f}")
    a2.axvline(6.0, color="k", ls="--", lw=0.8, label="isostatic 2d = 6")
    a2.set_xlabel("contacts z")
    a2.set_ylabel("P(z) (fraction of all spheres)")
    a2.set_xticks(values)
    a2.set_title("(b) contact-number distribution", fontsize=9)
    a2.legend(fontsize=7.5, loc="upper left")
    a2.set_ylim(0.0, 1.35 * float((p_nr + p_rat).max()))
    fig.suptitle(_title(packing), fontsize=9.5)
    fig.tight_layout()
    return fig


def periodic_figures(packing: Packing, folder: str | Path, *,
                     view_axis: str = "z") -> list[Path]:
    """Write ``cell_view.png`` and ``structure.png`` into ``folder``.

    Parameters
    ----------
    packing : Packing
        A periodic packing.
    folder : path
        Existing folder.
    view_axis : {"x", "y", "z"}
        The projection axis of ``cell_view.png`` (:func:`cell_view_figure`).

    Returns
    -------
    list of Path
        The files written.
    """
    folder = Path(folder)
    return [save_figure(cell_view_figure(packing, view_axis), folder / "cell_view.png"),
            save_figure(structure_figure(packing), folder / "structure.png")]
