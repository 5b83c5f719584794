"""Independent net-force evaluation for the packing benchmark (judge of both codes).

Written apart from ``simulate/`` on purpose: the benchmark judges granular-dos
and LAMMPS with the same force loop, so neither code grades its own output.
It implements the frictionless Hertz law of docs/conventions.md (the paper's Eq. 19 with
x = δ/2, written in the standard form)::

    F = (4/3) E* sqrt(R*) δ^{3/2},   δ = R_i + R_j - r  (full overlap)

with E* = E / (2 (1 - ν²)) and R* = R_i R_j / (R_i + R_j) between identical
materials, and for a rigid flat wall (infinite radius and modulus)
E* = E / (1 - ν²), R* = R_i, δ = R_i - (distance from centre to wall).
Container: walls at x = 0 and x = L_x, floor z = 0, periodic in y with length
L_y, open top, gravity -g ẑ on every sphere.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree


def _check(positions, radii, masses, young, poisson, lx, ly):
    x = np.array(positions, dtype=float, copy=True)
    r = np.asarray(radii, dtype=float)
    m = np.asarray(masses, dtype=float)
    n = x.shape[0]
    if x.shape != (n, 3) or r.shape != (n,) or m.shape != (n,):
        raise ValueError(f"positions must be (N, 3) and radii, masses (N,); got {x.shape}, "
                         f"{r.shape}, {m.shape}")
    if not np.all(np.isfinite(x)):
        raise ValueError("positions must be finite")
    if young <= 0 or not -1.0 < poisson < 0.5 or lx <= 0 or ly <= 0:
        raise ValueError(f"bad parameters: young={young}, poisson={poisson}, lx={lx}, ly={ly}")
    x[:, 1] = np.mod(x[:, 1], ly)
    x[:, 1][x[:, 1] >= ly] = 0.0
    return x, r, m


def _pairs(x: np.ndarray, r: np.ndarray, ly: float):
    """Touching pairs (i, j, separation vector i→j, distance, overlap), periodic in y."""
    pts = x - np.array([x[:, 0].min(), 0.0, x[:, 2].min()])
    tree = cKDTree(pts, boxsize=[np.inf, ly, np.inf])
    pairs = tree.query_pairs(2.0 * float(r.max()), output_type="ndarray")
    if pairs.size == 0:
        e = np.zeros(0, dtype=np.intp)
        return e, e, np.zeros((0, 3)), np.zeros(0), np.zeros(0)
    i, j = pairs[:, 0], pairs[:, 1]
    d = x[j] - x[i]
    d[:, 1] -= ly * np.round(d[:, 1] / ly)
    dist = np.sqrt(np.einsum("ij,ij->i", d, d))
    delta = r[i] + r[j] - dist
    t = delta > 0
    return i[t], j[t], d[t], dist[t], delta[t]


def _walls(x: np.ndarray, r: np.ndarray, lx: float):
    """Overlaps with the walls x = 0, x = lx and the floor z = 0, each shape (N,), >= 0."""
    return (np.clip(r - x[:, 0], 0.0, None), np.clip(r - (lx - x[:, 0]), 0.0, None),
            np.clip(r - x[:, 2], 0.0, None))


def net_forces(
    positions: np.ndarray,
    radii: np.ndarray,
    masses: np.ndarray,
    *,
    young: float,
    poisson: float,
    lx: float,
    ly: float,
    gravity: float,
) -> np.ndarray:
    """Net force on every sphere: Hertz contacts, walls, floor and gravity.

    Parameters
    ----------
    positions : ndarray, shape (N, 3)
        Sphere centres in m (y need not be wrapped into [0, L_y)).
    radii, masses : ndarray, shape (N,)
        Radii in m and masses in kg.
    young : float
        Young's modulus E of the grains in Pa.
    poisson : float
        Poisson ratio ν (dimensionless).
    lx, ly : float
        Container width (walls at x = 0 and x = lx) and periodic length in y, in m.
    gravity : float
        Gravitational acceleration g in m/s² (acts along -z).

    Returns
    -------
    ndarray, shape (N, 3)
        Net force on each sphere in N.
    """
    x, r, m = _check(positions, radii, masses, young, poisson, lx, ly)
    force = np.zeros((x.shape[0], 3))
    force[:, 2] -= m * gravity
    i, j, d, dist, delta = _pairs(x, r, ly)
    e_star = young / (2.0 * (1.0 - poisson**2))
    r_star = r[i] * r[j] / (r[i] + r[j])
    f = (4.0 / 3.0) * e_star * np.sqrt(r_star) * delta**1.5
    fvec = (f / dist)[:, None] * d  # along n̂ from i to j: pushes j away from i
    np.subtract.at(force, i, fvec)
    np.add.at(force, j, fvec)
    # rigid flat walls: x = 0 pushes +x, x = lx pushes -x, the floor pushes +z
    k_wall = (4.0 / 3.0) * young / (1.0 - poisson**2) * np.sqrt(r)
    lo, hi, floor = _walls(x, r, lx)
    force[:, 0] += k_wall * (lo**1.5 - hi**1.5)
    force[:, 2] += k_wall * floor**1.5
    return force


def omega_bound(
    positions: np.ndarray,
    radii: np.ndarray,
    masses: np.ndarray,
    *,
    young: float,
    poisson: float,
    lx: float,
    ly: float,
) -> float:
    """Gershgorin bound on the largest angular frequency of M⁻¹K, in rad/s.

    ω_max² ≤ 2 max_i Σ_c k_c / m_i with k_c = dF/dδ = 2 E* sqrt(R* δ) of each
    contact of sphere i (walls included). Sets a stable MD / FIRE time step.

    Parameters
    ----------
    positions, radii, masses, young, poisson, lx, ly
        As in :func:`net_forces` (SI units).

    Returns
    -------
    float
        The bound in rad/s (tiny but > 0 when nothing touches).
    """
    x, r, m = _check(positions, radii, masses, young, poisson, lx, ly)
    i, j, _, _, delta = _pairs(x, r, ly)
    e_star = young / (2.0 * (1.0 - poisson**2))
    k = 2.0 * e_star * np.sqrt(r[i] * r[j] / (r[i] + r[j]) * delta)
    ksum = np.zeros(x.shape[0])
    np.add.at(ksum, i, k)
    np.add.at(ksum, j, k)
    e_wall = young / (1.0 - poisson**2)
    for wd in _walls(x, r, lx):
        ksum += 2.0 * e_wall * np.sqrt(r * wd)
    return float(np.sqrt(max(2.0 * float(np.max(ksum / m)), 1e-300)))


def residual(
    positions: np.ndarray,
    radii: np.ndarray,
    masses: np.ndarray,
    *,
    young: float,
    poisson: float,
    lx: float,
    ly: float,
    gravity: float,
    mask: np.ndarray | None = None,
) -> float:
    """Force residual max_i |F_net,i| / (m_i g) (dimensionless).

    Parameters
    ----------
    positions, radii, masses, young, poisson, lx, ly, gravity
        As in :func:`net_forces` (SI units).
    mask : ndarray of bool, shape (N,), optional
        Spheres to include (e.g. the non-rattlers); all spheres by default.

    Returns
    -------
    float
        The largest net force over the included spheres in units of that sphere's weight.
    """
    f = net_forces(positions, radii, masses, young=young, poisson=poisson, lx=lx, ly=ly,
                   gravity=gravity)
    rel = np.linalg.norm(f, axis=1) / (np.asarray(masses) * gravity)
    if mask is not None:
        rel = rel[np.asarray(mask, dtype=bool)]
    return float(rel.max()) if rel.size else 0.0
