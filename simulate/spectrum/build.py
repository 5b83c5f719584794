"""The spectrum and the effective mass of a settled packing, as the commands write them.

From a packing folder: K (Eq. 21, or the full Hessian with the pre-stress term),
B (Eq. 22, or B = K), the undamped spectrum of K̃ (Eq. 9), all 6N damped roots of
Eq. 23 at every ξ, and the truth (ω0, ΔB̃_nn of Eq. 15, ξ_nc) beside the
measured-frequencies CSVs in invert's format (docs/csv_contract.md). The files
and their columns are listed in docs/outputs.md; the conventions (e^{-iωt},
ξ in s, 2πξ in ms as the paper quotes it) in docs/conventions.md.

:class:`SpectrumParams` holds every option of ``simulate spectrum`` (same names,
same defaults); :func:`build_spectrum` is the one library call the command makes.
:class:`EffectiveMassParams` and :func:`compute_effective_mass` are the same for
``simulate effective-mass`` (M̃(ω) of :mod:`simulate.spectrum.effective_mass`).
"""

from __future__ import annotations

import json
import time
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any

import numpy as np
from tqdm.auto import tqdm

from invert.common.errors import InputError, ParameterError
from invert.common.files import file_sha256, write_text
from invert.common.output import check_out, publish
from invert.common.units import DEFAULT_XI_UNIT
from invert.common.versions import __version__
from simulate.limits import MAX_FREQUENCIES, MAX_FREQUENCY_HZ, check_memory, check_xi_seconds
from simulate.packing.result import Packing, software_versions
from simulate.plots.effective_mass import effective_mass_figure
from simulate.plots.effective_mass import save_figure as save_effmass_figure
from simulate.plots.spectrum import complex_plane_figure, dos_figure
from simulate.plots.spectrum import save_figure as save_spectrum_figure
from simulate.spectrum.band_truth import write_band_spectrum
from simulate.spectrum.effective_mass import SCHEMA as EFFECTIVE_MASS_SCHEMA
from simulate.spectrum.effective_mass import (
    effective_mass,
    effective_mass_lanczos,
    frequency_grid,
    write_csv,
)
from simulate.spectrum.large import (
    check_band,
    check_im_floor,
    check_lu_ordering,
    choose_method,
    damping_ratio,
    write_large,
)
from simulate.spectrum.matrices import (
    damping_matrix,
    mass_normalise,
    mean_stiffness,
    save_matrix,
    stiffness_matrix,
)
from simulate.spectrum.solvers import (
    AXIS_RTOL,
    NULL_RTOL,
    ZERO_OMEGA_RTOL,
    ZERO_RTOL,
    DampedSolver,
    prestress_effect,
    undamped,
    xi_to_seconds,
)
from simulate.spectrum.stochastic_dos import ZERO_METHODS, have_pyamg
from simulate.spectrum.trajectories import trajectories
from simulate.spectrum.truth import match_roots, mode_truth, write_spectrum_files
from simulate.validation.executor import make_executor

#: Units of the measured-frequencies CSVs (``--unit``).
KNOWN_UNITS = ("rad/s", "Hz", "kHz", "MHz")
#: rad/s per unit of ``--unit`` (cyclic units: 2π × the prefix).
_TO_RAD = {"rad/s": 1.0, "Hz": 2 * np.pi, "kHz": 2e3 * np.pi, "MHz": 2e6 * np.pi}
#: The command recorded in the output folder's marker (:mod:`invert.common.output`).
COMMAND = "simulate spectrum"


