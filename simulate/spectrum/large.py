"""Files of ``simulate spectrum`` for large packings: the KPM DOS and shift-invert band windows.

Which route ``simulate spectrum --method auto`` takes (:func:`choose_method`):
dense diagonalisation (:mod:`simulate.spectrum.solvers`, all 6N roots and the per-mode
truth) up to ``AUTO_DENSE_MAX_SPHERES`` spheres; beyond, the undamped DOS by the
kernel polynomial method (:mod:`simulate.spectrum.stochastic_dos`, Eq. 5 at ξ = 0) and,
when a band is given, the damped roots in that band by shift-invert Arnoldi
(:mod:`simulate.spectrum.damped_windows`, Eqs. 4, 23).

What the large routes cannot produce, and say so in ``truth.json``
(``per_mode_truth``): the per-mode truth (ω_n0 of each mode, ΔB̃_nn of Eq. 15,
ξ_nc, root ↔ mode matching) needs every undamped eigenvector; a KPM DOS is a
distribution, not a list of modes. So no ``truth.csv`` is written, and the
measured-frequencies CSVs hold only the roots of the band.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pandas as pd
import scipy.sparse as sp

from invert.common.errors import ParameterError
from invert.common.files import write_text
from invert.io import write_modes_csv
from simulate.plots.spectrum import complex_plane_figure, dos_curve_figure, save_figure
from simulate.spectrum.damped_windows import band_roots
from simulate.spectrum.matrices import damping_constants
from simulate.spectrum.ordering import ORDERINGS, have_metis
from simulate.spectrum.stochastic_dos import kpm_dos
from simulate.spectrum.truth import TRUTH_SCHEMA, _json_default

#: ``--method auto``: dense up to this many spheres (the dense damped spectrum at
#: N = 2000 takes ~500 s and 6N × 6N doubles = 1.2 GB).
AUTO_DENSE_MAX_SPHERES = 2000
METHODS = ("auto", "dense", "kpm", "arnoldi")
#: The routes of ``granular-dos validate`` (it needs damped roots: no ``kpm``).
VALIDATE_METHODS = ("auto", "dense", "arnoldi")
PER_MODE_REASON = ("not computed: the per-mode truth (omega0 per mode, dB_nn of Eq. 15, "
                   "xi_nc, root-mode matching) needs every undamped eigenvector, which the "
                   "large-N routes do not compute (use --method dense for N <= a few thousand)")


def choose_method(method: str, n_spheres: int, has_xi: bool, has_band: bool, *,
                  kpm: bool = True) -> str:
    """The route of ``simulate spectrum`` or ``validate`` (ParameterError with the reason).

    Parameters
    ----------
    method : {"auto", "dense", "kpm", "arnoldi"}
    n_spheres : int
    has_xi, has_band : bool
        Whether --xi and --band were given.
    kpm : bool
        Whether the command offers ``kpm`` (``validate`` does not: it needs damped roots).

    Returns
    -------
    str
        ``dense``, ``kpm`` or ``arnoldi``.
    """
    allowed = METHODS if kpm else VALIDATE_METHODS
    if method not in allowed:
        raise ParameterError(f"--method must be one of {allowed}, got {method!r}")
    if method == "auto":
        if n_spheres <= AUTO_DENSE_MAX_SPHERES:
            method = "dense"
        elif not has_xi and kpm:
            method = "kpm"
        elif has_band:
            method = "arnoldi"
        else:
            raise ParameterError(
                f"{n_spheres} spheres > {AUTO_DENSE_MAX_SPHERES}: all 6N damped roots are too "
                "costly (dense, memory (6N)^2, time (6N)^3); give --band LO HI for the roots "
                "of one band (shift-invert windows), "
                + ("drop --xi for the KPM DOS alone, " if kpm else "")
                + "or force --method dense")
    if method == "dense" and not has_xi:
        raise ParameterError("--method dense needs --xi")
    if method == "kpm" and has_xi:
        raise ParameterError("--method kpm gives the undamped DOS only (no damped roots, no "
                             "per-mode truth): drop --xi, or use --method arnoldi --band LO HI "
                             "for damped roots")
    if method == "arnoldi" and not (has_xi and has_band):
        raise ParameterError("--method arnoldi needs --xi and --band LO HI")
    if method != "arnoldi" and has_band:
        raise ParameterError(f"--band is only used by --method arnoldi (method {method})")
    return method


def check_band(band: tuple[float, float] | None, unit: str | None = None) -> None:
    """Refuse a bad ``--band LO HI`` (the one message of ``simulate spectrum``, ``validate``
    and :func:`simulate.spectrum.band_truth.band_modes`).

    Parameters
    ----------
    band : (float, float) or None
        LO, HI in ``unit`` (None: no band given, nothing to check).
    unit : str, optional
        ``--unit``, named in the message (None: not named).

    Raises
    ------
    ParameterError
        Unless LO and HI are finite and 0 < LO < HI.
    """
    if band is None:
        return
    lo, hi = (float(b) for b in band)
    if not (np.isfinite(lo) and np.isfinite(hi) and 0 < lo < hi):
        where = "" if unit is None else f" (in --unit {unit})"
        raise ParameterError(f"--band {lo:g} {hi:g}: need 0 < LO < HI{where}")


def check_im_floor(im_floor: float | None, method: str, unit: str) -> None:
    """Refuse a bad ``--im-floor`` (the one message of ``simulate spectrum`` and ``validate``).

    Parameters
    ----------
    im_floor : float or None
        ``--im-floor`` in ``unit`` (Arnoldi windows cover only Im ω ≥ it; < 0).
    method : str
        The resolved route (``dense``, ``kpm`` or ``arnoldi``).
    unit : str
        ``--unit``, named in the message.

    Raises
    ------
    ParameterError
        ``--im-floor`` with a route other than arnoldi, or not finite and < 0.
    """
    if im_floor is None:
        return
    if method != "arnoldi":
        raise ParameterError(f"--im-floor is only used by --method arnoldi (method {method})")
    if not (np.isfinite(im_floor) and im_floor < 0):
        raise ParameterError(f"--im-floor {im_floor:g}: must be finite and < 0 (Im omega, "
                             f"in --unit {unit})")


def check_lu_ordering(lu_ordering: str, method: str) -> None:
    """Refuse a bad ``--lu-ordering`` (the one message of ``simulate spectrum`` and ``validate``).

    Parameters
    ----------
    lu_ordering : str
        ``--lu-ordering`` (:data:`simulate.spectrum.ordering.ORDERINGS`).
    method : str
        The resolved route (``dense``, ``kpm`` or ``arnoldi``).

    Raises
    ------
    ParameterError
        An unknown ordering; ``nd`` or ``mmd`` with a route other than arnoldi (only the
        Arnoldi windows factorise Q(σ)); ``nd`` without the optional pymetis.
    """
    if lu_ordering not in ORDERINGS:
        raise ParameterError(f"--lu-ordering must be one of {ORDERINGS}, got {lu_ordering!r}")
    if lu_ordering != "auto" and method != "arnoldi":
        raise ParameterError(f"--lu-ordering {lu_ordering}: only used by --method arnoldi "
                             "(the windows' LU)")
    if lu_ordering == "nd" and not have_metis():
        raise ParameterError('--lu-ordering nd needs the optional pymetis, which is not '
                             'installed: pip install ".[large]" (or use --lu-ordering mmd)')


def dos_table(est) -> pd.DataFrame:
    """The KPM/SLQ cumulative DOS as a table (one row per grid ω0).

    Parameters
    ----------
    est : simulate.spectrum.stochastic_dos.StochasticDOS

    Returns
    -------
    pandas.DataFrame
        ``omega0`` (rad/s), ``f0_kHz``, ``cumulative`` (modes with ω_n0 ≤ ω0),
        ``cumulative_stderr`` (modes), ``density_per_rad_s``, ``resolution_rad_s``.
    """
    return pd.DataFrame({"omega0": est.omega, "f0_kHz": est.omega / (2e3 * np.pi),
                         "cumulative": est.cumulative, "cumulative_stderr": est.stderr,
                         "density_per_rad_s": est.density,
                         "resolution_rad_s": est.resolution_omega})


def damping_ratio(contacts, law: str, mean_over: str) -> float | None:
    """c = max over contacts of b_c / k_c, so that B ≤ c K (same n̂n̂ blocks); None if k_c = 0."""
    if law == "proportional":
        return 1.0
    b = np.asarray(damping_constants(contacts, law, mean_over=mean_over), dtype=float)
    k = np.asarray(contacts.stiffness, dtype=float)
    if np.any((k <= 0) & (b > 0)):
        return None
    ok = k > 0
    return float(np.max(b[ok] / k[ok], initial=0.0))


def write_large(out: str | os.PathLike, K: sp.sparray, B: sp.sparray, masses: np.ndarray, *,
                method: str, xis: np.ndarray, band: tuple[float, float] | None,
                unit: str, quantity: str, n_moments: int, n_vectors: int, seed: int,
                n_windows: int, window_roots: int, ratio: float | None, executor,
                im_floor: float | None = None, zero_method: str = "auto",
                lu_ordering: str = "auto",
                figures: bool, progress: bool, meta: dict) -> dict:
    """Write the files of the ``kpm`` and ``arnoldi`` routes; return truth.json's content.

    Parameters
    ----------
    out : path-like
        Existing output folder.
    K, B : sparse, shape (3N, 3N)
        N/m.
    masses : ndarray, shape (N,)
        kg.
    method : {"kpm", "arnoldi"}
    xis : ndarray
        ξ in s (arnoldi).
    band : (float, float) or None
        lo, hi of |ω| in rad/s (arnoldi).
    unit, quantity : str
        Of the measured CSVs (``rad/s``/``omega`` or e.g. ``kHz``/``f``).
    n_moments, n_vectors, seed : int
        KPM moments, random vectors, seed.
    n_windows, window_roots : int
        First-round windows and roots per window (arnoldi).
    ratio : float or None
        B ≤ ratio · K (bounds the region the windows must cover).
    im_floor : float, optional
        rad/s: cover only Im ω ≥ im_floor (:func:`simulate.spectrum.damped_windows.band_roots`).
    zero_method : {"auto", "lu", "amg"}
        Zero-mode search of the KPM DOS (:func:`simulate.spectrum.stochastic_dos.kpm_dos`).
    lu_ordering : {"auto", "nd", "mmd"}
        Ordering of the windows' LU (:func:`simulate.spectrum.damped_windows.band_roots`).
    executor : Executor
        Runs the windows.
    figures, progress : bool

    meta : dict
        Extra entries of truth.json.

    Returns
    -------
    dict
    """
    out = Path(out)
    est = kpm_dos(K, masses, B=B, n_moments=n_moments, n_vectors=n_vectors, seed=seed,
                  progress=progress, zero_method=zero_method)
    write_text(out / "dos_undamped.csv", dos_table(est).to_csv(index=False,
                                                               lineterminator="\n"))
    entries, shown = [], []
    if method == "arnoldi":
        for k, xi in enumerate(xis):
            bs = band_roots(K, B, masses, float(xi), band, n_windows=n_windows, k=window_roots,
                            damping_ratio=ratio, im_floor=im_floor, executor=executor,
                            seed=seed, ordering=lu_ordering, progress=progress)
            name = f"xi{k}"
            fname = f"frequencies_{name}.csv"
            write_modes_csv(out / fname, bs.omega, unit=unit, quantity=quantity, dataset=name,
                            mode_id=np.array([f"b{r}" for r in range(bs.omega.size)],
                                             dtype=object),
                            header={"xi_s": repr(float(xi)),
                                    "two_pi_xi_ms": f"{2 * np.pi * xi * 1e3:.12g}",
                                    "band_rad_s": f"{band[0]!r} {band[1]!r}",
                                    "source": "granular-dos simulate spectrum --method arnoldi"})
            entries.append({"index": k, "dataset": name, "xi": float(xi), "unit": "s",
                            "two_pi_xi_ms": 2 * np.pi * xi * 1e3, "file": fname,
                            "band": bs.summary()})
            if not bs.covered:
                meta.setdefault("warnings", []).append(
                    f"xi {xi:.6g} s: the windows did not cover the whole band region after "
                    "the last refinement round; roots may be missing")
            shown.append(bs.omega)
    doc = {"schema": TRUTH_SCHEMA, "method": method,
           "conventions": {"time": "exp(-iwt)", "omega": "rad/s", "xi": "s"},
           "per_mode_truth": None, "per_mode_truth_reason": PER_MODE_REASON,
           "truth_csv": None, "n_modes": est.n_modes,
           "zero_modes": est.zero_modes.to_dict(),
           "undamped_dos": {"file": "dos_undamped.csv", **est.summary()},
           "xi": entries, **meta}
    write_text(out / "truth.json", json.dumps(doc, indent=1, default=_json_default) + "\n")
    if figures:
        save_figure(dos_curve_figure(est), out / "fig_dos.png")
        if shown:
            save_figure(complex_plane_figure(shown, [float(x) for x in xis],
                                             note=f"roots with {band[0]:.4g} <= |omega| <= "
                                                  f"{band[1]:.4g} rad/s only"),
                        out / "fig_complex_plane.png")
    return doc
