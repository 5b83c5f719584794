"""First-order fast path: damped frequencies at any ξ from the undamped modes (Eqs. 9, 14, 15).

Given ω_n0 and ΔB̃_nn = ẽ_n0ᵀ(B̃ − K̃)ẽ_n0 (Eq. 15, :func:`simulate.spectrum.truth.modal_damping`
minus ω_n0²), each mode's two roots at ξ are

* Eq. 9 (exact when B̃ = K̃):  ω_n^± = −iξω_n0²/2 ± ω_n0 (1 − (ξω_n0/2)²)^{1/2}
  (for ξω_n0 > 2 the square root is imaginary and both roots lie on the
  negative imaginary axis);
* plus the Eq. 14 correction, first order in ΔB:
  Δω_n^± = −iω_n^± ξ ΔB̃_nn / (2ω_n^± + iξω_n0²).

Cost O(n) per ξ (no matrix is touched). The correction diverges at the
critical damping ξ = 2/ω_n0, where 2ω^± + iξω_n0² = ±2ω_n0(1 − (ξω_n0/2)²)^{1/2} → 0;
the error against the exact roots (:func:`fast_path_error`) shows where the fast
path holds.

``form="modal"`` instead solves each mode's scalar quadratic
λ² + ξB̃_nn λ + ω_n0² = 0 (ω = iλ): also first order in ΔB, and finite at
critical damping.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd
import scipy.sparse as sp
from scipy.optimize import linear_sum_assignment

from simulate.spectrum.matrices import mass_normalise
from simulate.spectrum.solvers import ZERO, DampedSolver, undamped
from simulate.spectrum.truth import modal_damping

FORMS = ("eq14", "modal")


def eq9_roots(omega0: np.ndarray, xi: float) -> tuple[np.ndarray, np.ndarray]:
    """Both roots of Eq. 9 for every ω0.

    Parameters
    ----------
    omega0 : ndarray
        Undamped frequencies in rad/s (> 0).
    xi : float
        ξ in s.

    Returns
    -------
    (plus, minus) : ndarray of complex
        ω^+ (4th quadrant; overdamped: the root nearer the origin) and ω^−, rad/s.
    """
    w0 = np.asarray(omega0, dtype=float)
    disc = w0 * np.sqrt((1.0 - (xi * w0 / 2.0) ** 2).astype(complex))
    centre = -0.5j * xi * w0 ** 2
    return centre + disc, centre - disc


def fast_roots(omega0: np.ndarray, dB_nn: np.ndarray | None, xi: float, *,
               form: str = "eq14", B_nn: np.ndarray | None = None) -> np.ndarray:
    """The 2n first-order damped roots of n modes at one ξ.

    Parameters
    ----------
    omega0 : ndarray, shape (n,)
        ω_n0 in rad/s (nonzero modes).
    dB_nn : ndarray, shape (n,), or None
        ΔB̃_nn in (rad/s)² (Eq. 15); None or zeros: Eq. 9 alone.
    xi : float
        ξ in s (>= 0).
    form : {"eq14", "modal"}
        Eq. 9 + Eq. 14 correction, or the per-mode quadratic with B̃_nn.
    B_nn : ndarray, optional
        B̃_nn in (rad/s)²; default ω_n0² + ΔB̃_nn (for ``form="modal"``).

    Returns
    -------
    ndarray of complex, shape (2n,)
        [ω^+ of every mode, ω^− of every mode], rad/s, e^{-iωt}.
    """
    if not np.isfinite(xi) or xi < 0:
        raise ValueError(f"xi = {xi!r} s must be finite and >= 0")
    w0 = np.asarray(omega0, dtype=float)
    dB = np.zeros_like(w0) if dB_nn is None else np.asarray(dB_nn, dtype=float)
    if dB.shape != w0.shape:
        raise ValueError(f"dB_nn has shape {dB.shape}, omega0 {w0.shape}")
    if form == "eq14":
        plus, minus = eq9_roots(w0, xi)
        out = []
        for w in (plus, minus):
            den = 2.0 * w + 1j * xi * w0 ** 2
            with np.errstate(divide="ignore", invalid="ignore"):
                out.append(w - 1j * w * xi * dB / den)
        return np.concatenate(out)
    if form == "modal":
        b = w0 ** 2 + dB if B_nn is None else np.asarray(B_nn, dtype=float)
        disc = np.sqrt((xi * b / 2.0) ** 2 - w0 ** 2 + 0j)
        lam_p, lam_m = -xi * b / 2.0 + disc, -xi * b / 2.0 - disc
        under = disc.imag != 0          # complex pair: ω^+ = iλ_- has Re ω > 0
        return np.concatenate([1j * np.where(under, lam_m, lam_p),
                               1j * np.where(under, lam_p, lam_m)])
    raise ValueError(f"form must be one of {FORMS}, got {form!r}")


@dataclass(frozen=True)
class FastPathError:
    """Error of the fast path against exact roots, per ξ.

    Attributes
    ----------
    xi : ndarray
        ξ in s.
    max_rel, median_rel : ndarray
        max and median over roots of |ω_fast − ω_exact| / |ω_exact| after an
        optimal one-to-one pairing (dimensionless).
    max_xi_omega0 : ndarray
        ξ · max ω_n0 (≥ 2: some modes past critical damping).
    """

    xi: np.ndarray
    max_rel: np.ndarray
    median_rel: np.ndarray
    max_xi_omega0: np.ndarray

    def table(self):
        """The errors as a pandas DataFrame (one row per ξ)."""
        return pd.DataFrame({"xi_s": self.xi, "two_pi_xi_ms": 2e3 * np.pi * self.xi,
                             "xi_max_omega0": self.max_xi_omega0,
                             "max_rel_error": self.max_rel, "median_rel_error": self.median_rel})


def pair_error(fast: np.ndarray, exact: np.ndarray) -> np.ndarray:
    """|ω_fast − ω_exact| / |ω_exact| after the optimal one-to-one pairing (equal sizes)."""
    if fast.size != exact.size:
        raise ValueError(f"{fast.size} fast roots against {exact.size} exact roots")
    d = np.abs(fast[:, None] - exact[None, :])
    d = np.where(np.isfinite(d), d, 1e300)
    r, c = linear_sum_assignment(d)
    return d[r, c] / np.maximum(np.abs(exact[c]), np.finfo(float).tiny)


def fast_path_error(K: sp.sparray, B: sp.sparray, masses: np.ndarray, xis, *,
                    form: str = "eq14") -> FastPathError:
    """Error of :func:`fast_roots` against the dense roots of Eq. 23 at each ξ (small N).

    Parameters
    ----------
    K, B : sparse, shape (3N, 3N)
        N/m.
    masses : ndarray, shape (N,)
        kg.
    xis : sequence of float
        ξ in s.
    form : {"eq14", "modal"}

    Returns
    -------
    FastPathError
    """
    u = undamped(K, masses, B=B, vectors=True)
    nz = u.nonzero
    w0 = u.omega0[nz]
    dB = modal_damping(u, mass_normalise(B, masses))[nz] - u.omega0_sq[nz]
    solver = DampedSolver.from_matrices(K, B, masses)
    mx, md, xo = [], [], []
    for xi in np.atleast_1d(np.asarray(xis, dtype=float)):
        spec = solver.solve(float(xi))
        exact = spec.omega[spec.cls != ZERO]
        e = pair_error(fast_roots(w0, dB, float(xi), form=form), exact)
        mx.append(float(e.max()))
        md.append(float(np.median(e)))
        xo.append(float(xi * w0.max()))
    return FastPathError(xi=np.atleast_1d(np.asarray(xis, dtype=float)), max_rel=np.array(mx),
                         median_rel=np.array(md), max_xi_omega0=np.array(xo))