@dataclass(frozen=True)
class SpectrumParams:
    """Every option of ``granular-dos simulate spectrum`` (one field per option, same name).

    The values are plain Python values in the units the command takes them; the
    defaults are the command's. Construction checks the damping levels and
    ``trajectories`` (a ``ValueError`` naming the option, e.g. ``--xi: ...``);
    the options of the large-packing routes are checked by :func:`build_spectrum`
    once the route is known (they are ignored by ``method="dense"``).

    Attributes
    ----------
    xi : sequence of float or None
        Damping parameters in ``xi_form`` (default 2πξ in ms, as the paper); each
        > 0 and ξ ≤ 1000 s, at most 100 (``--xi``). Required except with
        ``method="kpm"``.
    xi_form : str
        Unit of ``xi`` (``--xi-unit``): ``s``, ``ms``, ``2pi-ms``, ... (a key of
        :data:`invert.common.units.XI_UNITS`).
    damping : {"eq22", "proportional"}
        B of Eq. 22 or B = K exactly (``--damping``).
    mean_over : {"all", "pairs"}
        Contacts in ⟨k^N⟩ of Eq. 22 (``--mean-over``).
    full_hessian : bool
        Add the pre-stress term −(F/r)(I − nn) to K (``--full-hessian``).
    all_roots : bool
        All 6N roots in the measured CSVs (``--all-roots``).
    unit : {"rad/s", "Hz", "kHz", "MHz"}
        Unit of the measured CSVs (``--unit``); also of ``band`` and ``im_floor``.
    no_match : bool
        Skip the damped eigenvectors and the root-mode matching (``--no-match``).
    xi_nc_modes : str
        Modes whose ξ_nc is found by continuation: ``"all"`` or comma-separated
        indices (``--xi-nc-modes``; default none).
    trajectories : int
        Mode trajectories in the complex-plane figure (``--trajectories``, ≥ 0).
    no_figures : bool
        Write no figures (``--no-figures``).
    no_progress : bool
        No progress bars (``--no-progress``; recorded, the caller passes ``progress``).
    force : bool
        Replace a non-empty ``out`` granular-dos did not write for this command
        (``--force``).
    method : {"auto", "dense", "kpm", "arnoldi"}
        Route (``--method``; :mod:`simulate.spectrum.large`).
    band : (float, float) or None
        Arnoldi: roots with LO ≤ |ω| ≤ HI, in ``unit`` (``--band``).
    im_floor : float or None
        Arnoldi: cover only Im ω ≥ this (< 0, in ``unit``; ``--im-floor``).
    moments, vectors, seed : int
        KPM Chebyshev moments (even, ≥ 8), random vectors (≥ 2) and their seed.
    zero_method : {"auto", "lu", "amg"}
        KPM zero-mode search (``--zero-method``; ``zero_method`` of
        :func:`simulate.spectrum.stochastic_dos.kpm_dos`): sparse-LU shift-invert
        Lanczos, or AMG-preconditioned LOBPCG (needs the optional pyamg). Routes
        ``kpm`` and ``arnoldi`` only; ``dense`` refuses anything but ``auto``.
    lu_ordering : {"auto", "nd", "mmd"}
        Arnoldi: fill-reducing ordering of the windows' sparse LU (``--lu-ordering``;
        :mod:`simulate.spectrum.ordering`): METIS nested dissection (needs the optional
        pymetis) or SuperLU's minimum degree; ``auto`` is ``nd`` when pymetis is installed.
    windows, window_roots, workers : int
        Arnoldi: first-round windows (≥ 1), roots per window (≥ 2), local processes (≥ 1).
    scheduler : str or None
        Arnoldi: address of a dask.distributed scheduler.
    threads : int
        ``--threads`` (recorded; the command limits the BLAS threads).
    quiet, verbose : bool
        ``--quiet`` / ``--verbose`` (recorded; the command acts on them).
    """

    xi: Sequence[float] | None = None
    xi_form: str = DEFAULT_XI_UNIT
    damping: str = "eq22"
    mean_over: str = "all"
    full_hessian: bool = False
    all_roots: bool = False
    unit: str = "rad/s"
    no_match: bool = False
    xi_nc_modes: str = ""
    trajectories: int = 3
    no_figures: bool = False
    no_progress: bool = False
    force: bool = False
    method: str = "auto"
    band: tuple[float, float] | None = None
    im_floor: float | None = None
    moments: int = 256
    vectors: int = 16
    seed: int = 0
    zero_method: str = "auto"
    lu_ordering: str = "auto"
    windows: int = 4
    window_roots: int = 40
    workers: int = 1
    scheduler: str | None = None
    threads: int = 1
    quiet: bool = False
    verbose: bool = False

    def __post_init__(self) -> None:
        if self.xi is not None:
            object.__setattr__(self, "xi", tuple(float(x) for x in self.xi))
        if self.band is not None:
            object.__setattr__(self, "band", tuple(float(b) for b in self.band))
        if self.unit not in KNOWN_UNITS:
            raise ParameterError(f"--unit must be one of {KNOWN_UNITS}, got {self.unit!r}")
        xis = self.xi_seconds()
        if self.trajectories < 0:
            raise ParameterError(f"--trajectories must be >= 0, got {self.trajectories}")
        check_xi_seconds(list(xis), allow_zero=True)

    def xi_seconds(self) -> np.ndarray:
        """ξ of every level in s (empty without ``xi``).

        Raises
        ------
        invert.common.errors.ParameterError
            ``--xi: ...`` for a value or unit that cannot be converted.
        """
        return _xi_seconds(self.xi, self.xi_form)

    def arguments(self, packing_dir: str | Path, out: str | Path) -> dict[str, Any]:
        """The command's arguments as ``truth.json`` records them (option order, lists).

        Parameters
        ----------
        packing_dir, out : path-like
            PACKING_DIR and ``--out``.

        Returns
        -------
        dict
            ``{"packing": ..., "xi": [...], ..., "out": ..., ..., "verbose": ...}``.
        """
        return _arguments(self, packing_dir, out)


def _arguments(params: Any, packing_dir: str | Path, out: str | Path) -> dict[str, Any]:
    """A params dataclass as the command's parsed arguments (PACKING_DIR first, ``out``
    after ``no_progress``, where the parsers define it; tuples as lists)."""
    doc: dict[str, Any] = {"packing": str(packing_dir)}
    for f in fields(params):
        v = getattr(params, f.name)
        doc[f.name] = list(v) if isinstance(v, tuple) else v
        if f.name == "no_progress":
            doc["out"] = str(out)
    return doc


def _xi_seconds(xi: Sequence[float] | None, xi_form: str) -> np.ndarray:
    """ξ in s of the levels given in ``xi_form`` (raises ``--xi: ...``)."""
    try:
        return xi_to_seconds(list(xi) if xi is not None else [], xi_form)
    except ValueError as exc:
        raise ParameterError(f"--xi: {exc}") from None


