"""The periodic cell: a second container kind, with no walls and no gravity.

A box of lengths L_x, L_y, L_z (a cube by default), periodic in x, y and z
(docs/jamming.md). Two spheres interact through the nearest periodic image of
their separation (the minimum-image convention, valid while every length
exceeds 4 R_max, so that no pair touches through two images); the Hertz law is
that of :mod:`simulate.model.hertz` (the paper's Eqs. 19-20 in the full-overlap
form). A contact's ``normal`` and ``distance`` are those of the minimum-image
branch vector, so the stiffness and damping matrices of Eqs. 21-22 built from
the contact list (:mod:`simulate.spectrum.matrices`) are the periodic ones
unchanged.

The pressure is the virial one, p = (1/(3V)) Σ_c F_c r_c (compression
positive, V = L_x L_y L_z), with r_c the minimum-image centre distance.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from simulate.model.contacts import Contacts
from simulate.model.hertz import hertz_force, hertz_stiffness

#: the container kind recorded in packing.json's ``container.kind``
PERIODIC_KIND = "periodic"


def normalised_aspect(aspect: tuple[float, float, float] | np.ndarray) -> tuple[float, ...]:
    """Cell proportions a_x : a_y : a_z scaled to a product of 1 (a cube: (1.0, 1.0, 1.0)).

    Parameters
    ----------
    aspect : sequence of three floats
        Proportions of the cell lengths (any positive scale).

    Returns
    -------
    tuple of float
        a_k / (a_x a_y a_z)^{1/3}, so that L_k = V^{1/3} a_k.
    """
    a = [float(v) for v in aspect]
    if len(a) != 3 or not all(math.isfinite(v) and v > 0 for v in a):
        raise ValueError(f"cell aspect must be three finite numbers > 0, got {aspect!r}")
    if a[0] == a[1] == a[2]:
        return (1.0, 1.0, 1.0)
    scale = (a[0] * a[1] * a[2]) ** (1.0 / 3.0)
    return tuple(v / scale for v in a)


@dataclass(frozen=True)
class PeriodicCell:
    """A box periodic in x, y and z, of volume ``side``³ and proportions ``aspect``.

    Attributes
    ----------
    side : float
        V^{1/3} in m (finite, > 0): the cube's side when ``aspect`` is (1, 1, 1).
    aspect : tuple of float
        L_k / V^{1/3}, k = x, y, z (product 1; :func:`normalised_aspect`).
    """

    side: float
    aspect: tuple[float, float, float] = (1.0, 1.0, 1.0)

    def __post_init__(self) -> None:
        if not (isinstance(self.side, (int, float)) and self.side > 0
                and math.isfinite(self.side)):
            raise ValueError(f"periodic cell side must be a finite length > 0 m, got {self.side!r}")
        a = tuple(float(v) for v in self.aspect)
        if len(a) != 3 or not all(math.isfinite(v) and v > 0 for v in a) \
                or abs(a[0] * a[1] * a[2] - 1.0) > 1e-9:
            raise ValueError(f"periodic cell aspect must be three numbers > 0 with product 1,"
                             f" got {self.aspect!r}")
        object.__setattr__(self, "aspect", a)

    kind = PERIODIC_KIND

    @property
    def lengths(self) -> np.ndarray:
        """(L_x, L_y, L_z) in m (a new array)."""
        return float(self.side) * np.array(self.aspect)

    @property
    def cubic(self) -> bool:
        """Whether the three lengths are equal."""
        return self.aspect == (1.0, 1.0, 1.0)

    @property
    def volume(self) -> float:
        """V = side³ = L_x L_y L_z in m³."""
        return float(self.side) ** 3

    def minimum_image(self, d: np.ndarray) -> np.ndarray:
        """The nearest periodic image of separations ``d`` (..., 3) in m (a new array)."""
        d = np.array(d, dtype=float)
        lengths = self.lengths
        d -= lengths * np.rint(d / lengths)
        return d

    def wrap(self, x: np.ndarray) -> np.ndarray:
        """Positions (N, 3) in m folded into [0, L_x) × [0, L_y) × [0, L_z) (a new array)."""
        lengths = self.lengths
        x = np.mod(np.asarray(x, dtype=float), lengths)
        x[x >= lengths] = 0.0
        return x

    def check_spheres(self, radii_max: float) -> None:
        """Raise ValueError unless every length exceeds 4 R_max (one image per touching pair).

        Parameters
        ----------
        radii_max : float
            Largest radius in m.
        """
        shortest = float(self.lengths.min())
        if not shortest > 4.0 * radii_max:
            raise ValueError(f"periodic cell length {shortest:g} m must exceed four radii of the"
                             f" largest sphere ({4 * radii_max:g} m) for the minimum-image"
                             " convention: use more spheres")

    def to_dict(self) -> dict:
        """Json-ready description (SI units)."""
        return {"kind": PERIODIC_KIND, "side": float(self.side),
                "lengths": [float(v) for v in self.lengths], "aspect": list(self.aspect),
                "side_meaning": "V^(1/3); the cube's side when the aspect is 1:1:1",
                "periodic": "xyz", "walls": {}, "gravity": None, "unit": "m",
                "image_convention": "minimum image (every length > 4 R_max)"}


def pair_candidates(positions: np.ndarray, cell: PeriodicCell,
                    cutoff: float) -> tuple[np.ndarray, np.ndarray]:
    """Pairs (i < j) whose minimum-image distance is below ``cutoff`` (m), sorted.

    Parameters
    ----------
    positions : ndarray, shape (N, 3)
        Centres in m (any image).
    cell : PeriodicCell
        The cell.
    cutoff : float
        Search radius in m (< min L/2).

    Returns
    -------
    i, j : ndarray of int
        The pairs, lexicographically sorted.
    """
    pts = cell.wrap(positions)
    tree = cKDTree(pts, boxsize=cell.lengths)
    pairs = tree.query_pairs(cutoff, output_type="ndarray")
    if pairs.size == 0:
        return np.zeros(0, dtype=np.intp), np.zeros(0, dtype=np.intp)
    lo = np.minimum(pairs[:, 0], pairs[:, 1])
    hi = np.maximum(pairs[:, 0], pairs[:, 1])
    order = np.lexsort((hi, lo))
    return lo[order].astype(np.intp), hi[order].astype(np.intp)


def pair_contacts(positions: np.ndarray, radii: np.ndarray, cell: PeriodicCell, e_star: float,
                  i: np.ndarray | None = None, j: np.ndarray | None = None) -> Contacts:
    """Hertz contacts (δ > 0) of spheres in the periodic cell, through the minimum image.

    Parameters
    ----------
    positions : ndarray, shape (N, 3)
        Centres in m.
    radii : ndarray, shape (N,)
        Radii in m.
    cell : PeriodicCell
        The cell.
    e_star : float
        Sphere-sphere contact modulus E* in Pa.
    i, j : ndarray of int, optional
        Candidate pairs (a neighbour list); default: every pair closer than
        R_i + R_j found with a periodic k-d tree.

    Returns
    -------
    Contacts
        Pair contacts only (``j > i``); ``normal`` is the unit minimum-image vector
        from i to j, ``distance`` its length (m), ``overlap`` R_i + R_j − r (m),
        ``force`` and ``stiffness`` from Eqs. 19-20 (N, N/m).
    """
    radii = np.asarray(radii, dtype=float)
    if i is None or j is None:
        i, j = pair_candidates(positions, cell, 2.0 * float(radii.max()))
    d = cell.minimum_image(positions[j] - positions[i])
    r = np.sqrt(np.einsum("ij,ij->i", d, d))
    s = radii[i] + radii[j]
    hit = r < s
    i, j, d, r, s = i[hit], j[hit], d[hit], r[hit], s[hit]
    delta = s - r
    rs = radii[i] * radii[j] / s
    return Contacts(i=i.astype(np.int64), j=j.astype(np.int64), normal=d / r[:, None],
                    overlap=delta, force=hertz_force(delta, e_star, rs),
                    stiffness=hertz_stiffness(delta, e_star, rs), distance=r)


def contact_net_forces(contacts: Contacts, n: int) -> np.ndarray:
    """Net contact force on every sphere, (N, 3) in N: −F n̂ on i, +F n̂ on j per pair.

    Parameters
    ----------
    contacts : Contacts
        Pair contacts.
    n : int
        Number of spheres.

    Returns
    -------
    ndarray, shape (N, 3)
        In N.
    """
    f = contacts.force[:, None] * contacts.normal
    out = np.empty((n, 3))
    for c in range(3):
        out[:, c] = (np.bincount(contacts.i, weights=-f[:, c], minlength=n)
                     + np.bincount(contacts.j, weights=f[:, c], minlength=n))
    return out


def virial_pressure(contacts: Contacts, cell: PeriodicCell) -> float:
    """p = (1/(3V)) Σ_c F_c r_c in Pa (compression positive).

    Parameters
    ----------
    contacts : Contacts
        Pair contacts (force in N, minimum-image distance in m).
    cell : PeriodicCell
        The cell (V = L_x L_y L_z).

    Returns
    -------
    float
        The pressure in Pa.
    """
    return float(np.sum(contacts.force * contacts.distance) / (3.0 * cell.volume))
