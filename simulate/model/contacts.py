"""The contact list: what a settled packing hands to the matrices of Eqs. 21-22.

A contact joins sphere ``i`` to sphere ``j`` (``j >= 0``) or to a rigid wall
(``j < 0``: :data:`FLOOR` the floor z = 0, :data:`WALL_LO` the wall x = 0,
:data:`WALL_HI` the wall x = L_x). ``normal`` is the unit vector n̂ from the
centre of ``i`` towards the centre of ``j`` (through the periodic image in y)
or towards the wall, ``overlap`` the full Hertz overlap δ > 0 in m, ``force``
the normal force F(δ) in N and ``stiffness`` dF/dδ in N/m. ``distance`` is the
centre-to-centre distance r (for a wall: the distance from the centre to the
wall), which the pre-stress term −(F/r)(I − n̂n̂) of the full Hessian needs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

FLOOR = -1
WALL_LO = -2
WALL_HI = -3
WALL_NAMES = {FLOOR: "floor", WALL_LO: "wall x=0", WALL_HI: "wall x=Lx"}


@dataclass(frozen=True)
class Contacts:
    """Contacts of a packing, one entry per contact.

    Attributes
    ----------
    i : ndarray of int, shape (c,)
        Sphere index.
    j : ndarray of int, shape (c,)
        Other sphere (``>= 0``, ``j > i``) or wall code (``< 0``).
    normal : ndarray of float, shape (c, 3)
        Unit vector from sphere ``i`` towards ``j`` or towards the wall.
    overlap : ndarray of float, shape (c,)
        Full overlap δ in m.
    force : ndarray of float, shape (c,)
        Normal force in N (repulsive, > 0).
    stiffness : ndarray of float, shape (c,)
        Contact stiffness dF/dδ in N/m.
    distance : ndarray of float, shape (c,)
        Centre-to-centre distance (sphere pairs) or centre-to-wall distance in m.
    """

    i: np.ndarray
    j: np.ndarray
    normal: np.ndarray
    overlap: np.ndarray
    force: np.ndarray
    stiffness: np.ndarray
    distance: np.ndarray

    def __len__(self) -> int:
        return int(self.i.size)

    @property
    def is_wall(self) -> np.ndarray:
        """Boolean mask of sphere-wall contacts (floor included)."""
        return self.j < 0

    def take(self, index: np.ndarray) -> Contacts:
        """The contacts ``index`` (bool mask or integer indices)."""
        return Contacts(*(getattr(self, f)[index] for f in
                          ("i", "j", "normal", "overlap", "force", "stiffness", "distance")))
