"""The true poles, residues and modal masses of the effective mass M̃(ω), and pole matching.

The poles of M̃(ω) = M_grains + ω² 1ᵀM (K − iωξB − ω²M)⁻¹ M1
(:mod:`simulate.spectrum.effective_mass`) are the damped frequencies of Eq. 4 of
Johnson, Hu & Makse, PRE 91, 062208 (2015): the eigenvalues of the first-order
form (Eq. 23), ω = iλ, found here densely with ``scipy.linalg.eig`` (small
packings only). With the right eigenvectors e_k (the matrices are symmetric, so
they are the left ones too), the resolvent is Σ_k e_k e_kᵀ/((ω − ω_k) e_kᵀQ'(ω_k)e_k)
with Q(ω) = K − iωξB − ω²M, so the residue of M̃ at ω_k is

    A_k = ω_k² (e_kᵀM1)² / (e_kᵀ(−iξB − 2ω_kM)e_k),

and the modal mass of pole k (its pair's contribution to M̃(0)) is
m_k = −2 Re(A_k/ω_k) for an underdamped pair, −A_k/ω_k for an overdamped root
(the convention of :mod:`invert.poles.model`).

:func:`match_poles` pairs found poles with true ones for the validation
metrics (recovered fraction, spurious poles, coverage of the intervals).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from simulate.spectrum.effective_mass import vertical_unit
from simulate.spectrum.trajectories import dofs_masses

__all__ = ["TruePoles", "effective_mass_poles", "match_poles"]


@dataclass(frozen=True)
class TruePoles:
    """Poles of M̃ in the e^{-iωt} convention: 4th-quadrant members and axis roots.

    Attributes
    ----------
    poles : ndarray of complex
        ω_k in rad/s (Re > 0 underdamped, Re = 0 overdamped), by |ω_k|.
    residues : ndarray of complex
        A_k in kg·rad/s.
    modal_mass : ndarray of float
        m_k in kg.
    grain_mass : float
        M_grains in kg.
    """

    poles: np.ndarray
    residues: np.ndarray
    modal_mass: np.ndarray
    grain_mass: float


def effective_mass_poles(K, B, masses: np.ndarray, xi: float, *,
                         zero_rtol: float = 1e-8, axis_rtol: float = 1e-9) -> TruePoles:
    """All poles of M̃(ω) with their residues and modal masses (dense; small packings).

    Parameters
    ----------
    K, B : sparse or dense matrix, shape (3N, 3N)
        Stiffness and damping matrices in N/m.
    masses : array of float, shape (3N,) or (N,)
        Masses in kg.
    xi : float
        Damping parameter ξ in s.
    zero_rtol : float
        Roots with |ω| ≤ zero_rtol·max|ω| (zero modes, rattlers) are left out.
    axis_rtol : float
        Roots with |Re ω| ≤ axis_rtol·|ω| are put on the imaginary axis.

    Returns
    -------
    TruePoles
    """
    Kd = K.toarray() if hasattr(K, "toarray") else np.asarray(K, dtype=float)
    Bd = B.toarray() if hasattr(B, "toarray") else np.asarray(B, dtype=float)
    n = Kd.shape[0]
    m = dofs_masses(masses, n)
    A = np.block([[np.zeros((n, n)), np.eye(n)],
                  [-Kd / m[:, None], -xi * Bd / m[:, None]]])
    lam, V = scipy.linalg.eig(A)
    roots = 1j * lam
    E = V[:n]
    one = vertical_unit(n)
    rhs = m * one
    big = np.abs(roots).max()
    keep = (np.abs(roots) > zero_rtol * big)
    axis = np.abs(roots.real) <= axis_rtol * np.abs(roots)
    keep &= (roots.real > 0) | axis
    idx = np.flatnonzero(keep)
    res = np.empty(idx.size, complex)
    for j, k in enumerate(idx):
        e = E[:, k]
        dq = (-1j * xi * Bd) @ e - 2 * roots[k] * (m * e)
        res[j] = roots[k] ** 2 * (e @ rhs) ** 2 / (e @ dq)
    p = roots[idx]
    ax = axis[idx]
    p = np.where(ax, 1j * p.imag, p)
    res = np.where(ax, 1j * res.imag, res)   # exact symmetry: axis residues are imaginary
    ratio = res / p
    mm = np.where(ax, -ratio.real, -2.0 * ratio.real)
    o = np.argsort(np.abs(p), kind="stable")
    return TruePoles(p[o], res[o], mm[o], float(one @ rhs))


def match_poles(found: np.ndarray, truth: np.ndarray, *, rtol: float = 0.01
                ) -> tuple[np.ndarray, np.ndarray]:
    """One-to-one matching of found poles to true ones within rtol·|ω_true|.

    Greedy by distance: the closest (found, true) pair within the tolerance is
    matched first, then the next among the rest.

    Parameters
    ----------
    found, truth : array of complex
        Poles in rad/s.
    rtol : float
        Largest |found − true|/|true| of a match.

    Returns
    -------
    of_truth : ndarray of int
        For each true pole the index of its found pole, or −1.
    of_found : ndarray of int
        For each found pole the index of its true pole, or −1 (a spurious pole).
    """
    f = np.asarray(found, complex)
    t = np.asarray(truth, complex)
    of_truth = np.full(t.size, -1)
    of_found = np.full(f.size, -1)
    if f.size == 0 or t.size == 0:
        return of_truth, of_found
    d = np.abs(f[:, None] - t[None, :]) / np.abs(t)[None, :]
    order = np.argsort(d, axis=None)
    for flat in order:
        i, j = np.unravel_index(flat, d.shape)
        if d[i, j] > rtol:
            break
        if of_found[i] < 0 and of_truth[j] < 0:
            of_found[i], of_truth[j] = j, i
    return of_truth, of_found
