"""Make the shipped sample spectra: a damped random 3D spring network.

The sample stands in for the simulator (``granular-dos simulate``) until that
lands, and is small enough to invert in a second. It follows the model of
Johnson, Hu & Makse, Phys. Rev. E 91, 062208 (2015):

* N point masses (a grain each, 3 translational degrees of freedom) at random
  positions in a box; springs along the edges of their Delaunay tetrahedra
  (a rigid network), and springs to a rigid floor for the grains of the bottom
  layer (so that there are no zero modes). Each spring acts along its own
  direction, K_ij = k_ij d̂ d̂ (Eq. 21), with exponentially distributed stiffness
  (like the broad force distributions of granular packings).
* Damping matrix of the same form, B_ij = b_ij d̂ d̂, with
  b_ij = (1 − ε) k_ij + ε ⟨k⟩: for ε = 0 the damping is exactly proportional
  (B = K, Eq. 8); for ε = 1 every contact is damped with the mean stiffness as in
  the paper's Eq. 22. The sample uses a small ε, so B = K + ΔB (Eq. 12) with a
  small non-proportional part ΔB_ij = ε (⟨k⟩ − k_ij) d̂ d̂.
* The complex frequencies at each ξ are ω = iλ with λ the eigenvalues of the
  matrix A of Eq. 23; the undamped truth ω_n0 are the square roots of the
  eigenvalues of K̃ = M^{-1/2} K M^{-1/2}, and the true
  ΔB̃_nn = ẽ_n0ᵀ ΔB̃ ẽ_n0 (Eq. 15, unit eigenvectors).

The stiffness is scaled so that the highest undamped frequency is
``F_MAX_KHZ``; the damping levels are given as 2πξ in ms, the way the paper
quotes them beside frequencies in kHz.

Written files (next to this script):

``spring_network.csv``
    All damping levels in one file with a ``dataset`` column; per level one row
    per underdamped mode (the 4th-quadrant member ω⁺ only, as a measurement of
    positive frequencies gives) and both roots of every overdamped mode
    (on the negative imaginary axis). Cyclic frequency f = ω/2π in kHz,
    convention e^{-iωt}; noise-free (a simulation, as in the paper).
``spring_network_noisy.csv``
    One damping level with no overdamped modes, with Gaussian measurement
    noise of stated 1σ (columns ``re_err``, ``im_err``), for the weighted fit.
``spring_network_truth.csv``
    The truth in SI, one row per undamped mode: ``mode``, ``omega0`` (rad/s),
    ``dB_nn`` ((rad/s)²), ``xi_nc`` (s, critical ξ = 2/ω0 of Eq. 9).

Run ``python sample_data/make_spring_network.py``; the output is the same on
every run (seeded numpy Generator; values written with 12 significant digits).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from scipy.spatial import Delaunay

SEED = 20150611
N_GRAINS = 60  # 180 degrees of freedom
EPSILON = 0.15  # share of uniform (Eq. 22-like) contact damping
F_MAX_KHZ = 12.0  # highest undamped frequency, kHz
TWO_PI_XI_MS = (0.002, 0.02, 0.2, 0.5)  # damping levels, 2πξ in ms
NOISY_TWO_PI_XI_MS = 0.02
NOISE_REL = 2e-3  # 1σ of Re and Im, relative to |ω|, in the noisy file


def network(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Random rigid spring network anchored to a floor.

    Parameters
    ----------
    rng : numpy.random.Generator
        Random source.
    n : int
        Number of grains (point masses).

    Returns
    -------
    masses : ndarray, shape (n,)
        Grain masses in units of the mean mass (dimensionless here; the
        stiffness is rescaled afterwards to set the frequency scale).
    springs : ndarray, shape (m, 2)
        Grain indices of each spring; index −1 means the rigid floor.
    directions : ndarray, shape (m, 3)
        Unit vector along each spring.
    """
    pos = rng.uniform(0.0, 1.0, size=(n, 3)) * np.array([1.0, 1.0, 0.8])
    masses = rng.uniform(0.7, 1.3, size=n)
    tet = Delaunay(pos).simplices
    pairs = np.concatenate([tet[:, [a, b]] for a in range(4) for b in range(a + 1, 4)])
    pairs = np.unique(np.sort(pairs, axis=1), axis=0)
    d = pos[pairs[:, 1]] - pos[pairs[:, 0]]
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    # bottom layer: three non-coplanar springs to the floor per grain
    bottom = np.flatnonzero(pos[:, 2] < 0.2)
    floor_dirs = np.array([[0.0, 0.0, 1.0], [0.6, 0.0, 0.8], [0.0, 0.6, 0.8]])
    fpairs = np.stack([np.repeat(bottom, 3), np.full(3 * bottom.size, -1)], axis=1)
    fdirs = np.tile(floor_dirs, (bottom.size, 1))
    return masses, np.concatenate([pairs, fpairs]), np.concatenate([d, fdirs])


def assemble(n: int, springs: np.ndarray, dirs: np.ndarray, k: np.ndarray) -> np.ndarray:
    """Stiffness-like matrix Σ k_s d̂d̂ over springs (Eq. 21), shape (3n, 3n).

    Parameters
    ----------
    n : int
        Number of grains.
    springs, dirs : ndarray
        As returned by :func:`network`.
    k : ndarray, shape (m,)
        Constant of each spring (stiffness or damping, any unit).

    Returns
    -------
    ndarray
        The symmetric matrix in the order x0, y0, z0, x1, ...
    """
    mat = np.zeros((3 * n, 3 * n))
    for (i, j), e, ks in zip(springs, dirs, k, strict=True):
        block = ks * np.outer(e, e)
        si = slice(3 * i, 3 * i + 3)
        mat[si, si] += block
        if j >= 0:
            sj = slice(3 * j, 3 * j + 3)
            mat[sj, sj] += block
            mat[si, sj] -= block
            mat[sj, si] -= block
    return mat


