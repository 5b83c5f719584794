"""Parameters of a packing run, checked before any work starts.

The paper's Sec. III system: N spheres of one material (Eq. 19 needs its G and
ν) in the container of :mod:`simulate.model.container` under gravity g, settled to
static equilibrium with max_i |F_net,i| ≤ tol · m_i g.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np

from invert.common.errors import ParameterError
from simulate.limits import check_packing_ranges
from simulate.model.container import Container
from simulate.model.material import PRESETS, Material, get_material
from simulate.packing.placement import SIZE_DISTRIBUTIONS

#: initial placements of :func:`simulate.packing.settle.settle`
PLACEMENTS = ("insertion", "deposition")
#: relaxations before Newton: the FIRE stiffening ladder, or (experimental) the hard-sphere
#: sequential linear programming of :mod:`simulate.packing.slp`
RELAXATIONS = ("fire", "slp")

#: softening of the first FIRE level from a ballistic-deposition bed (benchmarks/README.md):
#: the true moduli (1) took 20-30 x more FIRE steps at N = 60-120; at N = 314 and 1000,
#: seeds 1-2, 1e-4 took 20 % less CPU than the insertion protocol in sum and 1e-3 8 % more;
#: with seed 3, 1e-4 and insertion took the same (within the 2-4 x seed-to-seed scatter)
DEPOSITION_BED_SOFTENING = 1e-4

#: standard gravity in m/s² (CGPM 1901)
STANDARD_GRAVITY = 9.80665


@dataclass(frozen=True)
class PackingParams:
    """Everything that defines a settled packing (SI units).

    Attributes
    ----------
    n_spheres : int
        Number of spheres N (> 0).
    radius : float
        Mean sphere radius in m.
    container : Container
        The box; its width must exceed a diameter, its periodic length two.
    material : Material
        Grain material (default: the ``glass`` preset).
    polydispersity : float
        Relative standard deviation of the radii (0: monodisperse).
    size_distribution : {"uniform", "lognormal"}
        Radius distribution when polydisperse.
    gravity : float
        g in m/s² (> 0), along −z.
    seed : int
        Seed of the numpy Generator (radii and placement).
    tol : float
        Converged when max_i |F_net,i| / (m_i g) ≤ tol (default 1e-10).
    fire_tol : float
        Loose tolerance (same measure) at which FIRE hands over to Newton.
    insertion_fraction : float
        Packing fraction of the insertion column.
    placement : {"insertion", "deposition"}
        Start of the settling: ``"insertion"`` (default) a random sequential
        insertion gas that is deposited by damped MD; ``"deposition"`` a
        ballistic deposition with rolling (:mod:`simulate.packing.deposition`):
        a hard-sphere bed already stable against gravity, so the MD stage is
        skipped and the FIRE ladder starts at the moduli × ``deposition_softening``
        (automatic: :data:`DEPOSITION_BED_SOFTENING`).
    relaxation : {"fire", "slp"}
        How the bed is brought near its equilibrium before Newton: ``"fire"``
        (default) the MD deposition (after an insertion) and the FIRE stiffening
        ladder; ``"slp"`` (experimental) the hard-sphere relaxation by sequential
        linear programming from the placement, then the Hertz overlaps of its
        contact forces (:mod:`simulate.packing.slp`); Newton starts from there and
        FIRE (true moduli) only runs after a failed Newton attempt. Not faster than
        ``"fire"`` at N = 1000 (benchmarks/README.md).
    deposition_softening : float
        Factor (≤ 1) on the contact moduli for the deposition and the first FIRE
        run (softer grains allow a longer time step); FIRE then raises the moduli
        ×10 at a time to the true ones. 0 (default): automatic, so that impacts at
        the free-fall speed overlap by at most 5 % of a radius (with
        ``placement="deposition"``: :data:`DEPOSITION_BED_SOFTENING`).
    restitution : float
        Normal coefficient of restitution of deposition collisions (contact dashpot).
    max_deposition_time : float
        Limit on the simulated deposition time in s (0: automatic, several free-fall times).
    max_fire_steps : int
        Limit on FIRE steps (all FIRE runs together); 0 (default): automatic,
        :attr:`fire_step_limit` = max(4 × 10⁶, 400 N) — the bed's creep at the true
        moduli needs ~1.4 × 10⁶ steps at N = 10 000, and 1.5 × 10⁶ at N = 1000 for
        seed 8 of benchmarks/README.md's geometry (which 10⁶ stopped, not converged).
    max_newton_steps : int
        Limit on Newton iterations (all Newton runs together).
    """

    n_spheres: int
    radius: float = 1e-3
    container: Container = field(default_factory=lambda: Container(0.02, 0.02))
    material: Material = field(default_factory=lambda: PRESETS["glass"])
    polydispersity: float = 0.0
    size_distribution: str = "uniform"
    gravity: float = STANDARD_GRAVITY
    seed: int = 1
    tol: float = 1e-10
    fire_tol: float = 1e-2
    insertion_fraction: float = 0.3
    placement: str = "insertion"
    relaxation: str = "fire"
    deposition_softening: float = 0.0
    restitution: float = 0.2
    max_deposition_time: float = 0.0
    max_fire_steps: int = 0
    max_newton_steps: int = 300

    def __post_init__(self) -> None:
        if isinstance(self.n_spheres, bool) or not isinstance(self.n_spheres, (int, np.integer)):
            raise ParameterError(f"n_spheres must be an integer, got {self.n_spheres!r}")
        if self.n_spheres <= 0:
            raise ParameterError(f"n_spheres must be > 0, got {self.n_spheres}")
        _positive("radius", self.radius)
        _positive("gravity", self.gravity)
        _positive("tol", self.tol)
        _positive("fire_tol", self.fire_tol)
        if self.size_distribution not in SIZE_DISTRIBUTIONS:
            raise ParameterError(f"size_distribution must be one of {SIZE_DISTRIBUTIONS},"
                                 f" got {self.size_distribution!r}")
        if not (0.0 <= self.polydispersity < math.inf):
            raise ParameterError(f"polydispersity must be >= 0, got {self.polydispersity!r}")
        if self.size_distribution == "uniform" and self.polydispersity >= 1 / math.sqrt(3):
            raise ParameterError("uniform polydispersity must be < 1/sqrt(3) = 0.577 (radii > 0),"
                                 f" got {self.polydispersity!r}")
        if not 0.0 < self.insertion_fraction <= 0.35:
            raise ParameterError("insertion_fraction must be in (0, 0.35], got"
                                 f" {self.insertion_fraction!r}")
        if self.placement not in PLACEMENTS:
            raise ParameterError(f"placement must be one of {PLACEMENTS},"
                                 f" got {self.placement!r}")
        if self.relaxation not in RELAXATIONS:
            raise ParameterError(f"relaxation must be one of {RELAXATIONS},"
                                 f" got {self.relaxation!r}")
        if not 0.0 <= self.deposition_softening <= 1.0:
            raise ParameterError("deposition_softening must be in [0, 1] (0: automatic), got"
                                 f" {self.deposition_softening!r}")
        if not 0.0 < self.restitution <= 1.0:
            raise ParameterError(f"restitution must be in (0, 1], got {self.restitution!r}")
        if self.max_deposition_time < 0:
            raise ParameterError("max_deposition_time must be >= 0")
        if (isinstance(self.max_fire_steps, bool)
                or not isinstance(self.max_fire_steps, (int, np.integer))
                or self.max_fire_steps < 0):
            raise ParameterError("max_fire_steps must be an integer >= 0 (0: automatic), got"
                                 f" {self.max_fire_steps!r}")
        if not isinstance(self.seed, (int, np.integer)) or self.seed < 0:
            raise ParameterError(f"seed must be an integer >= 0, got {self.seed!r}")
        # geometry: the largest sphere must fit; the spheres must fit at any packing fraction
        rmax = self.radius * self.max_radius_factor
        volume = self.n_spheres * 4.0 / 3.0 * math.pi * self.radius ** 3 * self.volume_factor
        self.container.check_spheres(rmax, volume, monodisperse=self.polydispersity == 0)

    @classmethod
    def from_options(cls, *, spheres: int = 314, material: str = "glass", radius: float = 1e-3,
                     width: float | None = None, length: float | None = None,
                     height: float | None = None, polydispersity: float = 0.0,
                     distribution: str = "uniform", gravity: float = STANDARD_GRAVITY,
                     seed: int = 1, tol: float = 1e-10,
                     placement: str = "insertion", relaxation: str = "fire") -> PackingParams:
        """The parameters of ``granular-dos simulate packing``'s options, range-checked first.

        The options' limits (:mod:`simulate.limits`) are checked before the
        parameters are built, so that a value out of range is named by its option.

        Parameters
        ----------
        spheres : int
            Number of spheres N, 1 to :data:`~simulate.limits.MAX_SPHERES` (``--spheres``).
        material : str
            Preset name (``--material``; :data:`simulate.model.material.PRESETS`).
        radius : float
            Mean radius in m (``--radius``).
        width, length : float, optional
            Wall distance and periodic length in m (default 20 mean radii each).
        height : float, optional
            Depth of the cup in m, only checked against the spheres' volume.
        polydispersity : float
            Relative standard deviation of the radii (``--polydispersity``).
        distribution : {"uniform", "lognormal"}
            Radius distribution (``--distribution``).
        gravity : float
            g in m/s² (``--gravity``).
        seed : int
            Random seed (``--seed``).
        tol : float
            Force tolerance in units of m_i g (``--tol``).
        placement : {"insertion", "deposition"}
            Start of the settling (``--placement``).
        relaxation : {"fire", "slp"}
            The relaxation before Newton (``--relaxation``).

        Returns
        -------
        PackingParams

        Raises
        ------
        invert.common.errors.ParameterError
            Starting with the option out of range (``--radius: must be between ...``),
            or the container/parameter check that failed.
        """
        check_packing_ranges(spheres=spheres, radius=radius, width=width, length=length,
                             height=height, polydispersity=polydispersity,
                             distribution=distribution, gravity=gravity, tol=tol, seed=seed)
        side = 20.0 * radius if radius > 0 else 1.0
        container = Container(width if width is not None else side,
                              length if length is not None else side, height)
        return cls(n_spheres=spheres, radius=radius, container=container,
                   material=get_material(material), polydispersity=polydispersity,
                   size_distribution=distribution, gravity=gravity, seed=seed, tol=tol,
                   placement=placement, relaxation=relaxation)

    @property
    def fire_step_limit(self) -> int:
        """FIRE steps allowed in all (``max_fire_steps``, or max(4 × 10⁶, 400 N) when it is 0)."""
        if self.max_fire_steps:
            return int(self.max_fire_steps)
        return max(4_000_000, 400 * int(self.n_spheres))

    @property
    def max_radius_factor(self) -> float:
        """Bound on R_max/⟨R⟩ used by the geometry checks (exact for uniform sizes)."""
        if self.polydispersity == 0:
            return 1.0
        if self.size_distribution == "uniform":
            return 1.0 + math.sqrt(3.0) * self.polydispersity
        return 1.0  # lognormal radii are unbounded; the drawn radii are checked again

    @property
    def volume_factor(self) -> float:
        """⟨R³⟩/⟨R⟩³ of the size distribution."""
        s2 = self.polydispersity ** 2
        if self.polydispersity == 0:
            return 1.0
        if self.size_distribution == "uniform":
            return 1.0 + 3.0 * s2
        return (1.0 + s2) ** 3

    def to_dict(self) -> dict:
        """Json-ready dict (SI units)."""
        out = asdict(self)
        out["container"] = self.container.to_dict()
        out["material"] = self.material.to_dict()
        return out

    @classmethod
    def from_dict(cls, data: dict) -> PackingParams:
        """Inverse of :meth:`to_dict`."""
        d = dict(data)
        c = d.pop("container")
        m = d.pop("material")
        return cls(container=Container(c["width"], c["length"], c.get("height")),
                   material=Material(m["name"], m["density"], m["shear_modulus"], m["poisson"]),
                   **d)


def _positive(label: str, value: float) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating)) \
            or not (0 < value < math.inf):
        raise ParameterError(f"{label} must be a finite number > 0, got {value!r}")
