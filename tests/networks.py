"""Independent truth for the inversion tests: random damped spring-mass networks.

Built only from numpy/scipy, never from :mod:`invert` or :mod:`simulate`:

* masses: random positive, M = diag(m) (kg);
* stiffness K (N/m): a dense random spring network (springs between random node
  pairs plus grounding springs to a fixed frame) or a shifted Gram matrix
  GᵀG + c·I; both symmetric positive definite (semi-definite without grounding);
* damping C = ξB with B = K (proportional), αM + βK (Rayleigh) or K + εD
  (D random symmetric PSD: a non-proportional perturbation).

The damped roots of (−ω²M − iωC + K)e = 0 (Eq. 4, e^{-iωt}) are found from the
generalised companion pencil  [[0, I], [−K, −C]] x = λ diag(I, M) x  with
ω = iλ (a different linearisation from the paper's Eq. 23, which uses M⁻¹K and
M⁻¹B), the undamped truth from scipy.linalg.eigh(K, M) (ω0² and M-orthonormal
modes e, so ẽ = M^{1/2}e is a unit eigenvector of K̃ = M^{-1/2}KM^{-1/2}).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla


def random_masses(rng: np.random.Generator, n: int, lo: float = 0.5, hi: float = 2.0) -> np.ndarray:
    """Random positive masses (kg), uniform in [lo, hi]."""
    return rng.uniform(lo, hi, n)


def spring_network(rng: np.random.Generator, n: int, p: float = 0.5, ground: float = 1.0,
                   k_lo: float = 0.5, k_hi: float = 1.5) -> np.ndarray:
    """Stiffness of a dense random scalar spring network (N/m).

    Each node pair is joined with probability ``p`` by a spring k ~ U(k_lo, k_hi);
    each node is tied to the frame by a grounding spring ``ground`` · U(k_lo, k_hi)
    (``ground = 0``: a free network with one zero mode per connected component).
    """
    k = np.triu(rng.uniform(k_lo, k_hi, (n, n)) * (rng.random((n, n)) < p), 1)
    k = k + k.T
    K = np.diag(k.sum(axis=1)) - k
    K += np.diag(ground * rng.uniform(k_lo, k_hi, n))
    return K


def gram_stiffness(rng: np.random.Generator, n: int, shift: float = 1.0) -> np.ndarray:
    """SPD stiffness GᵀG/n + shift·I with G standard normal (N/m)."""
    G = rng.standard_normal((n, n))
    return G.T @ G / n + shift * np.eye(n)


def psd_perturbation(rng: np.random.Generator, n: int, scale: float = 1.0) -> np.ndarray:
    """Random symmetric positive semi-definite D = scale · HᵀH/n."""
    H = rng.standard_normal((n, n))
    return scale * (H.T @ H) / n


@dataclass(frozen=True)
class Undamped:
    """Undamped truth: ω0 (rad/s, ascending) and M-orthonormal modes (columns of e)."""

    omega0: np.ndarray
    e: np.ndarray


def undamped_truth(K: np.ndarray, m: np.ndarray) -> Undamped:
    """Eigenpairs of K e = ω0² M e (scipy.linalg.eigh); ω0 = sqrt(max(ω0², 0))."""
    w2, e = sla.eigh(K, np.diag(m))
    return Undamped(omega0=np.sqrt(np.clip(w2, 0.0, None)), e=e)


def damped_roots(K: np.ndarray, m: np.ndarray, C: np.ndarray) -> np.ndarray:
    """All 2n roots ω of (−ω²M − iωC + K)e = 0, from the companion pencil (rad/s)."""
    n = K.shape[0]
    I, Z = np.eye(n), np.zeros((n, n))
    A = np.block([[Z, I], [-K, -C]])
    Bm = np.block([[I, Z], [Z, np.diag(m)]])
    lam = sla.eig(A, Bm, right=False)
    if not np.all(np.isfinite(lam)):
        raise RuntimeError("companion pencil gave non-finite eigenvalues")
    return 1j * lam


@dataclass(frozen=True)
class Measured:
    """The roots a measurement would list, classified from the truth.

    Attributes
    ----------
    omega : ndarray of complex
        4th-quadrant member of each underdamped pair, every root on the negative
        imaginary axis, and one entry per zero mode (in that order).
    kind : ndarray of str
        "underdamped", "overdamped" or "zero" per entry.
    """

    omega: np.ndarray
    kind: np.ndarray


def measured_modes(roots: np.ndarray, *, axis_rtol: float = 1e-9, n_zero: int = 0,
                   zero_atol: float = 0.0) -> Measured:
    """Select the measured modes from all 2n damped roots.

    Roots with |Re ω| ≤ axis_rtol·|ω| are overdamped (both members listed);
    underdamped pairs contribute their 4th-quadrant member. The ``2·n_zero``
    smallest roots (|ω| ≤ zero_atol is checked) are zero modes, listed once each
    and forced into the lower half-plane.
    """
    roots = np.asarray(roots, dtype=complex)
    order = np.argsort(np.abs(roots))
    zero = roots[order[: 2 * n_zero]]
    rest = roots[order[2 * n_zero:]]
    if n_zero and np.abs(zero).max() > zero_atol:
        raise AssertionError(f"zero roots not below {zero_atol}: {np.abs(zero).max()}")
    on_axis = np.abs(rest.real) <= axis_rtol * np.abs(rest)
    under = rest[~on_axis]
    over = rest[on_axis]
    q4 = under[under.real > 0]
    if 2 * q4.size != under.size:
        raise AssertionError("underdamped roots do not come in ± pairs")
    if np.any(over.imag >= 0) or np.any(under.imag > 0):
        raise AssertionError("a root is not decaying")
    z = zero[::2]
    z = np.abs(z.real) - 1j * np.abs(z.imag)
    omega = np.concatenate([q4, -1j * np.abs(over.imag), z])
    kind = np.array(["underdamped"] * q4.size + ["overdamped"] * over.size + ["zero"] * z.size,
                    dtype=object)
    return Measured(omega=omega, kind=kind)


def critical_margin(omega0: np.ndarray, xi: float) -> float:
    """Smallest relative distance |ξω0/2 − 1| of any mode from critical damping (B = K)."""
    return float(np.min(np.abs(0.5 * xi * np.asarray(omega0) - 1.0)))
