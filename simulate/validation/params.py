"""The parameters of a validation run (``granular-dos validate``) and their range checks.

No paper equation here: :class:`ValidationParams` holds what a validation run of
Johnson, Hu & Makse, Phys. Rev. E 91, 062208 (2015) is asked to do (the packing
of Sec. III, the damping levels ξ of Eq. 22 or B = K of Eq. 8, the estimator of
ξ of Eq. 11, the CSV unit), with the command line's defaults, and checks them
before any work (:meth:`ValidationParams.check`). The conventions of ξ and its
units are those of docs/conventions.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from invert.analysis import ESTIMATOR_CHOICES
from invert.common.errors import ParameterError
from invert.common.units import DEFAULT_XI_UNIT, XI_UNITS
from simulate.limits import check_packing_ranges, check_xi_seconds
from simulate.model.material import PRESETS
from simulate.spectrum.large import (
    AUTO_DENSE_MAX_SPHERES,
    VALIDATE_METHODS,
    check_band,
    check_im_floor,
    check_lu_ordering,
    choose_method,
)
from simulate.spectrum.solvers import xi_to_seconds

#: The paper's damping levels 2πξ in ms: 0.0008, 0.008, 0.08 (Fig. 6a) and 0.4 (Fig. 5)
#: are quoted; "a factor of 2000" overall fixes the largest at 1.6; 0.8 is our choice.
PAPER_TWO_PI_XI_MS = (0.0008, 0.008, 0.08, 0.4, 0.8, 1.6)
#: Units the measured-frequencies CSVs can be written in.
CSV_UNITS = ("kHz", "Hz", "MHz", "rad/s")
#: The damping matrices: B of Eq. 22, or B = K exactly (Eq. 8).
DAMPING_CHOICES = ("eq22", "proportional")


def check_poles_args(noise: list[float], n_freq: int) -> None:
    """Raise :class:`ParameterError` naming ``--poles-noise`` or ``--poles-freq`` when bad.

    Parameters
    ----------
    noise : list of float
        Relative noise levels ε of M̃(ω) (fractions of |M̃|, in (0, 1)).
    n_freq : int
        Frequencies of the M̃ grid (50 to 100000).
    """
    bad = [x for x in noise if not (np.isfinite(x) and 0 < x < 1)]
    if bad:
        raise ParameterError(f"--poles-noise values must be fractions of "
                             f"|M~| in (0, 1), got {bad[0]!r}")
    if not 50 <= int(n_freq) <= 100_000:
        raise ParameterError(f"--poles-freq must be between 50 and 100000, got {n_freq}")


@dataclass(frozen=True)
class ValidationParams:
    """Every option of ``granular-dos validate``, with the command line's defaults.

    The command line's ``--out`` and ``--force`` are arguments of
    :func:`simulate.validation.pipeline.run_validation` (its ``progress`` shows
    the bars); ``--threads``, ``--verbose`` and ``--version`` belong to the
    command alone.

    Attributes
    ----------
    packing : str or None
        ``PACKING_DIR``: a folder with packing.npz and packing.json; None: settle
        one from the packing attributes below.
    spheres : int
        Number of spheres (``--spheres``, 314).
    radius : float
        Mean radius in m (``--radius``, 1e-3).
    width, length : float or None
        Distance between the walls and periodic length along y in m (``--width``,
        ``--length``; None: 20 radii).
    material : str
        Grain material preset (``--material``, ``glass``).
    polydispersity : float
        Relative standard deviation of the radii (``--polydispersity``, 0).
    tol : float
        Force tolerance of the settling in units of m_i g (``--tol``, 1e-10).
    seed : int
        Seed of the packing and of the bootstrap (``--seed``, 1).
    xi : tuple of float
        Damping levels in ``xi_form`` (``--xi``; default the paper's 2πξ in ms).
    xi_form : str
        Unit of ``xi`` (``--xi-unit``, ``2pi-ms``; :data:`invert.common.units.XI_UNITS`).
    damping : str
        ``eq22`` (B of Eq. 22) or ``proportional`` (B = K) (``--damping``).
    unit : str
        Unit of the written CSVs (``--unit``, ``kHz``).
    estimator : str
        Estimate of ξ used downstream (``--estimator``, ``auto``).
    n_boot : int
        Bootstrap replicates of the ξ fit (``--n-boot``, 200; 0: none).
    trajectories : int
        Mode trajectories drawn in Fig. 1 (``--trajectories``, 3).
    no_figures : bool
        Write no figures (``--no-figures``).
    poles_noise : tuple of float or None
        Noise levels of the experimental path through M̃(ω) (``--poles-noise``).
    poles_freq : int
        Frequencies of that path's M̃ grid (``--poles-freq``, 1000).
    paper : bool
        The paper's case: claims table and animation (``--paper``; the preset itself
        is :func:`simulate.validation.paper.apply_paper_preset`).
    packings, workers : int
        Ensemble members K and local processes (``--packings``, ``--workers``, 1).
    scheduler : str or None
        Address of a dask.distributed scheduler (``--scheduler``).
    quiet : bool
        ``--quiet``: recorded as the spectrum stage's ``no_progress`` (truth.json);
        the bars follow ``run_validation``'s ``progress``.
    paper_choices : tuple of str
        The preset's sentences (what it chose and why), set by ``apply_paper_preset``.
    animation_frames : int or None
        Frames of the ``--paper`` animation (None: 64). Not a command-line option.
    method : {"auto", "dense", "arnoldi"}
        Route of the spectrum stage (``--method``): ``dense`` (all modes, the full
        truth), ``arnoldi`` (a band validation: :mod:`simulate.spectrum.band_truth`),
        ``auto`` dense up to :data:`simulate.spectrum.large.AUTO_DENSE_MAX_SPHERES`
        spheres, else arnoldi (then ``band`` is required).
    band : (float, float) or None
        ``--band LO HI`` in ``unit``: the band of ω0 and |ω| validated by ``arnoldi``.
    windows, window_roots : int
        Arnoldi: first-round windows (``--windows``, 4) and roots per window
        (``--window-roots``, 40).
    im_floor : float or None
        Arnoldi: ``--im-floor`` in ``unit`` (< 0), the windows cover only Im ω ≥ it
        (default: the depth rule of :func:`simulate.spectrum.band_truth.write_band_spectrum`).
    lu_ordering : {"auto", "nd", "mmd"}
        Arnoldi: fill-reducing ordering of the windows' sparse LU (``--lu-ordering``,
        :mod:`simulate.spectrum.ordering`; ``auto``: ``nd`` when pymetis is installed,
        else ``mmd``).
    """

    packing: str | None = None
    spheres: int = 314
    radius: float = 1e-3
    width: float | None = None
    length: float | None = None
    material: str = "glass"
    polydispersity: float = 0.0
    tol: float = 1e-10
    seed: int = 1
    xi: tuple[float, ...] = PAPER_TWO_PI_XI_MS
    xi_form: str = DEFAULT_XI_UNIT
    damping: str = "eq22"
    unit: str = "kHz"
    estimator: str = "auto"
    n_boot: int = 200
    trajectories: int = 3
    no_figures: bool = False
    poles_noise: tuple[float, ...] | None = None
    poles_freq: int = 1000
    paper: bool = False
    packings: int = 1
    workers: int = 1
    scheduler: str | None = None
    quiet: bool = False
    paper_choices: tuple[str, ...] = ()
    animation_frames: int | None = None
    method: str = "auto"
    band: tuple[float, float] | None = None
    windows: int = 4
    window_roots: int = 40
    im_floor: float | None = None
    lu_ordering: str = "auto"

    def __post_init__(self) -> None:
        # lists from a command line or a dict become tuples (the dataclass is frozen)
        object.__setattr__(self, "xi", tuple(self.xi))
        if self.poles_noise is not None:
            object.__setattr__(self, "poles_noise", tuple(self.poles_noise))
        object.__setattr__(self, "paper_choices", tuple(self.paper_choices))
        if self.band is not None:
            object.__setattr__(self, "band", tuple(self.band))

    @property
    def xi_seconds(self) -> np.ndarray:
        """The damping levels ξ in s."""
        return xi_to_seconds(list(self.xi), self.xi_form)

    @property
    def is_ensemble(self) -> bool:
        """True when the run is an ensemble (``packings`` > 1 or a ``scheduler``)."""
        return self.packings > 1 or self.scheduler is not None

    def input_files(self) -> list[Path]:
        """The input files of the run (a given packing), which the output may never replace."""
        if self.packing is None:
            return []
        return [Path(self.packing) / "packing.npz", Path(self.packing) / "packing.json"]

    def check(self) -> None:
        """Check every parameter of a single run before any work.

        Raises
        ------
        ParameterError
            Naming the first bad parameter by its command-line option.
        """
        for option, value, allowed in (("--material", self.material, sorted(PRESETS)),
                                       ("--xi-unit", self.xi_form, sorted(XI_UNITS)),
                                       ("--damping", self.damping, DAMPING_CHOICES),
                                       ("--unit", self.unit, CSV_UNITS),
                                       ("--estimator", self.estimator, ESTIMATOR_CHOICES)):
            if value not in allowed:
                raise ParameterError(f"{option}: invalid choice: {value!r} (choose "
                                     f"from {', '.join(map(repr, allowed))})")
        if self.packing is not None:
            folder = Path(self.packing)
            for name in ("packing.npz", "packing.json"):
                if not (folder / name).is_file():
                    raise ParameterError(f"PACKING_DIR {folder}: no {name} "
                                                        "(not a packing folder)")
        if self.spheres < 2:
            raise ParameterError(f"--spheres must be >= 2, got {self.spheres}")
        if self.packing is None:
            _named(check_packing_ranges, spheres=self.spheres, radius=self.radius,
                   width=self.width, length=self.length, polydispersity=self.polydispersity,
                   tol=self.tol, seed=self.seed)
        bad = [x for x in self.xi if not (math.isfinite(x) and x > 0)]
        if bad:
            raise ParameterError(f"--xi values must be finite and > 0, got {bad[0]!r}")
        if len(set(self.xi)) != len(self.xi):
            raise ParameterError("--xi values must be distinct")
        _named(check_xi_seconds, list(self.xi_seconds))
        if self.n_boot < 0:
            raise ParameterError(f"--n-boot must be >= 0, got {self.n_boot}")
        if self.estimator == "bootstrap" and self.n_boot == 0:
            raise ParameterError("--estimator bootstrap needs --n-boot > 0", option="--n-boot")
        if self.trajectories < 0:
            raise ParameterError(f"--trajectories must be >= 0, got {self.trajectories}")
        if self.poles_noise is not None:
            check_poles_args(list(self.poles_noise), self.poles_freq)
        if self.method not in VALIDATE_METHODS:
            raise ParameterError(f"--method must be one of {VALIDATE_METHODS}, got "
                                 f"{self.method!r}")
        check_band(self.band, self.unit)
        check_im_floor(self.im_floor, "arnoldi", self.unit)  # the route is checked later
        check_lu_ordering(self.lu_ordering, "arnoldi")
        for option, value, least in (("--windows", self.windows, 1),
                                     ("--window-roots", self.window_roots, 2)):
            if value < least:
                raise ParameterError(f"{option} must be >= {least}, got {value}")

    def resolved_method(self, n_spheres: int) -> str:
        """The route this run takes for a packing of ``n_spheres`` (``dense`` or ``arnoldi``).

        Parameters
        ----------
        n_spheres : int

        Returns
        -------
        str

        Raises
        ------
        ParameterError
            The one-line messages of ``simulate spectrum --method`` (``--band`` missing
            above :data:`simulate.spectrum.large.AUTO_DENSE_MAX_SPHERES` spheres or for
            ``--method arnoldi``, ``--band`` with dense), and ``--paper`` /
            ``--poles-noise``, which need the dense route; ``--lu-ordering`` other than
            ``auto`` with the dense route.
        """
        if self.method == "arnoldi" and self.band is None:
            raise ParameterError("--method arnoldi needs --band LO HI (the band of omega0 "
                                 "and |omega| it validates)")
        method = choose_method(self.method, int(n_spheres), True, self.band is not None,
                               kpm=False)
        check_im_floor(self.im_floor, method, self.unit)
        check_lu_ordering(self.lu_ordering, method)
        if method == "arnoldi":
            for option, on in (("--paper", self.paper),
                               ("--poles-noise", self.poles_noise is not None)):
                if on:
                    raise ParameterError(f"{option} needs the dense route (every mode); "
                                         "a band validation (--method arnoldi) cannot do it")
        return method

    def check_ensemble(self) -> None:
        """Check the ensemble parameters (``packings``, ``workers``, ``scheduler``).

        Raises
        ------
        ParameterError
            Naming the first bad one; also for the band options (``--band``,
            ``--im-floor``, ``--lu-ordering``, ``--method arnoldi``, or ``auto`` above
            :data:`simulate.spectrum.large.AUTO_DENSE_MAX_SPHERES` spheres): an
            ensemble's members are validated by the dense route only.
        """
        for flag, v in (("--packings", self.packings), ("--workers", self.workers)):
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise ParameterError(f"{flag} must be an integer >= 1, got {v!r}")
        if self.packings > 1 and self.packing is not None:
            raise ParameterError(f"--packings {self.packings} settles {self.packings} packings "
                f"of its own: it cannot be combined with PACKING_DIR {self.packing} (use "
                "--packings 1 to validate one given packing)")
        band_opts = [name for name, on in (("--band", self.band is not None),
                                           ("--im-floor", self.im_floor is not None),
                                           (f"--lu-ordering {self.lu_ordering}",
                                            self.lu_ordering != "auto"),
                                           ("--method arnoldi", self.method == "arnoldi"))
                     if on]
        if band_opts or (self.method == "auto" and self.spheres > AUTO_DENSE_MAX_SPHERES):
            what = (", ".join(band_opts) if band_opts else
                    f"--spheres {self.spheres} > {AUTO_DENSE_MAX_SPHERES} with --method auto "
                    "(a band validation; --method dense validates every mode)")
            raise ParameterError(
                f"{what}: an ensemble (--packings / --scheduler) validates every mode of each "
                "member by the dense route; a band validation (--method arnoldi --band LO HI) "
                "takes one PACKING_DIR (run it once per packing)")
        if self.scheduler is not None and self.workers != 1:
            raise ParameterError(f"--workers {self.workers} and --scheduler "
                                 "exclude each other (the scheduler's workers run the members)")
        seed = self.seed
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ParameterError(f"--seed must be an integer >= 0, got {seed!r}")


def _named(check, *args, **kwargs) -> None:
    """Run a check of :mod:`simulate.limits`; its ValueError becomes a ParameterError."""
    try:
        check(*args, **kwargs)
    except ParameterError:
        raise
    except ValueError as exc:
        text = str(exc)
        raise ParameterError(text) from None
