"""Figure of the effective mass M̃(ω) of the grains (see simulate.spectrum.effective_mass).

|M̃|, Re M̃ and Im M̃ against frequency (Hz or kHz), in kg or normalised by
the grain mass M_grains; one curve per ξ. Convention e^{-iωt}: Im M̃ ≥ 0.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from invert.common.figure_files import save_figure as _save_figure  # noqa: E402
from simulate.spectrum.effective_mass import EffectiveMass  # noqa: E402

__all__ = ["effective_mass_figure", "save_figure"]

_SCALE = {"Hz": 1.0, "kHz": 1e-3}


def effective_mass_figure(results: EffectiveMass | Sequence[EffectiveMass], *,
                          unit: str = "kHz", normalise: bool = True) -> plt.Figure:
    """Plot |M̃|, Re M̃ and Im M̃ against frequency.

    Parameters
    ----------
    results : EffectiveMass or sequence of EffectiveMass
        Spectra, one per ξ.
    unit : {"Hz", "kHz"}
        Frequency unit of the x axis.
    normalise : bool
        Plot M̃/M_grains (dimensionless) instead of kg.

    Returns
    -------
    matplotlib.figure.Figure
        Two panels: |M̃| on top, Re and Im below; the legend gives 2πξ in ms.
    """
    if unit not in _SCALE:
        raise ValueError(f"unit must be one of {sorted(_SCALE)}, got {unit!r}")
    items = [results] if isinstance(results, EffectiveMass) else list(results)
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(7.0, 6.5), sharex=True,
                                      layout="constrained")
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for k, r in enumerate(items):
        f = np.asarray(r.omega).real / (2 * np.pi) * _SCALE[unit]
        y = r.normalised if normalise else r.mass
        c = colours[k % len(colours)]
        label = f"2πξ = {2e3 * np.pi * r.xi:.3g} ms"
        top.plot(f, np.abs(y), color=c, label=label)
        bottom.plot(f, y.real, color=c, label=f"Re, {label}")
        bottom.plot(f, y.imag, color=c, ls="--", label=f"Im, {label}")
    ylab = r"$\tilde M / M_{\rm grains}$" if normalise else r"$\tilde M$ (kg)"
    top.set_ylabel("|" + ylab + "|" if normalise else r"$|\tilde M|$ (kg)")
    bottom.set_ylabel(("Re (solid), Im (dashed) of " + ylab) if normalise else
                      r"Re $\tilde M$ (solid), Im $\tilde M$ (dashed)  (kg)")
    bottom.set_xlabel(f"frequency ({unit})")
    bottom.axhline(0.0, color="0.6", lw=0.6)
    top.set_title("Effective mass of the grains, cup driven vertically (e$^{-i\\omega t}$)")
    top.legend(fontsize=8)
    bottom.legend(fontsize=7, ncol=2)
    for ax in (top, bottom):
        ax.grid(alpha=0.3)
    return fig


#: Save a figure atomically (its folder made if missing) and close it; 150 dpi by default.
save_figure = functools.partial(_save_figure, reproducible=False, dpi=150, close=True,
                                mkdir=True)
