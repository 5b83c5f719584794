"""Writing matplotlib figures: the one :func:`save_figure`, atomic and reproducible.

Two kinds of figure files are written by granular-dos:

* the reports' figures (``granular-dos invert``, ``poles``, ``validate``):
  ``reproducible=True`` — drawn under :data:`RC`, the layout settled before the
  first save (:func:`settle_layout`) and no dates or software stamps in the file
  (:data:`METADATA`), so two identical runs write identical bytes;
* the simulator's quick-look figures (``reproducible=False``): saved as
  matplotlib writes them, at the resolution given.

Both are written atomically (:func:`invert.common.files.atomic_path`). This is
the part of the file layer that imports matplotlib (:mod:`invert.common.files`
does not, so that commands start without it). No paper equation lives here; this
module imports nothing of the project outside :mod:`invert.common`.
"""

from __future__ import annotations

import io
import os
import textwrap
from pathlib import Path

import matplotlib
import matplotlib.pyplot as plt
from matplotlib.figure import Figure

from invert.common.files import atomic_path, write_bytes

__all__ = ["FORMATS", "METADATA", "RC", "figure_bytes", "save_figure", "settle_layout",
           "wrap_to_width"]

#: Formats of the reproducible figures.
FORMATS = ("png", "svg", "pdf")

#: rcParams that make output reproducible and legible.
RC = {
    "svg.hashsalt": "granular-dos",
    "svg.fonttype": "path",
    "font.size": 9.5,
    "axes.titlesize": 10.5,
    "legend.fontsize": 8.5,
    "figure.dpi": 100,
    "savefig.dpi": 150,
}
#: Metadata of each format that leaves out dates and software stamps.
METADATA = {
    "png": {"Software": None},
    "svg": {"Date": None, "Creator": None},
    "pdf": {"CreationDate": None, "ModDate": None, "Creator": None, "Producer": None},
}


def wrap_to_width(text: str, width_in: float, fontsize: float = 10.5) -> str:
    """``text`` with each line wrapped to fit ``width_in`` inches at ``fontsize`` points.

    Parameters
    ----------
    text : str
        The text; its own line breaks are kept.
    width_in : float
        Width available, in inches.
    fontsize : float
        Font size in points (a character is taken as 0.55 of it wide).

    Returns
    -------
    str
    """
    chars = max(20, int(width_in * 72.0 / (0.55 * fontsize)))
    return "\n".join(textwrap.fill(line, chars) for line in text.split("\n"))


def settle_layout(fig: Figure) -> None:
    """Let the layout engine and legend placement settle before the first save.

    The constrained layout converges over draws: without this, the first save of a
    figure differs (slightly) from later ones. Call it under ``matplotlib.rc_context(RC)``.

    Parameters
    ----------
    fig : Figure
        The figure (changed in place: its layout engine is frozen afterwards).
    """
    if not getattr(fig, "_granular_dos_settled", False):
        fig.draw_without_rendering()
        fig.draw_without_rendering()
        # an equal-aspect panel beside others drifts by a few 1e-5 per draw: freeze the
        # settled layout so that every save (and format) is the same picture
        fig.set_layout_engine("none")
        fig._granular_dos_settled = True


def figure_bytes(fig: Figure, fmt: str = "png", *, dpi: float | None = None) -> bytes:
    """The figure as reproducible file content (PNG or PDF bytes, SVG as UTF-8).

    Parameters
    ----------
    fig : Figure
        The figure.
    fmt : {"png", "svg", "pdf"}
        File format.
    dpi : float, optional
        Dots per inch (default :data:`RC`'s ``savefig.dpi``, 150).

    Returns
    -------
    bytes
    """
    if fmt not in FORMATS:
        raise ValueError(f"figure format must be one of {FORMATS}, got {fmt!r}")
    buf = io.BytesIO()
    with matplotlib.rc_context(RC):
        settle_layout(fig)
        if dpi is None:
            fig.savefig(buf, format=fmt, metadata=METADATA[fmt])
        else:
            fig.savefig(buf, format=fmt, metadata=METADATA[fmt], dpi=dpi)
    return buf.getvalue()


def save_figure(fig: Figure, path: str | os.PathLike, fmt: str | None = None, *,
                reproducible: bool = True, dpi: float | None = None, close: bool = False,
                mkdir: bool = False) -> Path:
    """Save a figure atomically (a temporary file beside ``path``, then ``os.replace``).

    Parameters
    ----------
    fig : Figure
        The figure.
    path : path-like
        Destination; its suffix gives the format unless ``fmt`` is given.
    fmt : str, optional
        File format (``png``, ``svg``, ``pdf`` when ``reproducible``).
    reproducible : bool
        Draw as :func:`figure_bytes` does (:data:`RC`, settled layout, no stamps);
        False: as matplotlib saves it (its default metadata).
    dpi : float, optional
        Dots per inch (default: :data:`RC`'s 150 when ``reproducible``, else matplotlib's
        ``savefig.dpi``).
    close : bool
        Close the figure afterwards (pyplot figures), also when the save fails.
    mkdir : bool
        Create the destination's folder (and its parents) first.

    Returns
    -------
    Path
        ``path``.
    """
    path = Path(path)
    fmt = (fmt or path.suffix.lstrip(".")).lower()
    try:
        if reproducible:
            if fmt not in FORMATS:
                raise ValueError(f"figure format must be one of {FORMATS}, got {fmt!r}")
            if mkdir:
                path.parent.mkdir(parents=True, exist_ok=True)
            write_bytes(path, figure_bytes(fig, fmt, dpi=dpi))
        else:
            if mkdir:
                path.parent.mkdir(parents=True, exist_ok=True)
            with atomic_path(path) as tmp:
                if dpi is None:
                    fig.savefig(tmp, format=fmt)
                else:
                    fig.savefig(tmp, format=fmt, dpi=dpi)
    finally:
        if close:
            plt.close(fig)
    return path
