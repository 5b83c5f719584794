"""Tests of simulate.plots.animation: the GIF of the complex frequencies as ξ grows from zero.

The truth is built here: a two-sphere system of springs (to the ground along
x, y, z and one between the spheres), its undamped frequencies from
``numpy.linalg.eigh`` of M^{-1/2} K M^{-1/2}, its damped roots from
``numpy.linalg.eigvals`` of the companion matrix of Eq. 23 written out in this
file. The GIF is read back with Pillow and the red markers of a frame are
located in its pixels.
"""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image
from scipy import ndimage

from simulate.plots import animation

KHZ = 2.0 * np.pi * 1e3


def two_sphere_system() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """K, B (N/m) and masses (kg) of two spheres on springs; B has one constant for all."""
    masses = np.array([2.0e-3, 3.5e-3])
    K = np.zeros((6, 6))
    B = np.zeros((6, 6))
    c = 4.0e4                                     # the same damping constant on every spring
    ground = [(0, 0, 1.0e5), (0, 1, 3.0e5), (0, 2, 9.0e5),
              (1, 0, 1.7e6), (1, 1, 5.5e5), (1, 2, 2.6e6)]
    for i, axis, k in ground:
        K[3 * i + axis, 3 * i + axis] += k
        B[3 * i + axis, 3 * i + axis] += c
    n = np.array([1.0, 0.4, 0.2])
    n /= np.linalg.norm(n)
    nn = np.outer(n, n)
    for mat, k in ((K, 2.0e5), (B, c)):
        for a, b, s in ((0, 0, 1), (1, 1, 1), (0, 1, -1), (1, 0, -1)):
            mat[3 * a:3 * a + 3, 3 * b:3 * b + 3] += s * k * nn
    return K, B, masses


def undamped_khz(K: np.ndarray, masses: np.ndarray) -> np.ndarray:
    """Independent ω0/2π in kHz: eigh of M^{-1/2} K M^{-1/2}."""
    s = 1.0 / np.sqrt(np.repeat(masses, 3))
    w2 = np.linalg.eigh(s[:, None] * K * s[None, :])[0]
    return np.sqrt(w2) / KHZ


def damped_khz(K: np.ndarray, B: np.ndarray, masses: np.ndarray, xi: float) -> np.ndarray:
    """Independent ω/2π in kHz: eigenvalues λ of A (Eq. 23), ω = iλ."""
    n = K.shape[0]
    minv = np.diag(1.0 / np.repeat(masses, 3))
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-minv @ K, -xi * minv @ B]])
    return 1j * np.linalg.eigvals(A) / KHZ


def red_points(frame: Image.Image, extent: tuple[float, float, float, float]) -> np.ndarray:
    """Centres (kHz, complex) of the red markers of one GIF frame."""
    rgb = np.asarray(frame.convert("RGB")).astype(int)
    red = (rgb[..., 0] > 180) & (rgb[..., 1] < 90) & (rgb[..., 2] < 90)
    labels, n = ndimage.label(red)
    centres = np.array(ndimage.center_of_mass(red, labels, range(1, n + 1)))
    h, w = red.shape
    left, bottom, width, height = animation.AXES_RECT
    x0, x1, y0, y1 = extent
    px = centres[:, 1] + 0.5                       # pixel centres, from the left
    py = h - (centres[:, 0] + 0.5)                 # from the bottom
    re = x0 + (px - left * w) / (width * w) * (x1 - x0)
    im = y0 + (py - bottom * h) / (height * h) * (y1 - y0)
    return re + 1j * im