def _open_packing(packing_dir: str | Path) -> tuple[Path, Packing, list[Path]]:
    """The folder, its converged packing, and its two files (which ``--out`` may not replace)."""
    folder = Path(packing_dir)
    pk = Packing.load(folder)
    pk.require_converged()
    return folder, pk, [folder / "packing.npz", folder / "packing.json"]


def _matrices(pk: Packing, params: Any) -> tuple[Any, Any]:
    """K of Eq. 21 (+ pre-stress with ``full_hessian``) and B of Eq. 22 or B = K."""
    K = stiffness_matrix(pk.contacts, pk.n, full_hessian=params.full_hessian)
    B = damping_matrix(pk.contacts, pk.n, law=params.damping, mean_over=params.mean_over,
                       full_hessian=params.full_hessian)
    return K, B


def critical_damping_warning(counts: Sequence[dict[str, int]], xi_s: Sequence[float],
                             unit: str) -> str | None:
    """A warning when every level puts every mode on one side of critical damping.

    Parameters
    ----------
    counts : sequence of dict
        Per level, roots by class (``underdamped``, ``overdamped``; zero roots ignored).
    xi_s : sequence of float
        ξ of each level in s.
    unit : str
        The ``--xi-unit`` the levels were given in (said in the advice).

    Returns
    -------
    str or None
        The warning, or None when some level has modes on both sides (or the levels
        differ in side).
    """
    under = [int(c.get("underdamped", 0)) for c in counts]
    over = [int(c.get("overdamped", 0)) for c in counts]
    if not counts:
        return None
    shown = ", ".join(f"{x:.3g}" for x in xi_s)
    hint = (f" (the levels were read in --xi-unit {unit}: "
            + ("2*pi*xi in ms" if unit == "2pi-ms" else unit) + ")")
    if all(o == 0 for o in over):
        return (f"at every level (xi = {shown} s) every mode is underdamped: no level reaches "
                "critical damping, so the overdamped branch (Eq. 25) is never exercised"
                + hint)
    if all(u == 0 for u in under):
        return (f"at every level (xi = {shown} s) every mode is overdamped: the circle of "
                "Eq. 11 has no underdamped mode to fit; did you mean smaller values or "
                "another --xi-unit?" + hint)
    return None


def parse_modes(spec: str, nonzero: np.ndarray) -> np.ndarray:
    """The modes of ``--xi-nc-modes`` (``""``: none, ``"all"``: every non-zero mode).

    Parameters
    ----------
    spec : str
        ``"all"`` or comma-separated mode indices.
    nonzero : ndarray of int
        Indices of the non-zero modes.

    Returns
    -------
    ndarray of int

    Raises
    ------
    invert.common.errors.ParameterError
        Naming ``--xi-nc-modes``.
    """
    spec = spec.strip()
    if not spec:
        return np.zeros(0, dtype=int)
    if spec == "all":
        return nonzero.copy()
    try:
        modes = np.array([int(s) for s in spec.split(",") if s.strip()], dtype=int)
    except ValueError:
        raise ParameterError(f"--xi-nc-modes: {spec!r} is not 'all' or a list of "
                             "integers") from None
    bad = [int(m) for m in modes if m not in set(nonzero.tolist())]
    if bad:
        raise ParameterError(f"--xi-nc-modes: modes {bad[:5]} are near-zero or out of range")
    return modes


