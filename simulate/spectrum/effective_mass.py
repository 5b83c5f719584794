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

Two routes: :func:`effective_mass` solves with one complex sparse LU per
frequency (exact, the reference); :func:`effective_mass_lanczos` runs a Lanczos
recursion on the symmetric linearisation of Eq. 4 (the pencil behind Eq. 23)
and gets every frequency at once from one continued fraction, with no
factorisation and O(N) memory (for large packings; agreement with the direct
route is measured in the tests and in benchmarks/bench_effective_mass.py).

Units: K and B in N/m, masses in kg, ω in rad/s, ξ in s, M̃ in kg.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from tqdm.auto import tqdm

from invert.common.errors import ParameterError
from invert.common.files import write_text
from simulate.spectrum.trajectories import dofs_masses

__all__ = [
    "EffectiveMass",
    "SCHEMA",
    "VERTICAL",
    "effective_mass",
    "effective_mass_lanczos",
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
    info : dict
        How it was computed (``method``; for Lanczos the number of steps and the
        last change between checkpoints).
    """

    omega: np.ndarray
    mass: np.ndarray
    grain_mass: float
    xi: float
    info: dict = field(default_factory=dict)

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
    n, m, w = _check_inputs(K, B, masses, omega, xi)
    one = vertical_unit(n)
    rhs = m * one
    grain = float(one @ rhs)
    dyn = _Dynamic(K, B, m)
    out = np.empty(w.size, complex)
    for k in tqdm(range(w.size), leave=False, disable=not progress, desc=f"M~ at xi={xi:.3g} s",
                  unit="freq"):
        wk = complex(w[k])
        if wk == 0:
            out[k] = grain
            continue
        try:
            lu = spla.splu(dyn.matrix(wk, xi), permc_spec=permc_spec)
        except RuntimeError as exc:
            raise ParameterError(f"dynamic matrix singular at omega = {wk:.6g} rad/s "
                                 f"(xi = {xi:.3g} s): {exc}") from None
        x = lu.solve(rhs.astype(complex))
        out[k] = grain + wk * wk * (rhs @ x)
    return EffectiveMass(w.real.copy() if np.all(w.imag == 0) else w.copy(), out, grain,
                         float(xi), {"method": "direct", "permc_spec": permc_spec})


def _check_inputs(K, B, masses, omega, xi):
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
    return n, m, w


def _dot(a: np.ndarray, b: np.ndarray) -> float:
    """aᵀb without BLAS (a threaded ddot is slow on a loaded machine)."""
    return float(np.einsum("i,i->", a, b))


def _continued_fraction(alpha: np.ndarray, bb: np.ndarray, lam: np.ndarray) -> np.ndarray:
    """[(T + λ)⁻¹]₁₁ for the tridiagonal T with diagonal α and products T_{j,j+1}T_{j+1,j} = bb."""
    f = np.zeros_like(lam)
    for j in range(alpha.size - 1, 0, -1):
        f = bb[j - 1] / (alpha[j] + lam - f)
    return 1.0 / (alpha[0] + lam - f)


def _relative_change(new: np.ndarray, old: np.ndarray) -> float:
    """max |new − old| / max |new| (dimensionless): the Lanczos convergence measure."""
    return float(np.max(np.abs(new - old)) / max(np.max(np.abs(new)), 1e-300))


def effective_mass_lanczos(K: sp.spmatrix | np.ndarray, B: sp.spmatrix | np.ndarray,
                           masses: np.ndarray, omega: Sequence[complex] | np.ndarray,
                           xi: float, *, tol: float = 1e-10, check_every: int = 200,
                           max_steps: int | None = None,
                           progress: bool = False) -> EffectiveMass:
    """M̃(ω) at every ω at once, by a Lanczos recursion (no factorisation, O(n) memory).

    The quadratic problem is linearised as L(λ) = 𝒦 + λ𝒟 with λ = −iω,
    𝒦 = diag(K, −M) and 𝒟 = [[ξB, M], [M, 0]] (both symmetric), so that
    M̃(ω) = −[0; M1]ᵀ L(λ)⁻¹ [0; M1] = −⟨r, (C + λ)⁻¹ r⟩ with C = 𝒟⁻¹𝒦,
    r = [1; −ξM⁻¹B1] and the indefinite bilinear form ⟨u, v⟩ = uᵀ𝒟v, in which C
    is self-adjoint. The pseudo-Lanczos process (real arithmetic, one K and one B
    product per step) gives a tridiagonal T with ⟨r, (C + λ)⁻¹ r⟩ ≈
    ⟨r, r⟩ [(T + λ)⁻¹]₁₁, a continued fraction evaluated for every ω; it
    matches 2k moments of the exact rational function (a Padé approximant at
    ω = ∞). ⟨r, r⟩ = −ξ 1ᵀB1, so ξ > 0 is needed; then M̃ → iξ1ᵀB1/ω at high ω.

    Parameters
    ----------
    K, B : sparse or dense matrix, shape (3N, 3N)
        Stiffness and damping matrices in N/m.
    masses : array of float, shape (3N,) or (N,)
        Masses in kg.
    omega : array of float, shape (k,)
        Angular frequencies in rad/s.
    xi : float
        Damping parameter ξ in s (> 0).
    tol : float
        Stop when M̃ changes by less than ``tol`` · max |M̃| over the grid
        between two checkpoints.
    check_every : int
        Steps between checkpoints (the checkpoint interval grows by 1.5×).
    max_steps : int, optional
        Bound on the number of steps (default 20 · 3N + 1000).
    progress : bool
        Show a tqdm progress bar over the steps.

    Returns
    -------
    EffectiveMass
        M̃ in kg; ``info`` holds ``steps``, ``change``, whether it ``converged``
        and whether the indefinite process broke down (``breakdown``; then the
        result is that of the steps done, converged if it changed by at most
        ``tol`` since the last checkpoint).

    Raises
    ------
    ValueError
        On bad input or ξ ≤ 0, or if B does not act on the vertical translation
        (1ᵀB1 = 0).
    """
    n, m, w = _check_inputs(K, B, masses, omega, xi)
    if xi <= 0:
        raise ValueError("effective_mass_lanczos needs xi > 0 s (use effective_mass for xi = 0)")
    Ks, Bs = sp.csr_matrix(K, dtype=float), sp.csr_matrix(B, dtype=float)
    one = vertical_unit(n)
    grain = float(one @ (m * one))
    b1 = Bs @ one
    rr = -xi * float(one @ b1)
    if not rr < 0:
        raise ValueError("effective_mass_lanczos: 1^T B 1 = 0, B does not damp the vertical "
                         "translation of the grains against the cup")
    max_steps = 20 * n + 1000 if max_steps is None else int(max_steps)
    lam = -1j * w.astype(complex)

    # <[a; b], [x; y]> = a^T (xi B x + M y) + b^T M x; three sparse products per step
    # (carrying B x along by the recurrence instead loses the process to rounding)
    scale = np.sqrt(-rr)
    vx, vy = one / scale, -xi * b1 / m / scale
    d = -1.0
    px = py = None
    gam = 0.0
    alphas: list[float] = []
    bbs: list[float] = []
    previous = None
    change = np.inf
    next_check = check_every
    converged = False
    bar = tqdm(leave=False, total=max_steps, disable=not progress,
               desc=f"Lanczos M~ at xi={xi:.3g} s",
               unit="step")
    breakdown = False
    for step in range(1, max_steps + 1):
        bvy = Bs @ vy
        wx, wy, bwx = -vy, (Ks @ vx + xi * bvy) / m, -bvy          # C [x; y]
        size = np.sqrt(_dot(wx, wx) + _dot(wy, wy))
        a = (_dot(vx, xi * bwx + m * wy) + _dot(vy, m * wx)) / d
        alphas.append(a)
        wx, wy = wx - a * vx, wy - a * vy
        if px is not None:
            wx, wy = wx - gam * px, wy - gam * py
        nu = _dot(wx, xi * (Bs @ wx) + m * wy) + _dot(wy, m * wx)
        bar.update(1)
        if np.sqrt(_dot(wx, wx) + _dot(wy, wy)) <= 1e-12 * size:
            converged = True  # invariant subspace: the continued fraction is exact
            change = 0.0
            break
        if nu == 0.0:
            breakdown = True  # serious breakdown of the indefinite process
            break
        beta = np.sqrt(abs(nu))
        dn = 1.0 if nu > 0 else -1.0
        # flush the far tails of the spreading Krylov vectors to zero before they
        # become subnormal (which slows every floating-point operation ~100-fold)
        tiny = 1e-200 * max(np.abs(wx).max(), np.abs(wy).max())
        wx[np.abs(wx) < tiny] = 0.0
        wy[np.abs(wy) < tiny] = 0.0
        gam = beta * dn / d
        bbs.append(beta * beta * dn / d)
        px, py = vx, vy
        vx, vy, d = wx / beta, wy / beta, dn
        if step >= next_check:
            current = -rr * _continued_fraction(np.array(alphas), np.array(bbs), lam)
            if previous is not None:
                change = _relative_change(current, previous)
                if change <= tol:
                    converged = True
                    break
            previous = current
            next_check = step + int(max(check_every, 0.5 * step))
    bar.close()
    res = -rr * _continued_fraction(np.array(alphas), np.array(bbs[:len(alphas) - 1]), lam)
    if breakdown and previous is not None:
        # the process ended between two checkpoints: the last one against the end
        change = _relative_change(res, previous)
        converged = change <= tol
    res = np.where(w == 0, grain, res)
    return EffectiveMass(w.real.copy() if np.all(w.imag == 0) else w.copy(), res, grain,
                         float(xi), {"method": "lanczos", "steps": len(alphas),
                                     "change": change, "converged": converged, "tol": tol,
                                     "breakdown": breakdown})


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
             f"# convention: {CONVENTION}",
             "# passive_damping: Im M~ >= 0",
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

    return write_text(path, text)
