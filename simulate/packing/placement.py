"""Sphere sizes and the non-overlapping random initial placement (sequential insertion).

Before deposition (the first stage of the protocol standing in for the
paper's Sec. III settling), the spheres are dropped one by one at random
non-overlapping positions in a column above the floor: random sequential
insertion, with the column tall enough for a loose insertion packing fraction.
"""

from __future__ import annotations

import math

import numpy as np

from simulate.model.container import Container

SIZE_DISTRIBUTIONS = ("uniform", "lognormal")


def sphere_radii(n: int, radius: float, polydispersity: float = 0.0,
                 distribution: str = "uniform",
                 rng: np.random.Generator | None = None) -> np.ndarray:
    """Draw N radii with mean ``radius`` and relative standard deviation ``polydispersity``.

    Parameters
    ----------
    n : int
        Number of spheres (> 0).
    radius : float
        Mean radius in m (> 0).
    polydispersity : float, optional
        Relative standard deviation σ_R/⟨R⟩ (0: all equal).
    distribution : {"uniform", "lognormal"}, optional
        Uniform on ⟨R⟩(1 ± √3 s) (needs s < 1/√3), or lognormal with the same mean
        and relative spread (σ_ln² = ln(1 + s²)).
    rng : numpy.random.Generator, optional
        Random source (needed when polydispersity > 0).

    Returns
    -------
    ndarray, shape (n,)
        Radii in m.

    Raises
    ------
    ValueError
        On a bad parameter.
    """
    if distribution not in SIZE_DISTRIBUTIONS:
        raise ValueError(f"size distribution must be one of {SIZE_DISTRIBUTIONS},"
                         f" got {distribution!r}")
    if not (0.0 <= polydispersity < math.inf):
        raise ValueError(f"polydispersity must be >= 0, got {polydispersity!r}")
    if polydispersity == 0.0:
        return np.full(n, float(radius))
    rng = rng if rng is not None else np.random.default_rng(0)
    if distribution == "uniform":
        half = math.sqrt(3.0) * polydispersity
        if half >= 1.0:
            raise ValueError(f"uniform polydispersity must be < 1/sqrt(3) = 0.577 (radii > 0),"
                             f" got {polydispersity!r}")
        return radius * (1.0 + half * (2.0 * rng.random(n) - 1.0))
    sig2 = math.log1p(polydispersity ** 2)
    return radius * np.exp(math.sqrt(sig2) * rng.standard_normal(n) - 0.5 * sig2)


def insert_spheres(radii: np.ndarray, container: Container, rng: np.random.Generator,
                   packing_fraction: float = 0.3, gap: float = 1e-3,
                   max_tries: int = 2000) -> np.ndarray:
    """Random sequential insertion of the spheres into a column above the floor.

    Each sphere in turn (largest first) is given uniformly random positions with
    x ∈ [R, L_x − R], y ∈ [0, L_y), z ∈ [R, H − R] until it overlaps no sphere
    placed before (nor any wall) by a margin ``gap·R``. The column height H is set
    for a loose ``packing_fraction``; when a sphere finds no room in
    ``max_tries`` tries, H grows by 10 %.

    Parameters
    ----------
    radii : ndarray, shape (N,)
        Radii in m.
    container : Container
        The box (its width and periodic length).
    rng : numpy.random.Generator
        Random source.
    packing_fraction : float, optional
        Target packing fraction of the column (0 < φ ≤ 0.35).
    gap : float, optional
        Minimal clearance between surfaces, in units of the radius.
    max_tries : int, optional
        Tries per sphere before the column grows.

    Returns
    -------
    ndarray, shape (N, 3)
        Centres in m, in the input order of ``radii``.
    """
    if not 0.0 < packing_fraction <= 0.35:
        raise ValueError(f"insertion packing fraction must be in (0, 0.35], got"
                         f" {packing_fraction!r}")
    radii = np.asarray(radii, dtype=float)
    n = radii.size
    lx, ly = container.width, container.length
    rmax = float(radii.max())
    volume = float(np.sum(4.0 / 3.0 * np.pi * radii ** 3))
    height = volume / (packing_fraction * lx * ly) + 2.0 * rmax
    cell = 2.0 * rmax * (1.0 + gap)
    ncy = max(1, int(ly // cell))
    cy = ly / ncy
    grid: dict[tuple[int, int, int], list[int]] = {}
    pos = np.zeros((n, 3))
    order = np.argsort(-radii, kind="stable")
    for k in order:
        rk = radii[k]
        placed = False
        while not placed:
            for _ in range(max_tries):
                p = np.array([rk * (1 + gap) + rng.random() * (lx - 2 * rk * (1 + gap)),
                              rng.random() * ly,
                              rk * (1 + gap) + rng.random() * (height - 2 * rk * (1 + gap))])
                ix, iy, iz = int(p[0] // cell), int(p[1] // cy) % ncy, int(p[2] // cell)
                ok = True
                for ax in (ix - 1, ix, ix + 1):
                    for ay in {(iy - 1) % ncy, iy, (iy + 1) % ncy}:
                        for az in (iz - 1, iz, iz + 1):
                            for m in grid.get((ax, ay, az), ()):
                                dx = p[0] - pos[m, 0]
                                dy = p[1] - pos[m, 1]
                                dy -= ly * round(dy / ly)
                                dz = p[2] - pos[m, 2]
                                lim = (rk + radii[m]) * (1.0 + gap)
                                if dx * dx + dy * dy + dz * dz < lim * lim:
                                    ok = False
                                    break
                            if not ok:
                                break
                        if not ok:
                            break
                    if not ok:
                        break
                if ok:
                    pos[k] = p
                    grid.setdefault((ix, iy, iz), []).append(int(k))
                    placed = True
                    break
            if not placed:
                height *= 1.1
    return pos
