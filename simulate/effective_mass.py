"""Effective mass M̃(ω) of the grains in a cup driven vertically.

The cup (floor and walls) moves rigidly with the vertical displacement U e^{-iωt}
(time dependence e^{-iωt}, as everywhere in granular-dos). With the sphere
displacements u = U·1 + w, where 1 is the unit vertical displacement of every
sphere, the contact forces depend only on w (a rigid translation of grains and
cup together strains no contact), so the equations of motion of the grains
(Eq. 4 with the contact law of Eq. 3, K → K − iωξB) read

    −ω²M(U·1 + w) = −(K − iωξB) w   ⇒   w = ω² (K − iωξB − ω²M)⁻¹ M1 U.

The force the cup exerts on the grains is their total rate of change of
momentum, F = −ω² 1ᵀM u; defining F = M̃(ω)·(−ω²U),

    M̃(ω) = M_grains + ω² 1ᵀM (K − iωξB − ω²M)⁻¹ M1,     M_grains = 1ᵀM1.

Checks: M̃(0) = M_grains (static weighing); the poles of M̃ are the damped
frequencies of Eq. 4 (the eigenvalues of Eq. 23, ω = iλ); for B = K (Eq. 8)
M̃ = Σ_n m_n ω_n²(1 − iωξ)/(ω_n²(1 − iωξ) − ω²) with m_n = (ẽ_nᵀM^{1/2}1)² and
Σ m_n = M_grains. Energy balance: Im M̃(ω) = ξ wᴴBw / (ω |U|²) ≥ 0 for ω > 0,
i.e. with e^{-iωt} a passive (damped) medium has Im M̃ ≥ 0 (the power the cup
delivers, ½ω³|U|² Im M̃, is dissipated in the contacts).

Zero modes of K (rattlers, floppy spheres) do not follow the cup: for ω ≠ 0
they contribute nothing, so lim_{ω→0+} M̃ = M_grains − (their vertical modal
mass); at ω = 0 exactly M̃ is M_grains by definition (the static weight).

Units: K and B in N/m, masses in kg, ω in rad/s, ξ in s, M̃ in kg.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from simulate.trajectories import dofs_masses

__all__ = [
    "EffectiveMass",
    "SCHEMA",
    "VERTICAL",
    "effective_mass",
    "frequency_grid",
    "vertical_unit",
    "write_csv",
]

#: Index of the vertical (z) component in the order x0, y0, z0, x1, ...
VERTICAL = 2
#: Schema tag written in the CSV header.
SCHEMA = "granular-dos/effective-mass/1"
CONVENTION = "exp(-iwt)"


@dataclass(frozen=True)
class EffectiveMass:
    """M̃(ω) at one ξ on a frequency grid.

    Attributes
    ----------
    omega : ndarray of float, shape (k,)
        Angular frequency in rad/s.
    mass : ndarray of complex, shape (k,)
        M̃(ω) in kg, convention e^{-iωt} (Im M̃ ≥ 0 for ω > 0).
    grain_mass : float
        Total grain mass M_grains = 1ᵀM1 in kg.
    xi : float
        Damping parameter ξ in s.
    """

    omega: np.ndarray
    mass: np.ndarray
    grain_mass: float
    xi: float

    @property
    def frequency(self) -> np.ndarray:
        """Cyclic frequency f = ω/2π in Hz."""
        return self.omega / (2.0 * np.pi)

    @property
    def normalised(self) -> np.ndarray:
        """M̃(ω) / M_grains (dimensionless)."""
        return self.mass / self.grain_mass


def vertical_unit(n: int) -> np.ndarray:
    """The unit vertical displacement 1 of every sphere.

    Parameters
    ----------
    n : int
        Number of degrees of freedom 3N.

    Returns
    -------
    ndarray of float, shape (n,)
        1 on every z component, 0 elsewhere (dimensionless).
    """
    if n % 3:
        raise ValueError(f"{n} degrees of freedom is not 3 per sphere")
    one = np.zeros(n)
    one[VERTICAL::3] = 1.0
    return one


def frequency_grid(start: float, stop: float, num: int, unit: str = "Hz") -> np.ndarray:
    """A linear frequency grid as angular frequencies.

    Parameters
    ----------
    start, stop : float
        First and last frequency in ``unit`` (0 ≤ start < stop).
    num : int
        Number of points (≥ 2).
    unit : {"Hz", "kHz", "rad/s"}
        Unit of ``start`` and ``stop``.

    Returns
    -------
    ndarray of float, shape (num,)
        ω in rad/s.
    """
    scale = {"Hz": 2.0 * np.pi, "kHz": 2e3 * np.pi, "rad/s": 1.0}
    if unit not in scale:
        raise ValueError(f"frequency unit must be one of {sorted(scale)}, got {unit!r}")
    if not (np.isfinite(start) and np.isfinite(stop) and 0.0 <= start < stop):
        raise ValueError(f"frequency range needs 0 <= start < stop, got {start!r}:{stop!r}")
    if int(num) != num or num < 2:
        raise ValueError(f"number of frequencies must be an integer >= 2, got {num!r}")
    return np.linspace(start, stop, int(num)) * scale[unit]


class _Dynamic:
    """K − iωξB − ω²M on one CSC pattern (data recombined per ω, no re-assembly)."""

    def __init__(self, K: sp.spmatrix, B: sp.spmatrix, m: np.ndarray):
        n = K.shape[0]
        pattern = (abs(sp.csc_matrix(K)) + abs(sp.csc_matrix(B))
                   + sp.identity(n, format="csc")).tocsc()
        pattern.sort_indices()
        self.indices, self.indptr, self.n = pattern.indices, pattern.indptr, n
        cols = np.repeat(np.arange(n), np.diff(pattern.indptr))
        rows = pattern.indices
        self.k = np.asarray(sp.csr_matrix(K)[rows, cols]).ravel()
        self.b = np.asarray(sp.csr_matrix(B)[rows, cols]).ravel()
        self.m = np.where(rows == cols, m[rows], 0.0)

    def matrix(self, omega: complex, xi: float) -> sp.csc_matrix:
        data = self.k - (1j * omega * xi) * self.b - (omega * omega) * self.m
        return sp.csc_matrix((data, self.indices, self.indptr), shape=(self.n, self.n))


def effective_mass(K: sp.spmatrix | np.ndarray, B: sp.spmatrix | np.ndarray,
                   masses: np.ndarray, omega: Sequence[complex] | np.ndarray, xi: float, *,
                   progress: bool = False, permc_spec: str = "COLAMD") -> EffectiveMass:
    """M̃(ω) = M_grains + ω² 1ᵀM(K − iωξB − ω²M)⁻¹M1 by one sparse LU per frequency.

    Parameters
    ----------
    K, B : sparse or dense matrix, shape (3N, 3N)
        Stiffness and damping matrices in N/m (walls held fixed), order x0, y0, z0, ...
    masses : array of float, shape (3N,) or (N,)
        Masses in kg per degree of freedom or per sphere.
    omega : array of float, shape (k,)
        Angular frequencies in rad/s (≥ 0; complex values are accepted as an
        analytic continuation, e.g. to look at the poles).
    xi : float
        Damping parameter ξ in s (≥ 0).
    progress : bool
        Show a tqdm progress bar over the frequencies.
    permc_spec : str
        Column ordering of ``scipy.sparse.linalg.splu``.

    Returns
    -------
    EffectiveMass
        M̃ in kg at every ω; M̃(0) = M_grains.

    Raises
    ------
    ValueError
        On mismatched shapes, negative or non-finite ξ or ω, or a singular
        dynamic matrix (an undamped resonance hit exactly, or ξ = 0 on a pole).
    """
    from tqdm.auto import tqdm

    n = K.shape[0]
    if K.shape != (n, n) or B.shape != (n, n):
        raise ValueError(f"K {K.shape} and B {B.shape} must be square and of equal size")
    m = dofs_masses(masses, n)
    if not (np.isfinite(xi) and xi >= 0):
        raise ValueError(f"xi must be finite and >= 0 s, got {xi!r}")
    w = np.atleast_1d(np.asarray(omega))
    if w.ndim != 1 or not np.all(np.isfinite(w)):
        raise ValueError("omega must be a 1-D array of finite frequencies in rad/s")
    if np.isrealobj(w) and np.any(w < 0):
        raise ValueError("omega must be >= 0 rad/s")
    one = vertical_unit(n)
    rhs = m * one
    grain = float(one @ rhs)
    dyn = _Dynamic(K, B, m)
    out = np.empty(w.size, complex)
    for k in tqdm(range(w.size), disable=not progress, desc=f"M~ at xi={xi:.3g} s",
                  unit="freq"):
        wk = complex(w[k])
        if wk == 0:
            out[k] = grain
            continue
        try:
            lu = spla.splu(dyn.matrix(wk, xi), permc_spec=permc_spec)
        except RuntimeError as exc:
            raise ValueError(f"dynamic matrix singular at omega = {wk:.6g} rad/s "
                             f"(xi = {xi:.3g} s): {exc}") from None
        x = lu.solve(rhs.astype(complex))
        out[k] = grain + wk * wk * (rhs @ x)
    return EffectiveMass(w.real.copy() if np.all(w.imag == 0) else w.copy(), out, grain,
                         float(xi))


def write_csv(results: EffectiveMass | Sequence[EffectiveMass], path: str | os.PathLike,
              *, extra_header: dict | None = None) -> Path:
    """Write M̃(ω) for one or several ξ as a CSV, atomically.

    Columns ``xi_s, frequency_hz, omega_rad_s, re_kg, im_kg, abs_kg, re_norm, im_norm``
    (``*_norm`` = M̃/M_grains); ``# key: value`` header lines give the schema,
    the convention e^{-iωt} and the grain mass.

    Parameters
    ----------
    results : EffectiveMass or sequence of EffectiveMass
        The spectra (SI units).
    path : path
        Output file.
    extra_header : dict, optional
        More ``# key: value`` lines (e.g. the packing's path).

    Returns
    -------
    Path
        The file written.
    """
    items = [results] if isinstance(results, EffectiveMass) else list(results)
    if not items:
        raise ValueError("write_csv: nothing to write")
    path = Path(path)
    lines = [f"# schema: {SCHEMA}",
             f"# convention: {CONVENTION} (Im M~ >= 0 for passive damping)",
             f"# grain_mass_kg: {items[0].grain_mass:.17g}",
             "# M~(omega) = M_grains + omega^2 1^T M (K - i omega xi B - omega^2 M)^-1 M 1"]
    for key, value in (extra_header or {}).items():
        lines.append(f"# {key}: {value}")
    lines.append("xi_s,frequency_hz,omega_rad_s,re_kg,im_kg,abs_kg,re_norm,im_norm")
    for r in items:
        w = np.asarray(r.omega).real
        for wk, mk in zip(w, r.mass, strict=True):
            lines.append(",".join(f"{v:.17g}" for v in (
                r.xi, wk / (2 * np.pi), wk, mk.real, mk.imag, abs(mk),
                mk.real / r.grain_mass, mk.imag / r.grain_mass)))
    text = "\n".join(lines) + "\n"
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="\n") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path