def test_first_frame_shows_plus_minus_omega0_and_frame_count(tmp_path):
    K, B, masses = two_sphere_system()
    f0 = undamped_khz(K, masses)
    fmax = f0.max()
    assert np.min(np.diff(f0)) > 0.04 * fmax      # separate markers (setup check)
    extent = (-1.2 * fmax, 1.2 * fmax, -1.2 * fmax, 0.1 * fmax)
    xi = np.array([0.0, 1e-6, 4e-6, 1.6e-5, 6.4e-5])
    out = animation.frequency_animation(K, B, masses, xi, tmp_path / "a.gif", fps=5,
                                        progress=False, extent=extent)
    assert out == tmp_path / "a.gif"
    assert [p.name for p in tmp_path.iterdir()] == ["a.gif"]       # no temporary left
    with Image.open(out) as im:
        assert im.n_frames == xi.size
        assert im.size == (640, 480)
        im.seek(0)
        pts = red_points(im, extent)
    assert pts.size == 2 * f0.size                # every root a separate marker
    one_px = (extent[1] - extent[0]) / (animation.AXES_RECT[2] * 640)
    got = np.sort(pts.real)
    want = np.sort(np.concatenate([-f0, f0]))
    np.testing.assert_allclose(got, want, atol=1.5 * one_px)
    np.testing.assert_allclose(pts.imag, 0.0, atol=1.5 * one_px)   # on the real axis


def test_later_frame_matches_independent_damped_roots(tmp_path):
    K, B, masses = two_sphere_system()
    fmax = undamped_khz(K, masses).max()
    extent = (-1.2 * fmax, 1.2 * fmax, -1.2 * fmax, 0.1 * fmax)
    xi = np.array([0.0, 2e-6])
    out = animation.frequency_animation(K, B, masses, xi, tmp_path / "b.gif", progress=False,
                                        extent=extent)
    want = damped_khz(K, B, masses, xi[1])
    assert np.all(np.abs(want.real) > 0.05 * fmax)   # underdamped, well separated
    with Image.open(out) as im:
        im.seek(1)
        pts = red_points(im, extent)
    one_px = (extent[1] - extent[0]) / (animation.AXES_RECT[2] * 640)
    assert pts.size == want.size
    # pair each found marker with the nearest true root
    d = np.abs(pts[:, None] - want[None, :])
    assert np.max(d.min(axis=1)) < 1.5 * one_px
    assert np.unique(d.argmin(axis=1)).size == want.size


def test_default_extent_keeps_underdamped_roots_in_view():
    K, B, masses = two_sphere_system()
    spectra = animation.damped_frames(K, B, masses, [0.0, 1e-5], progress=False)
    x0, x1, y0, y1 = animation.frame_extent([s.omega for s in spectra])
    f = np.concatenate([s.omega for s in spectra]) / KHZ
    under = np.abs(f.real) > 0
    assert np.all((f.real[under] > x0) & (f.real[under] < x1))
    assert np.all((f.imag[under] > y0) & (f.imag[under] < y1))
    assert x0 == -x1 and y1 > 0


@pytest.mark.parametrize("xi, match", [
    ([1e-6, 2e-6], "must be 0"),
    ([0.0, 2e-6, 1e-6], r"xi_values\[2\]"),
    ([0.0, np.nan], "finite"),
    ([], "empty"),
])
def test_bad_xi_values(tmp_path, xi, match):
    K, B, masses = two_sphere_system()
    with pytest.raises(ValueError, match=match):
        animation.frequency_animation(K, B, masses, xi, tmp_path / "c.gif", progress=False)


def test_bad_shapes_and_path(tmp_path):
    K, B, masses = two_sphere_system()
    with pytest.raises(ValueError, match="3 masses need"):
        animation.frequency_animation(K, B, np.r_[masses, 1e-3], [0.0], tmp_path / "d.gif",
                                      progress=False)
    with pytest.raises(ValueError, match=r"\.gif"):
        animation.frequency_animation(K, B, masses, [0.0], tmp_path / "d.png", progress=False)
    assert not any(tmp_path.iterdir())


def test_paper_xi_grid_holds_every_level_and_fills_geometrically():
    levels = np.array([0.0008, 0.008, 0.08, 0.4, 0.8, 1.6]) / (2e3 * np.pi)
    grid = animation.paper_xi_grid(levels, 40)
    assert grid.size == 40 and grid[0] == 0.0
    assert np.all(np.diff(grid) > 0)
    for v in levels:
        assert np.any(grid == v)
    ratios = grid[2:] / grid[1:-1]
    # geometric fill: no ratio beyond twice the plain geometric step over the range
    step = (levels[-1] / levels[0]) ** (1.0 / (grid.size - 2))
    assert ratios.max() < step ** 2
    with pytest.raises(ValueError, match="too few"):
        animation.paper_xi_grid(levels, 6)
