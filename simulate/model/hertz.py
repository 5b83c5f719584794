"""The Hertz normal contact law (the paper's Eqs. 19-20) in the standard form of
docs/conventions.md.

Convention. δ is the FULL overlap: for two spheres δ = R_i + R_j − r (r the
centre distance), for a sphere on a wall δ = R − d (d the centre-to-wall
distance). Then

    F(δ)   = (4/3) E* √R* δ^{3/2}            (normal force, N)
    dF/dδ  = 2 E* √(R* δ)                    (contact stiffness, N/m; Eq. 20)
    U(δ)   = (8/15) E* √R* δ^{5/2}           (elastic energy, J)

with 1/E* = (1 − ν_1²)/E_1 + (1 − ν_2²)/E_2 and R* = R_1 R_2/(R_1 + R_2).
A rigid flat wall has infinite radius and modulus: R* = R, E* = E/(1 − ν²).

The paper's Eq. 19 reads F = (2/3) k_n R^{1/2} x^{3/2} with k_n = 4G/(1 − ν)
for identical spheres; it is the same law with x = δ/2 (the compression of
each sphere, half the full overlap) and E = 2G(1 + ν) — see
:func:`paper_eq19_force` and tests/test_hertz.py.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike


def effective_modulus(e1: float, nu1: float, e2: float = np.inf, nu2: float = 0.0) -> float:
    """Hertz contact modulus E* in Pa, 1/E* = (1−ν1²)/E1 + (1−ν2²)/E2.

    Parameters
    ----------
    e1, nu1 : float
        Young modulus (Pa) and Poisson ratio of body 1.
    e2, nu2 : float, optional
        The same for body 2; the default (E2 = ∞) is a rigid wall.

    Returns
    -------
    float
        E* in Pa.
    """
    inv = (1.0 - nu1 ** 2) / e1 + (0.0 if np.isinf(e2) else (1.0 - nu2 ** 2) / e2)
    return 1.0 / inv


def effective_radius(r1: ArrayLike, r2: ArrayLike | None = None) -> np.ndarray:
    """Hertz effective radius R* = R1 R2/(R1 + R2) in m; ``r2=None`` is a flat wall (R* = R1).

    Parameters
    ----------
    r1, r2 : array_like
        Radii in m.

    Returns
    -------
    ndarray
        R* in m.
    """
    r1 = np.asarray(r1, dtype=float)
    if r2 is None:
        return r1.copy()
    r2 = np.asarray(r2, dtype=float)
    return r1 * r2 / (r1 + r2)


def hertz_force(delta: ArrayLike, e_star: ArrayLike, r_star: ArrayLike) -> np.ndarray:
    """Normal force F = (4/3) E* √R* δ^{3/2} in N (0 where δ ≤ 0).

    Parameters
    ----------
    delta : array_like
        Full overlap δ in m.
    e_star : array_like
        Contact modulus E* in Pa.
    r_star : array_like
        Effective radius R* in m.

    Returns
    -------
    ndarray
        F in N.
    """
    d = np.maximum(np.asarray(delta, dtype=float), 0.0)
    return (4.0 / 3.0) * np.asarray(e_star) * np.sqrt(np.asarray(r_star) * d) * d


def hertz_stiffness(delta: ArrayLike, e_star: ArrayLike, r_star: ArrayLike) -> np.ndarray:
    """Contact stiffness dF/dδ = 2 E* √(R* δ) in N/m (0 where δ ≤ 0).

    Parameters
    ----------
    delta, e_star, r_star : array_like
        As :func:`hertz_force` (m, Pa, m).

    Returns
    -------
    ndarray
        dF/dδ in N/m.
    """
    d = np.maximum(np.asarray(delta, dtype=float), 0.0)
    return 2.0 * np.asarray(e_star) * np.sqrt(np.asarray(r_star) * d)


def hertz_energy(delta: ArrayLike, e_star: ArrayLike, r_star: ArrayLike) -> np.ndarray:
    """Elastic energy U = (8/15) E* √R* δ^{5/2} in J (0 where δ ≤ 0).

    Parameters
    ----------
    delta, e_star, r_star : array_like
        As :func:`hertz_force` (m, Pa, m).

    Returns
    -------
    ndarray
        U in J.
    """
    d = np.maximum(np.asarray(delta, dtype=float), 0.0)
    return (8.0 / 15.0) * np.asarray(e_star) * np.sqrt(np.asarray(r_star) * d) * d * d


def hertz_overlap(force: ArrayLike, e_star: ArrayLike, r_star: ArrayLike) -> np.ndarray:
    """Overlap δ = (3F/(4E*√R*))^{2/3} in m that carries the force F (N): the inverse law.

    Parameters
    ----------
    force : array_like
        Normal force in N (≥ 0).
    e_star, r_star : array_like
        Contact modulus (Pa) and effective radius (m).

    Returns
    -------
    ndarray
        δ in m.
    """
    f = np.maximum(np.asarray(force, dtype=float), 0.0)
    return (3.0 * f / (4.0 * np.asarray(e_star) * np.sqrt(np.asarray(r_star)))) ** (2.0 / 3.0)


def paper_eq19_force(x: ArrayLike, kn: float, radius: float) -> np.ndarray:
    """The paper's Eq. 19, F = (2/3) k_n R^{1/2} x^{3/2}, in N, for two identical spheres.

    Parameters
    ----------
    x : array_like
        The paper's compression x_ij in m: x = δ/2, half the full overlap.
    kn : float
        k_n = 4G/(1 − ν) in Pa.
    radius : float
        Sphere radius R in m.

    Returns
    -------
    ndarray
        F in N.
    """
    x = np.maximum(np.asarray(x, dtype=float), 0.0)
    return (2.0 / 3.0) * kn * np.sqrt(radius * x) * x


def paper_eq20_stiffness(x: ArrayLike, kn: float, radius: float) -> np.ndarray:
    """The paper's Eq. 20, k^N = dF/dx = k_n R^{1/2} x^{1/2}, in N/m (derivative in x = δ/2).

    Parameters
    ----------
    x : array_like
        Compression x = δ/2 in m.
    kn : float
        k_n = 4G/(1 − ν) in Pa.
    radius : float
        Sphere radius in m.

    Returns
    -------
    ndarray
        dF/dx in N/m; note dF/dδ = (dF/dx)/2.
    """
    x = np.maximum(np.asarray(x, dtype=float), 0.0)
    return kn * np.sqrt(radius * x)


def contact_duration(m_star: float, e_star: float, r_star: float, speed: float) -> float:
    """Duration of an elastic Hertz collision at approach speed v, in s.

    t_c = 2.868 (m*²/(R* E*² v))^{1/5} (Landau & Lifshitz, Theory of Elasticity §9),
    m* the reduced mass. Used to pick a stable time step.

    Parameters
    ----------
    m_star : float
        Reduced mass in kg.
    e_star, r_star : float
        Contact modulus (Pa) and effective radius (m).
    speed : float
        Approach speed in m/s (> 0).

    Returns
    -------
    float
        t_c in s.
    """
    return 2.868 * (m_star ** 2 / (r_star * e_star ** 2 * speed)) ** 0.2