def damped_frequencies(mass: np.ndarray, K: np.ndarray, B: np.ndarray, xi: float) -> np.ndarray:
    """Complex frequencies ω = iλ from the eigenvalues λ of A (Eq. 23).

    Parameters
    ----------
    mass : ndarray, shape (3n,)
        Diagonal of M in kg.
    K, B : ndarray, shape (3n, 3n)
        Stiffness (N/m) and damping (N/m, ξ factored out, Eq. 3) matrices.
    xi : float
        Damping parameter ξ in s.

    Returns
    -------
    ndarray of complex, shape (6n,)
        All complex frequencies in rad/s, convention e^{-iωt} (Im ω < 0).
    """
    dof = mass.size
    A = np.zeros((2 * dof, 2 * dof))
    A[:dof, dof:] = np.eye(dof)
    A[dof:, :dof] = -K / mass[:, None]
    A[dof:, dof:] = -xi * B / mass[:, None]
    return 1j * np.linalg.eigvals(A)


def measured_rows(omega: np.ndarray) -> np.ndarray:
    """Keep what a measurement of positive frequencies lists.

    Underdamped modes: the 4th-quadrant member only. Overdamped roots (purely
    imaginary: the eigenvalue of the real matrix A is real): both. Sorted by |ω|.

    Parameters
    ----------
    omega : ndarray of complex
        All 6n complex frequencies in rad/s.

    Returns
    -------
    ndarray of complex
    """
    on_axis = omega.real == 0.0
    keep = on_axis | (omega.real > 0.0)
    out = omega[keep]
    return out[np.argsort(np.abs(out), kind="stable")]


def _g(x: float) -> str:
    return f"{x:.12g}"


def main(argv: list[str] | None = None) -> int:
    """Write the sample files next to this script (or into ``--out``)."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=Path(__file__).resolve().parent)
    args = parser.parse_args(argv)
    rng = np.random.default_rng(SEED)
    masses, springs, dirs = network(rng, N_GRAINS)
    k = rng.exponential(1.0, size=len(springs)) + 0.1
    b = (1.0 - EPSILON) * k + EPSILON * k.mean()
    mass = np.repeat(masses, 3)
    K = assemble(N_GRAINS, springs, dirs, k)
    B = assemble(N_GRAINS, springs, dirs, b)
    # undamped truth; then scale K and B together so that f_max = F_MAX_KHZ
    msq = 1.0 / np.sqrt(mass)
    w2, vec = np.linalg.eigh(K * msq[:, None] * msq[None, :])
    scale = (2 * np.pi * F_MAX_KHZ * 1e3) ** 2 / w2.max()
    K, B, w2 = K * scale, B * scale, w2 * scale
    omega0 = np.sqrt(w2)
    dBt = (B - K) * msq[:, None] * msq[None, :]
    dB_nn = np.einsum("in,ij,jn->n", vec, dBt, vec)

    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    head = ["# unit: kHz", "# quantity: f", "# convention: exp(-iwt)"]
    to_khz = 1.0 / (2 * np.pi * 1e3)

    lines = [*head,
             f"# random 3D spring network, {N_GRAINS} grains ({3 * N_GRAINS} DOF), "
             f"B = K + dB with epsilon = {EPSILON}; seed {SEED}; "
             "made by sample_data/make_spring_network.py",
             "# dataset = 2*pi*xi in ms; underdamped: 4th-quadrant root only; "
             "overdamped: both roots",
             "dataset,mode_id,re,im"]
    for level in TWO_PI_XI_MS:
        xi = level * 1e-3 / (2 * np.pi)
        w = measured_rows(damped_frequencies(mass, K, B, xi)) * to_khz
        name = f"2pi_xi_{level:g}ms"
        lines += [f"{name},{i + 1},{_g(z.real)},{_g(z.imag)}" for i, z in enumerate(w)]
    (out / "spring_network.csv").write_text("\n".join(lines) + "\n")

    xi = NOISY_TWO_PI_XI_MS * 1e-3 / (2 * np.pi)
    w = measured_rows(damped_frequencies(mass, K, B, xi)) * to_khz
    sig = NOISE_REL * np.abs(w)
    wn = w + sig * (rng.standard_normal(w.size) + 1j * rng.standard_normal(w.size))
    lines = [*head,
             f"# the network of spring_network.csv at 2*pi*xi = {NOISY_TWO_PI_XI_MS} ms, "
             f"Gaussian noise of 1 sigma = {NOISE_REL:g} |f| on re and im",
             "mode_id,re,im,re_err,im_err"]
    lines += [f"{i + 1},{_g(z.real)},{_g(z.imag)},{_g(s)},{_g(s)}"
              for i, (z, s) in enumerate(zip(wn, sig, strict=True))]
    (out / "spring_network_noisy.csv").write_text("\n".join(lines) + "\n")

    lines = ["# truth of spring_network*.csv in SI: omega0 rad/s, dB_nn (rad/s)^2, xi_nc s",
             "mode,omega0,dB_nn,xi_nc"]
    lines += [f"{n + 1},{_g(o)},{_g(d)},{_g(2.0 / o)}"
              for n, (o, d) in enumerate(zip(omega0, dB_nn, strict=True))]
    (out / "spring_network_truth.csv").write_text("\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
