"""Parameters of an isotropically compressed periodic packing, checked before any work.

The jamming system of docs/jamming.md: N frictionless Hertz spheres (Eqs.
19-20) in a periodic cell (:mod:`simulate.model.periodic`; a cube by default,
lengths in given proportions otherwise), no gravity, no walls, bidisperse 50:50
by number with diameter ratio 1.4 by default (the mixture of O'Hern, Silbert,
Liu & Nagel, PRE 68, 011306 (2003), chosen there to avoid crystallisation; the
number fraction of small spheres is a parameter), compressed until the virial
pressure is the target one.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np

from invert.common.errors import ParameterError
from simulate.limits import MAX_SEED, MAX_SPHERES, RADIUS_RANGE, check_in
from simulate.model.material import PRESETS, Material, get_material
from simulate.model.periodic import PERIODIC_KIND, normalised_aspect

#: the pressure range of ``--pressure`` (Pa)
PRESSURE_RANGE = (1e-3, 1e10)
#: the force tolerance range (units of the mean contact force)
PERIODIC_TOL_RANGE = (1e-13, 1e-2)
#: the diameter-ratio range of ``--size-ratio``
SIZE_RATIO_RANGE = (1.0, 3.0)
#: fewest spheres of a periodic cell (the cell must exceed four radii)
MIN_PERIODIC_SPHERES = 16
#: the largest ratio of the longest to the shortest cell length of ``--cell-aspect``
MAX_CELL_ASPECT_RATIO = 20.0


@dataclass(frozen=True)
class CompressionParams:
    """Everything that defines a compressed periodic packing (SI units).

    Attributes
    ----------
    n_spheres : int
        Number of spheres N (>= 16).
    radius : float
        Radius of the small spheres in m; the large ones have ``size_ratio`` × it.
    size_ratio : float
        Diameter ratio large/small (1: monodisperse).
    small_fraction : float
        Number fraction of small spheres, 0 to 1: ⌊F N + 1/2⌋ are small (default
        0.5: ⌈N/2⌉ small, ⌊N/2⌋ large).
    cell_aspect : tuple of float
        Proportions L_x : L_y : L_z of the cell (default 1:1:1, a cube); the volume
        is set by the compression.
    pressure : float
        Target virial pressure in Pa.
    material : Material
        Grain material (default ``glass``).
    seed : int
        Seed of the random start positions.
    tol : float
        Converged when max_i |F_net,i| ≤ tol · F̄, F̄ the mean contact force.
    pressure_rtol : float
        Converged when |p − pressure| ≤ pressure_rtol · pressure.
    phi_start : float
        Packing fraction of the random start (above jamming, so it starts jammed).
    fire_tol : float
        Force tolerance (same measure as ``tol``) at which FIRE hands over to Newton.
    max_fire_steps : int
        Limit on FIRE steps over all compression steps (0: automatic, max(2·10⁵, 400 N)).
    max_compressions : int
        Limit on box rescalings.
    max_newton_steps : int
        Limit on Newton iterations per compression step.
    """

    n_spheres: int
    radius: float = 1e-3
    size_ratio: float = 1.4
    small_fraction: float = 0.5
    cell_aspect: tuple[float, float, float] = (1.0, 1.0, 1.0)
    pressure: float = 1e6
    material: Material = field(default_factory=lambda: PRESETS["glass"])
    seed: int = 1
    tol: float = 1e-9
    pressure_rtol: float = 1e-3
    phi_start: float = 0.70
    fire_tol: float = 1e-4
    max_fire_steps: int = 0
    max_compressions: int = 60
    max_newton_steps: int = 60

    def __post_init__(self) -> None:
        if isinstance(self.n_spheres, bool) or not isinstance(self.n_spheres, (int, np.integer)):
            raise ParameterError(f"n_spheres must be an integer, got {self.n_spheres!r}")
        if not MIN_PERIODIC_SPHERES <= self.n_spheres <= MAX_SPHERES:
            raise ParameterError(f"n_spheres must be between {MIN_PERIODIC_SPHERES} and"
                             f" {MAX_SPHERES} for a periodic cell, got {self.n_spheres}")
        for label, value, lo, hi in (("radius", self.radius, *RADIUS_RANGE),
                                     ("size_ratio", self.size_ratio, *SIZE_RATIO_RANGE),
                                     ("pressure", self.pressure, *PRESSURE_RANGE),
                                     ("tol", self.tol, *PERIODIC_TOL_RANGE),
                                     ("pressure_rtol", self.pressure_rtol, 1e-9, 0.5),
                                     ("phi_start", self.phi_start, 0.3, 0.9),
                                     ("fire_tol", self.fire_tol, 1e-12, 1.0)):
            if isinstance(value, bool) or not isinstance(value, (int, float, np.floating)) \
                    or not lo <= value <= hi:
                raise ParameterError(f"{label} must be a number between {lo:g} and {hi:g},"
                                 f" got {value!r}")
        for label, value in (("max_fire_steps", self.max_fire_steps),
                             ("max_compressions", self.max_compressions),
                             ("max_newton_steps", self.max_newton_steps)):
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
                raise ParameterError(f"{label} must be an integer >= 0, got {value!r}")
        if not isinstance(self.seed, (int, np.integer)) or not 0 <= self.seed <= MAX_SEED:
            raise ParameterError(f"seed must be an integer in 0..{MAX_SEED}, got {self.seed!r}")
        f = self.small_fraction
        if isinstance(f, bool) or not isinstance(f, (int, float, np.floating)) \
                or not 0.0 <= f <= 1.0:
            raise ParameterError(f"small_fraction must be a number between 0 and 1, got {f!r}")
        try:
            aspect = tuple(float(v) for v in self.cell_aspect)
            normalised_aspect(aspect)
        except (TypeError, ValueError):
            raise ParameterError(f"cell_aspect must be three finite numbers > 0, got"
                                 f" {self.cell_aspect!r}") from None
        if max(aspect) > MAX_CELL_ASPECT_RATIO * min(aspect):
            raise ParameterError(f"cell_aspect: the longest length may be at most"
                                 f" {MAX_CELL_ASPECT_RATIO:g} times the shortest, got"
                                 f" {':'.join(f'{v:g}' for v in aspect)}")
        object.__setattr__(self, "cell_aspect", aspect)
        short = self.start_shortest_length()
        r_max = float(self.radii().max())
        if not short > 4.0 * r_max:
            raise ParameterError(
                f"the start cell's shortest length, {short:.4g} m at packing fraction"
                f" {self.phi_start:g}, must exceed four radii of the largest sphere"
                f" ({4 * r_max:.4g} m, the minimum-image convention): more spheres, more"
                " large spheres or a less elongated cell")

    #: the container kind (packing.json ``params.kind`` and ``container.kind``)
    kind = PERIODIC_KIND
    #: no gravity in the periodic cell (m/s²)
    gravity = 0.0

    @classmethod
    def from_options(cls, *, spheres: int = 512, material: str = "glass", radius: float = 1e-3,
                     size_ratio: float = 1.4, small_fraction: float = 0.5,
                     cell_aspect: tuple[float, float, float] | list[float] = (1.0, 1.0, 1.0),
                     pressure: float = 1e6, seed: int = 1,
                     tol: float = 1e-9) -> CompressionParams:
        """The parameters of ``simulate packing --container periodic``, each option range-checked.

        Parameters
        ----------
        spheres : int
            N (``--spheres``), 16 to :data:`~simulate.limits.MAX_SPHERES`.
        material : str
            Preset name (``--material``).
        radius : float
            Small-sphere radius in m (``--radius``).
        size_ratio : float
            Diameter ratio large/small (``--size-ratio``), 1 to 3.
        small_fraction : float
            Number fraction of small spheres (``--small-fraction``), 0 to 1.
        cell_aspect : sequence of three floats
            Proportions of the cell lengths (``--cell-aspect AX AY AZ``), each > 0, the
            longest at most :data:`MAX_CELL_ASPECT_RATIO` times the shortest.
        pressure : float
            Target pressure in Pa (``--pressure``).
        seed : int
            Random seed (``--seed``).
        tol : float
            Force tolerance in units of the mean contact force (``--tol``).

        Returns
        -------
        CompressionParams

        Raises
        ------
        invert.common.errors.ParameterError
            A ValueError naming the option (``--pressure: must be between ...``).
        """
        if isinstance(spheres, bool) or not MIN_PERIODIC_SPHERES <= spheres <= MAX_SPHERES:
            raise ParameterError(f"--spheres: must be between {MIN_PERIODIC_SPHERES} and"
                             f" {MAX_SPHERES} for --container periodic, got {spheres}")
        check_in("--radius", radius, *RADIUS_RANGE, unit="m")
        check_in("--size-ratio", size_ratio, *SIZE_RATIO_RANGE)
        check_in("--pressure", pressure, *PRESSURE_RANGE, unit="Pa")
        check_in("--tol", tol, *PERIODIC_TOL_RANGE, unit="mean contact forces")
        if not 0 <= seed <= MAX_SEED:
            raise ParameterError(f"--seed: must be between 0 and {MAX_SEED}, got {seed}")
        check_in("--small-fraction", small_fraction, 0.0, 1.0)
        aspect = tuple(cell_aspect)
        if len(aspect) != 3 or not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                       and math.isfinite(v) and v > 0 for v in aspect):
            raise ParameterError(f"--cell-aspect: must be three finite numbers > 0 (AX AY AZ),"
                                 f" got {' '.join(str(v) for v in aspect)}")
        if max(aspect) > MAX_CELL_ASPECT_RATIO * min(aspect):
            raise ParameterError(f"--cell-aspect: the longest length may be at most"
                                 f" {MAX_CELL_ASPECT_RATIO:g} times the shortest, got"
                                 f" {' '.join(f'{v:g}' for v in aspect)}")
        try:
            return cls(n_spheres=spheres, radius=radius, size_ratio=size_ratio,
                       small_fraction=small_fraction, cell_aspect=aspect, pressure=pressure,
                       material=get_material(material), seed=seed, tol=tol)
        except ParameterError as exc:
            if str(exc).startswith("the start cell"):
                option = "--spheres" if len(set(aspect)) == 1 else "--cell-aspect"
                raise ParameterError(f"{option}: {exc} (--spheres {spheres},"
                                     f" --small-fraction {small_fraction:g},"
                                     f" --cell-aspect {' '.join(f'{v:g}' for v in aspect)})"
                                     ) from None
            raise

    @property
    def fire_step_limit(self) -> int:
        """FIRE steps allowed in all (``max_fire_steps``, or max(2·10⁵, 400 N) when 0)."""
        return int(self.max_fire_steps) or max(200_000, 400 * int(self.n_spheres))

    @property
    def n_small(self) -> int:
        """Number of small spheres, ⌊F N + 1/2⌋ (F = ``small_fraction``; ⌈N/2⌉ at F = 0.5)."""
        return int(math.floor(float(self.small_fraction) * int(self.n_spheres) + 0.5))

    def radii(self) -> np.ndarray:
        """The radii in m: :attr:`n_small` small (``radius``) then the large ones
        (``size_ratio`` × it)."""
        n_small = self.n_small
        return np.concatenate([np.full(n_small, float(self.radius)),
                               np.full(self.n_spheres - n_small,
                                       float(self.radius) * self.size_ratio)])

    def start_shortest_length(self) -> float:
        """The shortest cell length (m) at the start fraction ``phi_start``."""
        volume = float(np.sum(4.0 / 3.0 * np.pi * self.radii() ** 3)) / float(self.phi_start)
        return volume ** (1.0 / 3.0) * min(normalised_aspect(self.cell_aspect))

    def to_dict(self) -> dict:
        """Json-ready dict (SI units); ``kind`` tells it from the gravity packing's."""
        out = asdict(self)
        out["material"] = self.material.to_dict()
        out["cell_aspect"] = [float(v) for v in self.cell_aspect]
        out["kind"] = PERIODIC_KIND
        return out

    @classmethod
    def from_dict(cls, data: dict) -> CompressionParams:
        """Inverse of :meth:`to_dict`."""
        d = dict(data)
        if d.pop("kind", None) != PERIODIC_KIND:
            raise ValueError(f"kind must be {PERIODIC_KIND!r}")
        m = d.pop("material")
        if "cell_aspect" in d:
            d["cell_aspect"] = tuple(d["cell_aspect"])
        return cls(material=Material(m["name"], m["density"], m["shear_modulus"], m["poisson"]),
                   **d)


def is_periodic(params: object) -> bool:
    """Whether ``params`` describe a periodic packing (rather than the walls-and-gravity box)."""
    return getattr(params, "kind", None) == PERIODIC_KIND

