"""Animation of the complex frequencies as ξ grows from zero (the paper's supplemental movie).

Johnson, Hu & Makse, Phys. Rev. E 91, 062208 (2015), Ref. [18]: "the red
symbols indicate the corresponding current value of each eigen-frequency and
the blue symbols indicate all the frequencies for the previous values of ξ".
Each frame shows, at one ξ,

* all 6N complex frequencies ω = iλ of Eq. 4, λ the eigenvalues of A of
  Eq. 23 (through :class:`simulate.spectrum.solvers.DampedSolver`, eigenvalues only),
  as cyclic f = ω/2π in kHz, e^{-iωt} convention: underdamped pairs in the 4th
  and 3rd quadrants (ω⁺ and ω⁻ = −(ω⁺)*), overdamped roots on the negative
  imaginary axis (Eq. 7 beyond ξ_nc), near-zero roots at the origin;
* the circle of Eq. 11, |f + i/(2πξ)| = 1/(2πξ), on which every underdamped
  root would lie under proportional damping (none at ξ = 0);
* the roots of every previous frame, in light blue (the trajectories).

At ξ = 0 the roots are ±ω_n0 on the real axis (the undamped spectrum of K̃,
Eq. 5). The GIF is written through :class:`matplotlib.animation.PillowWriter`
(Pillow comes with matplotlib), atomically (temporary file in the same folder,
then ``os.replace``).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import matplotlib
from tqdm.auto import tqdm

from simulate.spectrum.solvers import DampedSolver

matplotlib.use("Agg")
import numpy as np  # noqa: E402
import scipy.sparse as sp  # noqa: E402
from matplotlib.animation import PillowWriter  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from invert.common.files import atomic_path  # noqa: E402
from invert.common.units import KHZ  # noqa: E402

#: Axes rectangle (left, bottom, width, height) in figure fractions: fixed, so that a
#: pixel of a frame maps to a known complex frequency.
AXES_RECT = (0.13, 0.11, 0.83, 0.79)
#: Frame size in inches and resolution (dots per inch): 640 x 480 pixels.
FIGSIZE = (6.4, 4.8)
DPI = 100
CURRENT_COLOR = "#ff0000"   # the paper's red: the roots at the frame's ξ
HISTORY_COLOR = "#9ec5ea"   # light blue: the roots of all previous frames
CIRCLE_COLOR = "#202020"


def check_inputs(K: sp.sparray | np.ndarray, B: sp.sparray | np.ndarray, masses: np.ndarray,
                 xi_values: Sequence[float] | np.ndarray) -> np.ndarray:
    """Validate the matrices, masses and ξ values of an animation; return ξ as an array.

    Parameters
    ----------
    K, B : sparse or ndarray, shape (3N, 3N)
        Stiffness and damping matrices in N/m.
    masses : array_like, shape (N,)
        Sphere masses in kg (> 0).
    xi_values : sequence of float
        ξ in s, one per frame: non-decreasing, finite, the first one 0.

    Returns
    -------
    ndarray of float
        The ξ values in s.

    Raises
    ------
    ValueError
        Naming the offending parameter.
    """
    m = np.asarray(masses, dtype=float).ravel()
    if m.size == 0 or not np.all(np.isfinite(m) & (m > 0)):
        raise ValueError("masses must be a non-empty array of finite values > 0 kg")
    for name, mat in (("K", K), ("B", B)):
        if mat.shape != (3 * m.size, 3 * m.size):
            raise ValueError(f"{name} has shape {mat.shape}; {m.size} masses need "
                             f"({3 * m.size}, {3 * m.size})")
    xi = np.asarray(xi_values, dtype=float).ravel()
    if xi.size == 0:
        raise ValueError("xi_values is empty: one frame per value is needed")
    if not np.all(np.isfinite(xi)) or np.any(xi < 0):
        raise ValueError("xi_values must be finite and >= 0 s")
    if xi[0] != 0.0:
        raise ValueError(f"xi_values[0] must be 0 (the animation starts from the undamped "
                         f"spectrum), got {xi[0]!r} s")
    if np.any(np.diff(xi) < 0):
        k = int(np.flatnonzero(np.diff(xi) < 0)[0]) + 1
        raise ValueError(f"xi_values must be non-decreasing: xi_values[{k}] = {xi[k]!r} s "
                         f"< xi_values[{k - 1}] = {xi[k - 1]!r} s")
    return xi


def damped_frames(K: sp.sparray | np.ndarray, B: sp.sparray | np.ndarray, masses: np.ndarray,
                  xi_values: Sequence[float] | np.ndarray, *, progress: bool = True) -> list:
    """All 6N complex frequencies (Eqs. 4, 23) at each ξ of an animation, eigenvalues only.

    Parameters
    ----------
    K, B : sparse or ndarray, shape (3N, 3N)
        Stiffness and damping matrices in N/m.
    masses : array_like, shape (N,)
        Sphere masses in kg.
    xi_values : sequence of float
        ξ in s (non-decreasing, the first 0).
    progress : bool
        Show a tqdm progress bar.

    Returns
    -------
    list of simulate.spectrum.solvers.DampedSpectrum
        One per ξ; ω in rad/s, classes ``underdamped``/``overdamped``/``zero``.
    """
    xi = check_inputs(K, B, masses, xi_values)
    solver = DampedSolver.from_matrices(sp.csr_array(K), sp.csr_array(B),
                                        np.asarray(masses, dtype=float))
    return [solver.solve(float(x)) for x in tqdm(xi, desc="animation spectra", leave=False,
                                                   unit="xi", disable=not progress)]


def frame_extent(omegas: Sequence[np.ndarray]) -> tuple[float, float, float, float]:
    """Axis limits (kHz) that keep every underdamped root of every frame in view.

    Parameters
    ----------
    omegas : sequence of ndarray of complex
        Roots in rad/s of each frame.

    Returns
    -------
    re_min, re_max, im_min, im_max : float
        In kHz: ±1.08 f_max horizontally (f_max the largest |Re f|), from a
        small margin above 0 downwards vertically (the 4th and 3rd quadrants, as
        the paper's Fig. 1), with one kHz the same length on both axes of the
        frame (:data:`AXES_RECT`, :data:`FIGSIZE`), so that the circles of
        Eq. 11 are drawn round. Overdamped roots deeper on the imaginary axis
        fall outside the frame (their number is shown).
    """
    f = np.concatenate([np.asarray(w, dtype=complex).ravel() for w in omegas]) / KHZ
    fmax = float(np.max(np.abs(f.real), initial=0.0))
    if not fmax > 0:
        fmax = float(np.max(np.abs(f), initial=0.0)) or 1.0
    width = 2.16 * fmax
    height = width * (AXES_RECT[3] * FIGSIZE[1]) / (AXES_RECT[2] * FIGSIZE[0])
    top = 0.04 * height
    return -1.08 * fmax, 1.08 * fmax, top - height, top


def _marker_size(n_roots: int) -> float:
    """Marker area in points²: large for a few roots, small for thousands."""
    return float(np.clip(2400.0 / max(n_roots, 1), 1.5, 30.0))


def render_animation(spectra: Sequence, path: str | os.PathLike, *, fps: float = 10.0,
                     extent: tuple[float, float, float, float] | None = None,
                     progress: bool = True) -> Path:
    """Write the GIF of precomputed damped spectra, one frame each (atomically).

    Parameters
    ----------
    spectra : sequence of simulate.spectrum.solvers.DampedSpectrum
        One per frame, in order of ξ (s); ω in rad/s.
    path : path-like
        Output ``.gif``.
    fps : float
        Frames per second (> 0).
    extent : (re_min, re_max, im_min, im_max), optional
        Axis limits in kHz (default :func:`frame_extent` of all frames).
    progress : bool
        Show a tqdm progress bar.

    Returns
    -------
    Path
        ``path``.
    """
    if not (np.isfinite(fps) and fps > 0):
        raise ValueError(f"fps must be a finite number > 0, got {fps!r}")
    if len(spectra) == 0:
        raise ValueError("no spectra to animate")
    path = Path(path)
    if path.suffix.lower() != ".gif":
        raise ValueError(f"animation path {path}: must end in .gif")
    omegas = [np.asarray(s.omega, dtype=complex) for s in spectra]
    x0, x1, y0, y1 = frame_extent(omegas) if extent is None else map(float, extent)
    if not (x1 > x0 and y1 > y0):
        raise ValueError(f"extent {extent!r}: needs re_min < re_max and im_min < im_max (kHz)")
    size = _marker_size(max(w.size for w in omegas))
    fig = Figure(figsize=FIGSIZE, dpi=DPI)
    ax = fig.add_axes(AXES_RECT)
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_xlabel("Re f (kHz)")
    ax.set_ylabel("Im f (kHz)")
    ax.axhline(0.0, color="0.75", lw=0.6, zorder=0)
    ax.axvline(0.0, color="0.75", lw=0.6, zorder=0)
    circle, = ax.plot([], [], color=CIRCLE_COLOR, lw=0.9, zorder=2)
    current = ax.scatter([], [], s=size, c=CURRENT_COLOR, lw=0, zorder=3)
    title = ax.set_title("", fontsize=10)
    ax.text(0.01, 0.015, "red: roots at this ξ;  blue: at the smaller ξ;  line: circle of "
            "Eq. 11", transform=ax.transAxes, fontsize=7, color="0.3")
    theta = np.linspace(0.0, 2.0 * np.pi, 721)
    writer = PillowWriter(fps=fps)
    with atomic_path(path) as tmp:
        with writer.saving(fig, str(tmp), DPI):
            prev = None
            for k, (spec, w) in enumerate(tqdm(list(zip(spectra, omegas, strict=True)),
                                               desc="animation frames", unit="frame", leave=False,
                                               disable=not progress)):
                f = w / KHZ
                if prev is not None:      # last frame's roots join the history (blue)
                    ax.scatter(prev.real, prev.imag, s=size * 0.5, c=HISTORY_COLOR, lw=0,
                               zorder=1)
                current.set_offsets(np.column_stack([f.real, f.imag]))
                xi = float(spec.xi)
                if xi > 0:                # Eq. 11 in kHz: centre -i/(2πξ), radius 1/(2πξ)
                    r = 1.0 / (2.0 * np.pi * xi) / 1e3
                    circle.set_data(r * np.cos(theta), -r + r * np.sin(theta))
                else:
                    circle.set_data([], [])
                cls = np.asarray(spec.cls)
                n_od = int(np.sum(cls == "overdamped"))
                below = int(np.sum(f.imag < y0))
                title.set_text(f"2πξ = {2e3 * np.pi * xi:.4g} ms  (frame {k + 1}/{len(spectra)})"
                               f"\n{w.size} roots, {n_od} overdamped ({below} below the frame)")
                writer.grab_frame()
                prev = f
    return path


def frequency_animation(K: sp.sparray | np.ndarray, B: sp.sparray | np.ndarray,
                        masses: np.ndarray, xi_values: Sequence[float] | np.ndarray,
                        path: str | os.PathLike, *, fps: float = 10.0, progress: bool = True,
                        extent: tuple[float, float, float, float] | None = None) -> Path:
    """GIF of the complex frequencies (kHz) as ξ grows from 0, one frame per ξ.

    Parameters
    ----------
    K, B : sparse or ndarray, shape (3N, 3N)
        Stiffness (Eq. 21) and damping (Eq. 22) matrices in N/m.
    masses : array_like, shape (N,)
        Sphere masses in kg.
    xi_values : sequence of float
        ξ in s, one per frame: non-decreasing, the first 0.
    path : path-like
        Output ``.gif`` (written atomically).
    fps : float
        Frames per second.
    progress : bool
        Show tqdm progress bars.
    extent : (re_min, re_max, im_min, im_max), optional
        Axis limits in kHz (default :func:`frame_extent`).

    Returns
    -------
    Path
        ``path``.
    """
    spectra = damped_frames(K, B, masses, xi_values, progress=progress)
    return render_animation(spectra, path, fps=fps, extent=extent, progress=progress)


def paper_xi_grid(levels_s: Sequence[float], n_frames: int) -> np.ndarray:
    """ξ of the frames: 0, then a geometric grid from the smallest to the largest level.

    The damping levels themselves are frames (so the animation passes through
    every data set of Fig. 1); the other frames fill the range geometrically.

    Parameters
    ----------
    levels_s : sequence of float
        The damping levels ξ in s (> 0).
    n_frames : int
        Number of frames (>= number of distinct levels + 1).

    Returns
    -------
    ndarray of float, shape (n_frames,)
        ξ in s, ascending, the first 0.
    """
    lv = np.unique(np.asarray(levels_s, dtype=float).ravel())
    if lv.size == 0 or not np.all(np.isfinite(lv) & (lv > 0)):
        raise ValueError("levels_s must be finite values > 0 s")
    if n_frames < lv.size + 1:
        raise ValueError(f"n_frames = {n_frames} is too few for 0 and {lv.size} levels")
    n_fill = n_frames - 1 - lv.size
    if lv.size == 1 or n_fill == 0:
        fill = np.zeros(0)
        if n_fill:
            fill = np.linspace(0.0, lv[0], n_fill + 2)[1:-1]
    else:
        grid = np.geomspace(lv[0], lv[-1], n_fill + lv.size)
        # drop the grid points nearest (in log) to each level, keep the levels exactly
        keep = np.ones(grid.size, dtype=bool)
        for v in lv:
            d = np.abs(np.log(grid / v))
            d[~keep] = np.inf
            keep[int(np.argmin(d))] = False
        fill = grid[keep]
    return np.concatenate([[0.0], np.sort(np.concatenate([fill, lv]))])