def build_spectrum(params: SpectrumParams, packing_dir: str | Path, out: str | Path, *,
                   progress: bool = True) -> dict:
    """K, B, the undamped and damped spectra and the truth of a packing, written into ``out``.

    The output folder is checked first and built through a temporary folder that
    replaces ``out`` only when complete (:func:`invert.common.output.publish`,
    with ``params.force``); the packing's files are never overwritten.

    Parameters
    ----------
    params : SpectrumParams
        The options.
    packing_dir : path-like
        Folder with ``packing.npz`` and ``packing.json`` (a converged packing).
    out : path-like
        Output folder: new, empty, or an earlier output of ``simulate spectrum``.
    progress : bool
        Show tqdm progress bars.

    Returns
    -------
    dict
        The content of ``truth.json`` (dense route; plus ``critical_damping_warning``
        when every level is on one side of critical damping, and ``elapsed_s`` in s),
        or the large route's summary (:func:`simulate.spectrum.large.write_large`).

    Raises
    ------
    invert.common.errors.ParameterError, InputError or OutputError
        Bad options, packing or output folder (the message names the option or file;
        ``ValueError`` all three).
    """
    xis = params.xi_seconds()
    folder, pk, protect = _open_packing(packing_dir)
    method = choose_method(params.method, pk.n, params.xi is not None, params.band is not None)
    check_im_floor(params.im_floor, method, params.unit)
    if method != "dense":
        _check_large_params(params, method)
    else:
        if params.zero_method != "auto":
            raise ParameterError(f"--zero-method {params.zero_method}: only used by --method "
                                 "kpm and arnoldi (the KPM DOS); --method dense finds the zero "
                                 "modes in its full diagonalisation")
        check_memory(pk.n, f"PACKING_DIR {folder}")
    arguments = params.arguments(packing_dir, out)
    out = Path(out)
    check_out(out, command=COMMAND, force=params.force, protect=protect)

    t0 = time.perf_counter()
    n, masses, contacts = pk.n, pk.masses, pk.contacts
    K, B = _matrices(pk, params)
    if method != "dense":
        def build_large(tmp: Path) -> dict:
            save_matrix(tmp / "K.npz", K)
            save_matrix(tmp / "B.npz", B)
            doc = _run_large(params, arguments, method, tmp, folder, pk, K, B, xis, progress)
            doc["elapsed_s"] = time.perf_counter() - t0
            return doc

        return publish(out, build_large, command=COMMAND, version=__version__,
                       force=params.force, protect=protect)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", RuntimeWarning)
        und = undamped(K, masses, B=B, vectors=True)
    Bt = mass_normalise(B, masses)
    xi_nc_modes = parse_modes(params.xi_nc_modes, und.nonzero)
    truth = mode_truth(und, Bt, continuation=xi_nc_modes, K=K, B=B, masses=masses,
                       progress=progress)
    solver = DampedSolver.from_matrices(K, B, masses)
    spectra, matches = [], []
    for xi in tqdm(xis, desc="damped spectra", unit="xi", leave=False, disable=not progress):
        spec = solver.solve(float(xi), vectors=not params.no_match)
        matches.append(None if params.no_match else match_roots(und, spec))
        spectra.append(spec if params.no_match else replace(spec, vectors=None))
    effect = prestress_effect(contacts, masses).summary()
    unit = params.unit
    quantity = "omega" if unit == "rad/s" else "f"

    static = {
        "packing": {"path": str(folder.resolve()), "n_spheres": n,
                    "sha256": {p.name: file_sha256(p) for p in protect},
                    "rattlers_packing_rule": [int(r) for r in np.flatnonzero(pk.rattlers)]},
        "matrices": {"K": "K.npz", "B": "B.npz", "order": "x0, y0, z0, x1, ...",
                     "unit": "N/m", "stiffness": "Eq. 21 k n n"
                     + (" + pre-stress -(F/r)(I - n n) (pairs; none at walls)"
                        if params.full_hessian else ""),
                     "full_hessian": bool(params.full_hessian), "damping_law": params.damping,
                     "mean_over": params.mean_over,
                     "kbar": mean_stiffness(contacts, mean_over=params.mean_over)
                     if params.damping == "eq22" else None},
        "prestress_effect_on_omega0": {**effect, "meaning": "relative change of ranked omega0 "
                                       "when -(F/r)(I - n n) is added to K of Eq. 21"},
        "thresholds": {"zero_rtol_omega0_sq": ZERO_RTOL, "zero_omega_rtol": ZERO_OMEGA_RTOL,
                       "omega_ref": und.omega_ref, "axis_rtol": AXIS_RTOL,
                       "null_rtol": NULL_RTOL,
                       "rules": "zero: omega0^2 <= zero_rtol_omega0_sq * ||Kt||_inf, "
                                "|omega| <= zero_omega_rtol * omega_ref (omega_ref = "
                                "||Kt||_inf^1/2); overdamped: |Re w| <= axis_rtol |w|"},
        "warnings": [str(w.message) for w in caught],
        "method": "dense",
        "deflated_problem_size": solver.size,
        "xi_form_given": params.xi_form, "xi_given": [float(x) for x in params.xi],
        "measured_csv_unit": unit,
        "software": {**software_versions(), "simulate": __version__},
        "arguments": arguments,
    }
    side = critical_damping_warning([s.counts() for s in spectra], [s.xi for s in spectra],
                                    params.xi_form)
    if side:
        static["warnings"].append(side)

    def meta(trajs: list) -> dict:
        return {**static, "trajectories": [
            {"mode": tr.mode, "omega0": tr.omega0, "xi_nc": tr.xi_nc, "lambda_n": tr.lambda_n,
             "g_n": tr.g_n} for tr in trajs]}

    def build(tmp: Path) -> dict:
        save_matrix(tmp / "K.npz", K)
        save_matrix(tmp / "B.npz", B)

        def write(trajs: list) -> dict:
            return write_spectrum_files(tmp, spectra=spectra, matches=matches, truth=truth,
                                        undamped=und, meta=meta(trajs),
                                        all_roots=params.all_roots, unit=unit,
                                        quantity=quantity)

        doc = write([])
        if not params.no_figures:
            _dos_figure(tmp, und)
            # the trajectories are the slow part: last, once everything else is written
            trajs = _trajectories(K, B, masses, und, params.trajectories, progress)
            if trajs:
                _merge_trajectories(truth, trajs)
                doc = write(trajs)
            _complex_plane_figure(tmp, spectra, trajs)
        if side:
            doc["critical_damping_warning"] = side
        doc["elapsed_s"] = time.perf_counter() - t0
        return doc

    return publish(out, build, command=COMMAND, version=__version__, force=params.force,
                   protect=protect)


