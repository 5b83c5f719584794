"""Figures of a settled packing: side view coloured by pressure, and depth profiles.

The per-sphere pressure is p_i = (1/(3V_i)) Σ_c ℓ_c F_c (Hertz forces of Eq. 19,
ℓ_c the centre-to-contact distance); the profiles compare the coarse-grained
vertical stress with the hydrostatic ρ_bulk g h of a fluid of the bed's density.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.collections import PatchCollection  # noqa: E402
from matplotlib.colors import Normalize  # noqa: E402
from matplotlib.patches import Circle  # noqa: E402

from simulate.packing.result import Packing  # noqa: E402


def side_view(packing: Packing, path: str | Path) -> Path:
    """Draw the packing seen along y (x horizontal, z up), spheres coloured by pressure.

    Spheres are drawn back to front (largest y first), so the front layer hides
    the ones behind it; rattlers are drawn hatched in grey.

    Parameters
    ----------
    packing : Packing
        The settled packing.
    path : path
        PNG file to write.

    Returns
    -------
    Path
        The file written.
    """
    pos, rad = packing.positions, packing.radii
    lx = packing.params.container.width
    p = packing.sphere_pressure()
    rat = packing.rattlers
    order = np.argsort(-pos[:, 1])
    top = float(np.max(pos[:, 2] + rad))
    fig_h = min(10.0, max(3.2, 5.0 * (top + 0.1 * lx) / lx + 1.4))
    fig, ax = plt.subplots(figsize=(7.0, fig_h))
    norm = Normalize(vmin=0.0, vmax=float(np.percentile(p[~rat], 99)) if (~rat).any() else 1.0)
    cmap = plt.get_cmap("viridis")
    patches = [Circle((pos[k, 0], pos[k, 2]), rad[k]) for k in order]
    colours = [(0.75, 0.75, 0.75, 1.0) if rat[k] else cmap(norm(p[k])) for k in order]
    coll = PatchCollection(patches, facecolors=colours, edgecolors="k", linewidths=0.3)
    ax.add_collection(coll)
    ax.axvline(0.0, color="k", lw=2)
    ax.axvline(lx, color="k", lw=2)
    ax.axhline(0.0, color="k", lw=2)
    margin = 0.05 * lx
    ax.set_xlim(-margin, lx + margin)
    ax.set_ylim(-margin, top + margin)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("z (m)")
    counts = packing.contact_counts()
    ax.set_title(f"{packing.n} {packing.params.material.name} spheres seen along y"
                 f" (periodic, L_y = {packing.params.container.length:g} m)\n"
                 f"residual {packing.residual:.1e} m g, {counts['rattlers']} rattlers (grey),"
                 f" z = {counts['z_mean']:.2f}", fontsize=9)
    sm = plt.cm.ScalarMappable(norm=norm, cmap=cmap)
    fig.colorbar(sm, ax=ax, label="sphere pressure p_i = Σ ℓF / (3V) (Pa)", shrink=0.8)
    fig.tight_layout()
    out = Path(path)
    fig.savefig(out, dpi=130)
    plt.close(fig)
    return out


def profile_figure(packing: Packing, path: str | Path) -> Path:
    """Packing fraction and stresses against depth below the free surface.

    Parameters
    ----------
    packing : Packing
        The settled packing.
    path : path
        PNG file to write.

    Returns
    -------
    Path
        The file written.
    """
    prof = packing.profiles()
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(9.0, 5.0), sharey=True)
    depth_mm = prof.depth * 1e3
    a1.plot(prof.packing_fraction, depth_mm, "o-", ms=3)
    a1.axvline(prof.phi_bulk, color="grey", ls="--", lw=1,
               label=f"bulk φ = {prof.phi_bulk:.3f}")
    a1.set_xlabel("packing fraction φ")
    a1.set_ylabel("depth below the free surface (mm)")
    a1.set_xlim(0.0, 0.8)
    a1.legend(loc="lower left", fontsize=8)
    a2.plot(prof.sigma_zz, depth_mm, "o-", ms=3, label="vertical stress σ_zz")
    a2.plot(prof.pressure, depth_mm, "s-", ms=3, label="pressure tr σ / 3")
    a2.plot(prof.hydrostatic, depth_mm, "k--", lw=1,
            label="hydrostatic ρ_bulk g h (ρ_bulk = ρ φ_bulk)")
    a2.plot(prof.overburden, depth_mm, ":", color="C3", lw=1.5,
            label="overburden ρ g ∫φ dh")
    a2.set_xlabel("stress (Pa)")
    a2.legend(loc="upper right", fontsize=8)
    a2.set_xlim(left=0.0)
    a1.invert_yaxis()
    fig.suptitle(f"{packing.n} spheres: profiles in {prof.depth.size} slabs from the free"
                 " surface to the floor", fontsize=10)
    fig.tight_layout()
    out = Path(path)
    fig.savefig(out, dpi=130)
    plt.close(fig)
    return out
