"""FIRE 2.0 energy minimisation, one loop for the settler and the periodic compression.

Guénolé et al., *Assessment and optimization of the fast inertial relaxation
engine (FIRE) for energy minimization in atomistic simulations and its
implementation in LAMMPS*, Comput. Mater. Sci. 175, 109584 (2020): their
Algorithm 2 with the parameters of their Table 1 (:data:`FIRE2`): semi-implicit
Euler, the half-step-back correction when the power P = F·v turns negative, the
initial delay, Δt_max = min(10 Δt_MD, 1.9/ω_max) and Δt_min = 0.02 Δt_MD with
Δt_MD = 0.2/ω_max (ω_max a bound on the largest frequency of M⁻¹K, recomputed at
every neighbour-list rebuild).

The caller supplies the physics as callbacks: the net force and its residual
measure at given positions (:mod:`simulate.packing.settle` — Hertz contacts,
walls and gravity, residual in m g; :mod:`simulate.packing.compress` — Hertz
contacts in the periodic cell, residual in mean contact forces) and the bound
ω_max.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

#: FIRE 2.0 parameters, Guénolé et al. (2020) Table 1
FIRE2 = {"n_delay": 20, "f_inc": 1.1, "f_dec": 0.5, "alpha_start": 0.25, "f_alpha": 0.99,
         "dt_max_factor": 10.0, "dt_min_factor": 0.02, "n_negative_max": 2000,
         "initial_delay": True}

#: ``forces(x)`` -> (net force (N, 3) in N, residual, whether the neighbour list was rebuilt)
ForceCallback = Callable[[np.ndarray], tuple[np.ndarray, float, bool]]


@dataclass
class FireRun:
    """What one FIRE 2.0 minimisation ended with.

    Attributes
    ----------
    positions : ndarray, shape (N, 3)
        Final centres in m.
    forces : ndarray, shape (N, 3)
        Net forces at them in N.
    residual : float
        The force callback's residual there.
    steps : int
        FIRE steps taken.
    stopped_by : str
        ``"tolerance"``, ``"step limit"`` or ``"no progress"`` (P ≤ 0 for more
        than N_P<0,max steps in a row).
    dt_md : float
        Δt_MD = 0.2/ω_max at the start, in s.
    """

    positions: np.ndarray
    forces: np.ndarray
    residual: float
    steps: int
    stopped_by: str
    dt_md: float


def flat_dot(a: np.ndarray, b: np.ndarray) -> float:
    """Σ a·b over all elements, without BLAS (threaded BLAS dots stall on a shared machine).

    Parameters
    ----------
    a, b : ndarray
        Arrays of the same size (any shape; e.g. forces in N and velocities in m/s).

    Returns
    -------
    float
        The sum of the elementwise products, in the product of their units.
    """
    return float(np.einsum("i,i->", a.ravel(), b.ravel()))


def fire2(x: np.ndarray, forces: ForceCallback, omega_bound: Callable[[np.ndarray], float],
          inv_m: np.ndarray | float, tol: float, max_steps: int, *,
          record: Callable[[int, float], None] | None = None, record_every: int = 50,
          dt_first: bool = False) -> FireRun:
    """Minimise the energy whose negative gradient ``forces`` returns, by FIRE 2.0.

    Parameters
    ----------
    x : ndarray, shape (N, 3)
        Start centres in m (not modified).
    forces : callable
        ``forces(x)`` -> (net force (N, 3) in N, residual, rebuilt): the residual is
        the stopping measure (any unit, compared with ``tol``); ``rebuilt`` says the
        neighbour list was rebuilt, after which ``omega_bound`` is asked again.
    omega_bound : callable
        ``omega_bound(x)`` -> an upper bound on the largest frequency of M⁻¹K, rad/s.
    inv_m : ndarray of shape (N, 1), or float
        1/m_i in 1/kg (one float when all masses are equal).
    tol : float
        Stop when the residual is ≤ ``tol``.
    max_steps : int
        Step limit.
    record : callable, optional
        ``record(step, residual)`` at step 0 and every ``record_every`` steps.
    record_every : int, optional
        Steps between records (default 50).
    dt_first : bool, optional
        Form the velocity kick as (Δt F) M⁻¹ rather than (F M⁻¹) Δt: the same
        product rounded in the other order. The periodic compression uses it so
        that its packings stay the ones it wrote before this loop served both
        callers, bit for bit (docs/jamming.md's table).

    Returns
    -------
    FireRun
        Final positions, forces, residual, steps and why it stopped.
    """
    p = FIRE2
    x = np.array(x, dtype=float)
    f, res, _ = forces(x)
    omega = omega_bound(x)
    dt_md = 0.2 / omega
    dt = dt_md
    dt_max = min(p["dt_max_factor"] * dt_md, 1.9 / omega)
    dt_min = p["dt_min_factor"] * dt_md
    alpha = p["alpha_start"]
    v = np.zeros_like(x)
    acc = np.empty_like(x)
    n_pos = n_neg = 0
    if record is not None:
        record(0, res)
    step = 0
    stop = "tolerance"
    n_delay, f_inc, f_dec, f_alpha = p["n_delay"], p["f_inc"], p["f_dec"], p["f_alpha"]
    alpha_start, n_neg_max = p["alpha_start"], p["n_negative_max"]
    while res > tol:
        if step >= max_steps:
            stop = "step limit"
            break
        step += 1
        if flat_dot(f, v) > 0:
            n_pos += 1
            n_neg = 0
            if n_pos > n_delay:
                dt = min(dt * f_inc, dt_max)
                alpha *= f_alpha
        else:
            n_pos = 0
            n_neg += 1
            if n_neg > n_neg_max:
                stop = "no progress"
                break
            if not (p["initial_delay"] and step < n_delay):
                if dt * f_dec >= dt_min:
                    dt *= f_dec
                alpha = alpha_start
            v *= 0.5 * dt
            x -= v  # half step back
            v[:] = 0.0
        if dt_first:
            np.multiply(f, dt, out=acc)
            acc *= inv_m
        else:
            np.multiply(f, inv_m, out=acc)
            acc *= dt
        v += acc
        vn, fn = math.sqrt(flat_dot(v, v)), math.sqrt(flat_dot(f, f))
        if fn > 0:
            v *= 1.0 - alpha
            np.multiply(f, alpha * vn / fn, out=acc)
            v += acc
        np.multiply(v, dt, out=acc)
        x += acc
        f, res, rebuilt = forces(x)
        if rebuilt:
            omega = omega_bound(x)
            dt_max = min(p["dt_max_factor"] * dt_md, 1.9 / omega)
            dt = min(dt, dt_max)
        if record is not None and step % record_every == 0:
            record(step, res)
    return FireRun(positions=x, forces=f, residual=res, steps=step, stopped_by=stop,
                   dt_md=dt_md)