def _check_large_params(params: SpectrumParams, method: str) -> None:
    """Refuse the options the KPM / Arnoldi routes cannot honour (one clear message)."""
    asked = [name for name, on in (("--xi-nc-modes", bool(params.xi_nc_modes.strip())),
                                   ("--all-roots", params.all_roots)) if on]
    if asked:
        raise ParameterError(f"{', '.join(asked)}: needs the per-mode truth, which --method "
                             f"{method} does not compute (use --method dense)")
    for name, val, lo in (("--moments", params.moments, 8), ("--vectors", params.vectors, 2),
                          ("--windows", params.windows, 1),
                          ("--window-roots", params.window_roots, 2),
                          ("--workers", params.workers, 1)):
        if val < lo:
            raise ParameterError(f"{name} must be >= {lo}, got {val}")
    if params.moments % 2:
        raise ParameterError(f"--moments must be even, got {params.moments}")
    if params.zero_method not in ZERO_METHODS:
        raise ParameterError(f"--zero-method must be one of {ZERO_METHODS}, "
                             f"got {params.zero_method!r}")
    if params.zero_method == "amg" and not have_pyamg():
        raise ParameterError('--zero-method amg needs the optional pyamg, which is not '
                             'installed: pip install ".[large]" (or use --zero-method lu)')
    check_lu_ordering(params.lu_ordering, method)
    check_band(params.band, params.unit)


def _run_large(params: SpectrumParams, arguments: dict, method: str, out: Path, folder: Path,
               pk: Packing, K, B, xis: np.ndarray, progress: bool) -> dict:
    """The kpm / arnoldi routes (:mod:`simulate.spectrum.large`)."""
    unit = params.unit
    quantity = "omega" if unit == "rad/s" else "f"
    to_rad = _TO_RAD[unit]
    band = None if params.band is None else (params.band[0] * to_rad, params.band[1] * to_rad)
    im_floor = None if params.im_floor is None else params.im_floor * to_rad
    meta = {"packing": {"path": str(folder.resolve()), "n_spheres": pk.n,
                        "sha256": {f: file_sha256(folder / f)
                                   for f in ("packing.npz", "packing.json")}},
            "matrices": {"K": "K.npz", "B": "B.npz", "order": "x0, y0, z0, x1, ...",
                         "unit": "N/m", "full_hessian": bool(params.full_hessian),
                         "damping_law": params.damping, "mean_over": params.mean_over},
            "band_rad_s": None if band is None else list(band),
            "xi_form_given": params.xi_form,
            "xi_given": None if params.xi is None else [float(x) for x in params.xi],
            "measured_csv_unit": unit,
            "software": {**software_versions(), "simulate": __version__},
            "arguments": arguments}
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", RuntimeWarning)
        with make_executor(params.workers, params.scheduler) as ex:
            doc = write_large(out, K, B, pk.masses, method=method, xis=xis, band=band,
                              unit=unit, quantity=quantity, n_moments=params.moments,
                              n_vectors=params.vectors, seed=params.seed,
                              n_windows=params.windows, window_roots=params.window_roots,
                              im_floor=im_floor, zero_method=params.zero_method,
                              lu_ordering=params.lu_ordering,
                              ratio=damping_ratio(pk.contacts, params.damping, params.mean_over),
                              executor=ex, figures=not params.no_figures,
                              progress=progress, meta={**meta, "warnings": []})
    if caught:
        doc["warnings"] = doc.get("warnings", []) + [str(w.message) for w in caught]
    return doc


