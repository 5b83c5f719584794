"""Structure of a periodic packing: partial radial distributions and contact numbers.

What a reader of a jammed packing looks at beside its DOS (docs/jamming.md):

* the partial radial distribution functions of a binary mixture in a periodic
  cell of volume V, with N_a spheres of species a,

      g_ab(r) = V n_ab(r, r + Δr) / (N_a N_b · (4π/3)((r + Δr)³ − r³))     (a ≠ b),
      g_aa(r) = V n_aa(r, r + Δr) / (N_a (N_a − 1)/2 · (4π/3)((r + Δr)³ − r³)),

  n_ab the number of a–b pairs whose minimum-image distance falls in the bin
  (g → 1 at large r; the coordination of a shell is ρ_b ∫ g_ab 4πr² dr);
* the contact number z_i of every sphere and its distribution P(z), with the
  rattlers (fewer than d + 1 = 4 contacts with non-rattlers) counted apart.

No equation of the paper lives here; the contacts are those of
:mod:`simulate.model.periodic`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from simulate.model.periodic import PeriodicCell

#: largest distance of the radial distribution, in diameters of the largest sphere
RDF_RANGE_DIAMETERS = 4.0


@dataclass(frozen=True)
class RadialDistribution:
    """Partial radial distribution functions of a one- or two-size packing.

    Attributes
    ----------
    edges : ndarray, shape (B + 1,)
        Bin edges in m.
    partials : dict of str to ndarray
        ``"small-small"``, ``"small-large"``, ``"large-large"`` (or ``"all"`` for
        one size) -> g(r) in each bin (dimensionless).
    pair_counts : dict of str to ndarray
        The same keys -> pairs in each bin.
    diameters : dict of str to float
        ``"small"``, ``"large"`` -> diameter in m (one key ``"all"`` for one size).
    counts : dict of str to int
        Spheres of each species.
    """

    edges: np.ndarray
    partials: dict
    pair_counts: dict
    diameters: dict
    counts: dict

    @property
    def centres(self) -> np.ndarray:
        """Bin centres in m."""
        return 0.5 * (self.edges[1:] + self.edges[:-1])


def species(radii: np.ndarray) -> np.ndarray:
    """0 for the small spheres, 1 for the large ones (all 0 when every radius is the same).

    Parameters
    ----------
    radii : ndarray, shape (N,)
        Radii in m (one or two distinct values).

    Returns
    -------
    ndarray of int, shape (N,)
    """
    radii = np.asarray(radii, dtype=float)
    values = np.unique(radii)
    if values.size > 2:
        raise ValueError(f"partial radial distributions need one or two sphere sizes, got"
                         f" {values.size}")
    return (radii > values[0]).astype(int)


def radial_distribution(positions: np.ndarray, radii: np.ndarray, cell: PeriodicCell, *,
                        r_max: float | None = None, bins: int = 200) -> RadialDistribution:
    """Partial g(r) of spheres in a periodic cell (module docstring), minimum-image distances.

    Parameters
    ----------
    positions : ndarray, shape (N, 3)
        Centres in m (any image).
    radii : ndarray, shape (N,)
        Radii in m (one or two sizes).
    cell : PeriodicCell
        The cell (V = L_x L_y L_z).
    r_max : float, optional
        Largest distance in m (default: :data:`RDF_RANGE_DIAMETERS` largest
        diameters, at most half the shortest cell length).
    bins : int, optional
        Number of bins from 0 to ``r_max`` (default 200).

    Returns
    -------
    RadialDistribution
    """
    radii = np.asarray(radii, dtype=float)
    kind = species(radii)
    half = 0.5 * float(cell.lengths.min())
    if r_max is None:
        r_max = min(RDF_RANGE_DIAMETERS * 2.0 * float(radii.max()), half)
    if not 0 < r_max <= half * (1 + 1e-12):
        raise ValueError(f"r_max must be in (0, {half:g}] m (half the shortest cell length),"
                         f" got {r_max!r}")
    pts = cell.wrap(positions)
    tree = cKDTree(pts, boxsize=cell.lengths)
    pairs = tree.query_pairs(r_max, output_type="ndarray")
    i, j = (pairs[:, 0], pairs[:, 1]) if pairs.size else (np.zeros(0, int), np.zeros(0, int))
    r = np.linalg.norm(cell.minimum_image(pts[j] - pts[i]), axis=1)
    edges = np.linspace(0.0, float(r_max), int(bins) + 1)
    shell = 4.0 / 3.0 * np.pi * (edges[1:] ** 3 - edges[:-1] ** 3)
    volume = cell.volume
    two = bool(kind.any())
    n_of = {0: int(np.sum(kind == 0)), 1: int(np.sum(kind == 1))}
    names = {(0, 0): "small-small", (0, 1): "small-large", (1, 1): "large-large"} if two \
        else {(0, 0): "all"}
    partials, counts_of = {}, {}
    lo, hi = np.minimum(kind[i], kind[j]), np.maximum(kind[i], kind[j])
    for (a, b), name in names.items():
        na, nb = n_of[a], n_of[b]
        npairs = na * (na - 1) / 2.0 if a == b else float(na * nb)
        if npairs <= 0:
            continue
        hist = np.histogram(r[(lo == a) & (hi == b)], bins=edges)[0]
        counts_of[name] = hist
        partials[name] = volume * hist / (npairs * shell)
    diam = ({"small": 2.0 * float(radii.min()), "large": 2.0 * float(radii.max())} if two
            else {"all": 2.0 * float(radii[0])})
    counts = {"small": n_of[0], "large": n_of[1]} if two else {"all": n_of[0]}
    return RadialDistribution(edges=edges, partials=partials, pair_counts=counts_of,
                              diameters=diam, counts=counts)


def contact_numbers(i: np.ndarray, j: np.ndarray, n: int) -> np.ndarray:
    """Contacts z_i of every sphere from the pair list (a pair counts at both ends).

    Parameters
    ----------
    i, j : ndarray of int
        The touching pairs.
    n : int
        Number of spheres.

    Returns
    -------
    ndarray of int, shape (N,)
    """
    return np.bincount(np.concatenate([np.asarray(i), np.asarray(j)]), minlength=n)


def contact_number_distribution(z: np.ndarray, rattlers: np.ndarray
                                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """P(z): the fraction of all spheres with z contacts, non-rattlers and rattlers apart.

    Parameters
    ----------
    z : ndarray of int, shape (N,)
        Contacts per sphere (:func:`contact_numbers`).
    rattlers : ndarray of bool, shape (N,)
        The rattlers.

    Returns
    -------
    values : ndarray of int
        z = 0 .. max z.
    nonrattler : ndarray
        Fraction of the N spheres that are non-rattlers with each z.
    rattler : ndarray
        Fraction of the N spheres that are rattlers with each z (the two sum to 1).
    """
    z = np.asarray(z, dtype=int)
    rattlers = np.asarray(rattlers, dtype=bool)
    top = int(z.max()) + 1 if z.size else 1
    n = max(z.size, 1)
    return (np.arange(top), np.bincount(z[~rattlers], minlength=top) / n,
            np.bincount(z[rattlers], minlength=top) / n)