def band_truth_spectrum(packing_dir: str | Path, out: str | Path, *, xi: Sequence[float],
                        xi_form: str, damping: str, unit: str, band: tuple[float, float],
                        windows: int = 4, window_roots: int = 40, seed: int = 0,
                        workers: int = 1, progress: bool = True,
                        arguments: dict | None = None,
                        im_floor: float | None = None,
                        lu_ordering: str = "auto") -> tuple[dict, Any]:
    """The band's per-mode truth and damped roots, written into the existing folder ``out``.

    The files of the dense route restricted to one band
    (:func:`simulate.spectrum.band_truth.write_band_spectrum`), plus K.npz and B.npz:
    what ``granular-dos validate --method arnoldi --band LO HI`` inverts.

    Parameters
    ----------
    packing_dir : path-like
        A converged packing.
    out : path-like
        Existing, empty folder.
    xi : sequence of float
        Damping levels in ``xi_form``.
    xi_form : str
        Unit of ``xi`` (``--xi-unit``).
    damping : {"eq22", "proportional"}
        B of Eq. 22 or B = K.
    unit : str
        Unit of the measured CSVs and of ``band`` (:data:`KNOWN_UNITS`).
    band : (float, float)
        LO, HI in ``unit``.
    windows, window_roots : int
        First-round Arnoldi windows and roots per window.
    seed : int
        Seed of the Lanczos and Arnoldi start vectors.
    workers : int
        Local processes running the windows.
    progress : bool
        tqdm bars.
    arguments : dict, optional
        The command's arguments, recorded in truth.json.
    im_floor : float, optional
        ``--im-floor`` in ``unit`` (< 0): the windows cover only Im ω ≥ it at every ξ
        instead of the default depth of
        :func:`simulate.spectrum.band_truth.write_band_spectrum`.
    lu_ordering : {"auto", "nd", "mmd"}
        Fill-reducing ordering of the windows' sparse LU (``--lu-ordering``,
        :mod:`simulate.spectrum.ordering`); the one that ran is recorded per ξ in
        truth.json (``xi[].band.lu_ordering``).

    Returns
    -------
    doc : dict
        truth.json's content.
    modes : simulate.spectrum.band_truth.BandModes
    """
    xis = _xi_seconds(xi, xi_form)
    folder, pk, _ = _open_packing(packing_dir)
    params = SpectrumParams(xi=xi, xi_form=xi_form, damping=damping, unit=unit)
    K, B = _matrices(pk, params)
    out = Path(out)
    save_matrix(out / "K.npz", K)
    save_matrix(out / "B.npz", B)
    to_rad = _TO_RAD[unit]
    band_rad = (float(band[0]) * to_rad, float(band[1]) * to_rad)
    meta = {"packing": {"path": str(folder.resolve()), "n_spheres": pk.n,
                        "sha256": {f: file_sha256(folder / f)
                                   for f in ("packing.npz", "packing.json")}},
            "matrices": {"K": "K.npz", "B": "B.npz", "order": "x0, y0, z0, x1, ...",
                         "unit": "N/m", "full_hessian": False, "damping_law": damping,
                         "mean_over": "all"},
            "band_rad_s": list(band_rad), "band_given": [float(b) for b in band],
            "band_unit": unit, "xi_form_given": xi_form,
            "xi_given": [float(x) for x in xi], "measured_csv_unit": unit,
            "software": {**software_versions(), "simulate": __version__},
            "arguments": arguments or {}}
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", RuntimeWarning)
        with make_executor(workers, None) as ex:
            doc, modes = write_band_spectrum(
                out, K, B, pk.masses, xis, band_rad, unit=unit,
                quantity="omega" if unit == "rad/s" else "f", n_windows=windows,
                window_roots=window_roots,
                damping_ratio=damping_ratio(pk.contacts, damping, "all"), executor=ex,
                seed=seed, meta={**meta, "warnings": []}, progress=progress,
                im_floor=None if im_floor is None else float(im_floor) * to_rad,
                lu_ordering=lu_ordering)
    if caught:
        doc["warnings"] = doc.get("warnings", []) + [str(w.message) for w in caught]
    side = critical_damping_warning([e["counts"] for e in doc["xi"]], list(xis), xi_form)
    if side:
        doc["critical_damping_warning"] = side
    return doc, modes


def _trajectories(K, B, masses, und, n_traj: int, progress: bool) -> list:
    """Trajectories of ``n_traj`` modes spread over the spectrum (Fig. 1's dashed lines)."""
    if not n_traj:
        return []
    nz = und.nonzero
    pick = nz[np.unique(np.linspace(0, nz.size - 1, n_traj + 2).round().astype(int))[1:-1]]
    return trajectories(K, B, masses, modes=[int(m) for m in pick], progress=progress)


def _merge_trajectories(truth, trajs) -> None:
    """Put the continuation ξ_nc and λ_n of the followed modes into the truth table."""
    tab = truth.table
    for tr in trajs:
        if tr.mode is None or not tr.critical:
            continue
        row = np.flatnonzero(tab["mode"].to_numpy() == tr.mode)
        if row.size:
            tab.loc[row[0], ["xi_nc", "lambda_nc"]] = [tr.xi_nc, tr.lambda_n]
            tab.loc[row[0], "xi_nc_method"] = "continuation"


def _dos_figure(out: Path, und) -> None:
    save_spectrum_figure(dos_figure(und.omega0[und.nonzero]), out / "fig_dos.png")


def _complex_plane_figure(out: Path, spectra, trajs) -> None:
    paths = [tr.path() for tr in trajs]
    shown = [s.omega[s.measured()] for s in spectra]
    save_spectrum_figure(complex_plane_figure(shown, [s.xi for s in spectra], trajectories=paths,
                                     note=None), out / "fig_complex_plane.png")


# --------------------------------------------------------------------------- effective mass

#: The effective-mass command recorded in its output folder's marker.
EFFECTIVE_MASS_COMMAND = "simulate effective-mass"
#: Units of START and STOP of ``--freq`` (Hz per unit).
FREQ_UNITS = {"Hz": 1.0, "kHz": 1e3}


def parse_freq(spec: str, unit: str) -> np.ndarray:
    """Parse ``START:STOP:N`` into angular frequencies.

    Parameters
    ----------
    spec : str
        ``START:STOP:N`` with START, STOP in ``unit`` and N an integer ≥ 2.
    unit : {"Hz", "kHz"}
        Unit of START and STOP.

    Returns
    -------
    ndarray of float, shape (N,)
        ω in rad/s.

    Raises
    ------
    invert.common.errors.ParameterError
        Naming ``--freq``.
    """
    parts = spec.split(":")
    if len(parts) != 3:
        raise ParameterError(f"--freq {spec!r}: expected START:STOP:N, e.g. 0:5:2000")
    try:
        start, stop = float(parts[0]), float(parts[1])
        num = int(parts[2])
    except ValueError:
        raise ParameterError(f"--freq {spec!r}: START and STOP must be numbers and N an "
                             "integer") from None
    if num > MAX_FREQUENCIES:
        raise ParameterError(f"--freq {spec!r}: N must be at most {MAX_FREQUENCIES}")
    hz = FREQ_UNITS.get(unit, 1.0)
    if not (np.isfinite(stop) and abs(stop) * hz <= MAX_FREQUENCY_HZ):
        raise ParameterError(f"--freq {spec!r}: STOP must be at most {MAX_FREQUENCY_HZ:g} Hz")
    try:
        return frequency_grid(start, stop, num, unit=unit)
    except ValueError as exc:
        raise ParameterError(f"--freq {spec!r}: {exc}") from None


@dataclass(frozen=True, kw_only=True)
class EffectiveMassParams:
    """Every option of ``granular-dos simulate effective-mass`` (one field per option).

    Keyword arguments only (``xi`` and ``freq`` are required). Construction
    checks the options that need no packing, in the command's order
    (a ``ValueError`` naming the option: ``--xi``, ``--freq``, ``--method``,
    ``--lanczos-tol``).

    Attributes
    ----------
    xi : sequence of float
        Damping parameters in ``xi_form`` (``--xi``, required).
    freq : str
        ``START:STOP:N``, a linear grid of N frequencies in ``freq_unit`` (``--freq``,
        required; N from 2 to :data:`~simulate.limits.MAX_FREQUENCIES`, STOP at most
        :data:`~simulate.limits.MAX_FREQUENCY_HZ`).
    xi_form : str
        Unit of ``xi`` (``--xi-unit``; default 2πξ in ms).
    freq_unit : {"Hz", "kHz"}
        Unit of START and STOP (``--freq-unit``).
    damping : {"eq22", "proportional"}
        B of Eq. 22 or B = K (Eq. 8) (``--damping``).
    mean_over : {"all", "pairs"}
        Contacts in ⟨k^N⟩ of Eq. 22 (``--mean-over``).
    full_hessian : bool
        Add the pre-stress term −(F/r)(I − nn) to K (``--full-hessian``).
    method : {"direct", "lanczos"}
        One sparse LU per frequency, or the Lanczos recursion (``--method``; needs ξ > 0).
    lanczos_tol : float
        Relative change between Lanczos checkpoints that stops it (``--lanczos-tol``, ≥ 0).
    figure_kg : bool
        Plot M̃ in kg instead of normalised by the grain mass (``--figure-kg``).
    no_figure : bool
        Write no figure (``--no-figure``).
    no_progress, force, threads, quiet, verbose
        As for :class:`SpectrumParams`.
    """

    xi: Sequence[float]
    xi_form: str = DEFAULT_XI_UNIT
    freq: str
    freq_unit: str = "kHz"
    damping: str = "eq22"
    mean_over: str = "all"
    full_hessian: bool = False
    method: str = "direct"
    lanczos_tol: float = 1e-10
    figure_kg: bool = False
    no_figure: bool = False
    no_progress: bool = False
    force: bool = False
    threads: int = 1
    quiet: bool = False
    verbose: bool = False

    def __post_init__(self) -> None:
        object.__setattr__(self, "xi", tuple(float(x) for x in self.xi))
        xis = self.xi_seconds()
        check_xi_seconds(list(xis), allow_zero=True)
        self.omega()
        if self.method == "lanczos" and np.any(xis <= 0):
            raise ParameterError("--method lanczos needs every --xi > 0")
        if not (np.isfinite(self.lanczos_tol) and self.lanczos_tol >= 0):
            raise ParameterError(f"--lanczos-tol must be >= 0, got {self.lanczos_tol}")

    def xi_seconds(self) -> np.ndarray:
        """ξ of every level in s (raises ``--xi: ...``)."""
        return _xi_seconds(self.xi, self.xi_form)

    def omega(self) -> np.ndarray:
        """The frequency grid of ``freq`` as ω in rad/s (raises ``--freq ...``)."""
        return parse_freq(self.freq, self.freq_unit)

    def arguments(self, packing_dir: str | Path, out: str | Path) -> dict[str, Any]:
        """The arguments as ``effective_mass.json`` records them.

        See :meth:`SpectrumParams.arguments`.
        """
        return _arguments(self, packing_dir, out)


def grid_warnings(xis: np.ndarray, omega: np.ndarray, unit: str) -> list[str]:
    """Say when every ξ puts the whole grid on one side of critical damping.

    With B ≈ K (Eq. 22 scales B to the mean stiffness) a mode of frequency ω is
    critically damped near ξω = 2: above 2/ξ the grid sees no resonance peaks.

    Parameters
    ----------
    xis : ndarray
        ξ in s.
    omega : ndarray
        The grid in rad/s.
    unit : str
        The ``--xi-unit`` the levels were given in (said in the warning).

    Returns
    -------
    list of str
        The warning, or nothing.
    """
    w_lo = float(omega.min())
    x = np.asarray(xis, dtype=float)
    x = x[x > 0]
    if not x.size:
        return []
    read = "2*pi*xi in ms" if unit == "2pi-ms" else unit
    if np.all(2.0 / x < max(w_lo, 1e-300)):
        return [f"at every xi ({', '.join(f'{v:.3g}' for v in x)} s) the whole frequency grid "
                f"lies above 2/xi, where modes with B ~ K are overdamped: M~ shows no "
                f"resonance peaks (the levels were read in --xi-unit {unit}: {read})"]
    return []


def compute_effective_mass(params: EffectiveMassParams, packing_dir: str | Path,
                           out: str | Path, *, progress: bool = True) -> dict:
    """The effective mass M̃(ω) of a packing's grains at every ξ, written into ``out``.

    Writes ``effective_mass.csv``, ``effective_mass.json`` and (unless
    ``params.no_figure``) ``fig_effective_mass.png`` through a temporary folder
    (:func:`invert.common.output.publish`, with ``params.force``); see
    :mod:`simulate.spectrum.effective_mass` for M̃ and docs/outputs.md for the files.

    Parameters
    ----------
    params : EffectiveMassParams
        The options.
    packing_dir : path-like
        Folder with ``packing.npz`` and ``packing.json`` (a converged packing).
    out : path-like
        Output folder: new, empty, or an earlier output of ``simulate effective-mass``.
    progress : bool
        Show tqdm progress bars.

    Returns
    -------
    dict
        The content of ``effective_mass.json``.

    Raises
    ------
    invert.common.errors.ParameterError, InputError or OutputError
        Bad options, packing or output folder (the message names the file or option;
        ``ValueError`` all three).
    """
    xis = params.xi_seconds()
    omega = params.omega()
    folder, pk, protect = _open_packing(packing_dir)
    if pk.periodic:
        raise InputError(f"PACKING_DIR {folder}: a periodic packing has no cup to shake"
                         " (no floor, no gravity); the effective mass needs a packing of"
                         " --container walls")
    arguments = params.arguments(packing_dir, out)
    out = Path(out)
    check_out(out, command=EFFECTIVE_MASS_COMMAND, force=params.force, protect=protect)
    t0 = time.perf_counter()
    K, B = _matrices(pk, params)
    t_matrices = time.perf_counter() - t0
    results = []
    for xi in xis:
        if params.method == "lanczos":
            results.append(effective_mass_lanczos(K, B, pk.masses, omega, float(xi),
                                                  tol=params.lanczos_tol, progress=progress))
        else:
            results.append(effective_mass(K, B, pk.masses, omega, float(xi),
                                          progress=progress))
    t_solve = time.perf_counter() - t0 - t_matrices
    isolated = np.flatnonzero(np.asarray(abs(K).sum(axis=1)).ravel().reshape(-1, 3).sum(1)
                              == 0)

    def build(tmp: Path) -> dict:
        csv = write_csv(results, tmp / "effective_mass.csv",
                        extra_header={"packing": str(folder.resolve()),
                                      "damping_law": params.damping})
        figure = None
        if not params.no_figure:
            figure = _effective_mass_figure(results, params, tmp / "fig_effective_mass.png")
        doc = {
            "schema": EFFECTIVE_MASS_SCHEMA,
            "formula": "M~(omega) = M_grains + omega^2 1^T M (K - i omega xi B - omega^2 M)^-1 M 1",
            "convention": "exp(-iwt); Im M~ >= 0 for passive damping",
            "packing": {"path": str(folder.resolve()), "n_spheres": pk.n},
            "grain_mass_kg": results[0].grain_mass,
            "isolated_spheres": {"count": int(isolated.size),
                                 "mass_kg": float(pk.masses[isolated].sum()),
                                 "meaning": "spheres without contacts do not follow the cup: "
                                            "M~(0+) = M_grains - their mass (M~(0) = M_grains "
                                            "by definition)"},
            "matrices": {"stiffness": "Eq. 21" + (" + pre-stress" if params.full_hessian
                                                   else ""),
                         "damping_law": params.damping, "mean_over": params.mean_over},
            "xi_s": [float(x) for x in xis], "xi_given": [float(x) for x in params.xi],
            "xi_form_given": params.xi_form,
            "frequency": {"spec": params.freq, "unit": params.freq_unit, "n": int(omega.size),
                          "omega_min_rad_s": float(omega[0]), "omega_max_rad_s": float(omega[-1])},
            "method": [r.info for r in results],
            "warnings": grid_warnings(xis, omega, params.xi_form),
            "files": {"csv": csv.name, "figure": figure},
            "timing_s": {"matrices": t_matrices, "solves": t_solve,
                         "per_frequency": t_solve / max(1, omega.size * len(xis))},
            "software": {**software_versions(), "simulate": __version__},
            "arguments": arguments,
        }
        write_text(tmp / "effective_mass.json", json.dumps(doc, indent=2) + "\n")
        return doc

    return publish(out, build, command=EFFECTIVE_MASS_COMMAND, version=__version__,
                   force=params.force, protect=protect)


def _effective_mass_figure(results: list, params: EffectiveMassParams, path: Path) -> str:
    return save_effmass_figure(effective_mass_figure(results, unit=params.freq_unit,
                                             normalise=not params.figure_kg), path).name
