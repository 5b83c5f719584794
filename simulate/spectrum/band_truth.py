"""Per-mode truth in one frequency band without every eigenvector (Eqs. 5, 6, 9, 15, 23).

Johnson, Hu & Makse, Phys. Rev. E 91, 062208 (2015). The dense route
(:mod:`simulate.spectrum.truth`) diagonalises K̃ = M^{-1/2} K M^{-1/2} completely;
for a large packing the truth of a band lo ≤ ω_n0 ≤ hi is computed instead:

* **the band's undamped modes** (Eq. 5 at ξ = 0) by spectrum slicing: Sylvester's
  law of inertia on a sparse LDLᵀ factorisation of K̃ − σI (SuperLU with
  symmetric ordering and diagonal pivots, so the signs of U's diagonal are those
  of D) counts the eigenvalues below σ; the band [lo², hi²) is bisected until each
  slice holds at most ``max_per_slice`` modes, and each slice is solved by
  shift-invert Lanczos (``scipy.sparse.linalg.eigsh``) at its centre for the
  slice's count plus a margin. The modes found in every slice must equal the
  inertia count — an independent check — or the run stops with the numbers;
* the mode index of the dense route (position in the ascending list of all 3N
  undamped modes) is the inertia count below lo² plus the isolated DOFs plus the
  rank inside the band, so files and tests of both routes name the same mode;
* ΔB̃_nn = ẽ_n0ᵀ (B̃ − K̃) ẽ_n0 (Eq. 15) and ξ_nc to first order
  (:func:`simulate.spectrum.truth.mode_truth`) of those modes;
* the damped roots with lo ≤ |ω| ≤ hi at each ξ (Eq. 23) by the shift-invert
  Arnoldi windows of :func:`simulate.spectrum.damped_windows.band_roots`, with
  their eigenvectors, and the root ↔ mode map by squared overlaps with the band's
  modes (:func:`match_band_roots`): a root whose weight outside the band's
  modes exceeds every overlap with them belongs to a mode outside the band
  (mode −1, counted). With B = K the underdamped root of a mode has |ω| = ω_n0
  exactly (Eq. 9), so the same band holds it; overdamped pairs (Eq. 24) straddle
  ω_n0 and leave the band at high ξ — those modes are counted and reported
  (:func:`band_counts`), never dropped silently.

:func:`write_band_spectrum` writes the same files as the dense route
(``frequencies_xiK.csv``, ``roots_xiK.csv`` with the band's roots only,
``truth.csv`` with the band's modes only, ``truth.json`` with ``band``), so
``granular-dos validate`` inverts and compares them unchanged.
"""

from __future__ import annotations

import json
import time
import warnings
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.optimize import linear_sum_assignment
from tqdm.auto import tqdm

from invert.common.errors import ParameterError
from invert.common.files import write_text
from invert.modes import OVERDAMPED, UNDERDAMPED
from simulate.spectrum.damped_windows import BandSpectrum, band_roots
from simulate.spectrum.large import check_band
from simulate.spectrum.matrices import mass_normalise
from simulate.spectrum.solvers import (
    ZERO_RTOL,
    DampedSpectrum,
    UndampedSpectrum,
    _inf_norm,
    isolated_dofs,
)
from simulate.spectrum.stochastic_dos import zero_subspace
from simulate.spectrum.truth import (
    HUNGARIAN_MAX,
    RootMatch,
    _json_default,
    mode_truth,
    sparse_assignment,
    write_spectrum_files,
)

#: Largest number of modes solved by one shift-invert Lanczos run (one slice).
MAX_PER_SLICE = 120
#: Extra eigenvalues asked of each slice beyond its inertia count.
SLICE_MARGIN = 6
#: Relative width of the guard bands of :func:`band_modes` (modes just outside the band
#: that compete for its roots in the root ↔ mode map).
GUARD = 0.1


def inertia_below(A: sp.sparray, sigma: float) -> int:
    """Number of eigenvalues of the symmetric sparse ``A`` below ``sigma`` (Sylvester).

    Parameters
    ----------
    A : sparse, shape (m, m)
        Symmetric, (rad/s)² (any unit).
    sigma : float
        The shift, same unit.

    Returns
    -------
    int
        Negative pivots of the LDLᵀ factorisation of A − σI.

    Raises
    ------
    RuntimeError
        When SuperLU did not keep a symmetric permutation (the count would be
        meaningless) or the factor is singular at σ and at σ(1 ± 1e-9).
    """
    m = A.shape[0]
    eye = sp.eye_array(m, format="csc")
    last = None
    for s in (sigma, sigma * (1 + 1e-9), sigma * (1 - 1e-9)):
        try:
            lu = spla.splu(sp.csc_array(A - s * eye), permc_spec="MMD_AT_PLUS_A",
                           diag_pivot_thresh=0.0, options={"SymmetricMode": True})
        except RuntimeError as exc:          # exactly singular at this shift
            last = exc
            continue
        if not np.array_equal(lu.perm_r, lu.perm_c):
            raise RuntimeError("inertia count: SuperLU pivoted off the diagonal, so the "
                               "signs of U are not the inertia")
        return int(np.count_nonzero(lu.U.diagonal() < 0))
    raise RuntimeError(f"inertia count: K~ - sigma I is singular at sigma = {sigma:.6g}: {last}")


@dataclass(frozen=True)
class BandModes:
    """The undamped modes of K̃ with lo ≤ ω_n0 < hi.

    Attributes
    ----------
    band : tuple of float
        (lo, hi) in rad/s as asked.
    omega0 : ndarray, shape (p,)
        ω_n0 in rad/s, ascending.
    omega0_sq : ndarray, shape (p,)
        Eigenvalues of K̃ in (rad/s)².
    vectors : ndarray, shape (3N, p)
        Orthonormal eigenvectors ẽ_n0 (mass-normalised coordinates, zero on isolated DOFs).
    mode : ndarray of int, shape (p,)
        Index of each mode in the ascending list of all 3N undamped modes (the
        dense route's ``mode``).
    n_below : int
        Undamped modes below lo (isolated DOFs and zero modes included).
    inertia_count : int
        Modes in the band by the inertia counts (equal to p, checked).
    slices : list of dict
        Per slice: bounds (rad/s)², inertia count, modes found, Lanczos k, seconds.
    max_residual : float
        max ‖K̃ẽ − ω0²ẽ‖ / ‖K̃‖_∞ over the band's modes.
    zero_threshold : float
        ω0² (rad/s)² at or below which a mode is a zero mode (as the dense route).
    undamped : UndampedSpectrum
        The band as an UndampedSpectrum (for :func:`simulate.spectrum.truth.mode_truth`),
        its ``zero_modes`` the account of the whole packing's zero modes.
    guard : float
        Relative width of the guard bands.
    guard_vectors : ndarray, shape (3N, q)
        Eigenvectors of the guard modes (lo/(1+guard) ≤ ω_n0 < lo, hi ≤ ω_n0 < hi(1+guard)).
    guard_omega0 : ndarray, shape (q,)
        Their ω_n0 in rad/s.
    """

    band: tuple
    omega0: np.ndarray
    omega0_sq: np.ndarray
    vectors: np.ndarray
    mode: np.ndarray
    n_below: int
    inertia_count: int
    slices: list
    max_residual: float
    zero_threshold: float
    undamped: UndampedSpectrum
    guard: float = GUARD
    guard_vectors: np.ndarray | None = None
    guard_omega0: np.ndarray | None = None

    def summary(self) -> dict:
        """JSON-ready account of how the band's modes were found and checked."""
        return {"band_rad_s": list(self.band), "n_modes": int(self.omega0.size),
                "inertia_count": self.inertia_count, "n_modes_below_band": self.n_below,
                "count_check": "modes found == inertia count of K~ - sigma I at lo^2 and hi^2 "
                               "(sparse LDL^T, Sylvester's law)",
                "first_mode_index": int(self.mode[0]) if self.mode.size else None,
                "max_relative_residual": self.max_residual, "slices": self.slices,
                "guard_relative_width": self.guard,
                "n_guard_modes": 0 if self.guard_omega0 is None else int(self.guard_omega0.size),
                "eigensolver": "shift-invert Lanczos (scipy.sparse.linalg.eigsh) per slice"}


def _slice_modes(A: sp.sparray, a: float, b: float, counts: dict, max_per_slice: int,
                 rng: np.random.Generator, progress: bool, desc: str):
    """Eigenpairs of A in [a, b) by inertia-bisected shift-invert Lanczos slices."""
    m = A.shape[0]
    for x in (a, b):
        if x not in counts:
            counts[x] = inertia_below(A, x)
    edges = [a, b]
    while True:
        new = [edges[0]]
        split = False
        for lo_, hi_ in zip(edges[:-1], edges[1:], strict=True):
            if counts[hi_] - counts[lo_] > max_per_slice and hi_ - lo_ > 1e-12 * hi_:
                c = 0.5 * (lo_ + hi_)
                counts[c] = inertia_below(A, c)
                new.append(c)
                split = True
            new.append(hi_)
        edges = new
        if not split:
            break
    lams, vecs, slices = [np.zeros(0)], [np.zeros((m, 0))], []
    pairs = [(x, y) for x, y in zip(edges[:-1], edges[1:], strict=True) if counts[y] > counts[x]]
    for x, y in tqdm(pairs, desc=desc, unit="slice", leave=False, disable=not progress):
        c = counts[y] - counts[x]
        t0 = time.perf_counter()
        k = c + SLICE_MARGIN
        for _attempt in range(3):
            if k >= m - 1:                    # the slice is (nearly) the whole problem
                w, v = np.linalg.eigh(A.toarray())
                k = m
            else:
                w, v = spla.eigsh(A, k=k, sigma=0.5 * (x + y), which="LM",
                                  v0=rng.standard_normal(m), tol=1e-13)
            inside = (w >= x) & (w < y)
            if int(inside.sum()) == c:
                break
            k = 2 * k
        if int(inside.sum()) != c:
            raise RuntimeError(f"band modes: {int(inside.sum())} eigenvalues of K~ found in "
                               f"[{np.sqrt(x):.6g}, {np.sqrt(y):.6g}) rad/s, the inertia count "
                               f"says {c}")
        lams.append(w[inside])
        vecs.append(v[:, inside])
        slices.append({"lo_rad_s": float(np.sqrt(x)), "hi_rad_s": float(np.sqrt(y)),
                       "inertia_count": int(c), "found": int(inside.sum()), "k": int(k),
                       "seconds": time.perf_counter() - t0})
    lam = np.concatenate(lams)
    V = np.concatenate(vecs, axis=1)
    order = np.argsort(lam)
    return lam[order], V[:, order], slices


def band_modes(K: sp.sparray, masses: np.ndarray, band: tuple[float, float], *,
               B: sp.sparray | None = None, guard: float = GUARD,
               max_per_slice: int = MAX_PER_SLICE, seed: int = 0,
               progress: bool = False) -> BandModes:
    """The undamped modes with lo ≤ ω_n0 < hi and their eigenvectors (module docstring).

    Parameters
    ----------
    K : sparse, shape (3N, 3N)
        Stiffness in N/m.
    masses : ndarray, shape (N,)
        Sphere masses in kg.
    band : (float, float)
        lo < hi in rad/s, lo > 0.
    B : sparse, optional
        Damping in N/m (only to tell which DOFs are isolated, as the dense route).
    guard : float
        The guard modes, lo/(1 + guard) ≤ ω_n0 < lo and hi ≤ ω_n0 < hi(1 + guard), are
        found too: they compete for the band's roots in :func:`match_band_roots`.
    max_per_slice : int
        Largest number of modes one Lanczos run is asked for.
    seed : int
        Seed of the Lanczos start vectors.
    progress : bool
        tqdm bar over the slices.

    Returns
    -------
    BandModes

    Raises
    ------
    invert.common.errors.ParameterError
        ``--band ...`` when the band holds no undamped mode (or is not 0 < lo < hi).
    RuntimeError
        When the modes found in a slice differ from its inertia count.
    """
    check_band(band)
    lo, hi = (float(b) for b in band)
    Kt = mass_normalise(K, masses)
    Bt = None if B is None else mass_normalise(B, masses)
    iso = isolated_dofs(Kt) if Bt is None else isolated_dofs(Kt, Bt)
    active = np.flatnonzero(~iso)
    A = sp.csc_array(Kt[active][:, active])
    m = A.shape[0]
    norm = _inf_norm(Kt)
    thr = ZERO_RTOL * norm
    a0 = max(lo ** 2, thr * (1 + 1e-6))       # zero modes are not in any band
    b0 = hi ** 2
    counts = {a0: inertia_below(A, a0), b0: inertia_below(A, b0)}
    total = counts[b0] - counts[a0]
    if total <= 0:
        raise ParameterError(f"--band: no undamped mode with {lo:.6g} <= omega0 < {hi:.6g} "
                             f"rad/s ({counts[a0]} modes of the active DOFs lie below, "
                             f"{m - counts[b0]} above)")
    rng = np.random.default_rng(seed)
    lam, V, slices = _slice_modes(A, a0, b0, counts, max_per_slice, rng, progress,
                                  "band modes (slices)")
    ga = max((lo / (1.0 + guard)) ** 2, thr * (1 + 1e-6))
    gb = (hi * (1.0 + guard)) ** 2
    g_lo, g_vlo, _ = _slice_modes(A, ga, a0, counts, max_per_slice, rng, progress,
                                  "guard modes below")
    g_hi, g_vhi, _ = _slice_modes(A, b0, gb, counts, max_per_slice, rng, progress,
                                  "guard modes above")
    res = np.linalg.norm(A @ V - V * lam[None, :], axis=0) / max(norm, np.finfo(float).tiny)

    def expand(v):
        full = np.zeros((Kt.shape[0], v.shape[1]))
        full[active] = v
        return full

    full = expand(V)
    n_below = int(iso.sum()) + counts[a0]
    mode = n_below + np.arange(lam.size)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        zm = zero_subspace(K, masses, B=B, seed=seed).zero_modes
    und = UndampedSpectrum(omega0=np.sqrt(lam), omega0_sq=lam, vectors=full,
                           zero=np.zeros(lam.size, dtype=bool), omega_ref=float(np.sqrt(norm)),
                           zero_modes=zm)
    return BandModes(band=(lo, hi), omega0=np.sqrt(lam), omega0_sq=lam, vectors=full,
                     mode=mode, n_below=n_below, inertia_count=int(total), slices=slices,
                     max_residual=float(res.max(initial=0.0)), zero_threshold=float(thr),
                     undamped=und, guard=float(guard),
                     guard_vectors=expand(np.concatenate([g_vlo, g_vhi], axis=1)),
                     guard_omega0=np.sqrt(np.maximum(np.concatenate([g_lo, g_hi]), 0.0)))


def match_band_roots(modes: BandModes, roots: BandSpectrum) -> RootMatch:
    """Assign each damped root of the band to one of the band's modes, or to none (−1).

    The dense route's map (:func:`simulate.spectrum.truth.match_roots`) restricted
    to the band: squared overlaps o_nr = |ẽ_n0ᵀ x_r|² / ‖x_r‖² with the band's
    modes and the guard modes around it (:func:`band_modes`); each mode takes two
    roots, and an underdamped root of the band stands for its pair (its mirror
    −ω*, outside the band, has the same overlaps and is added), so a mode takes one
    underdamped root or up to two overdamped ones. The weight outside band and
    guard modes, 1 − Σ_n o_nr, competes as a choice "elsewhere" open to any number
    of roots. Hungarian assignment (``scipy.optimize.linear_sum_assignment``) up to
    :data:`simulate.spectrum.truth.HUNGARIAN_MAX` rows, else the same maximum-overlap
    assignment on the sparse graph of the overlaps that matter
    (:func:`simulate.spectrum.truth.sparse_assignment`, "elsewhere" a private dummy slot
    of each row, so a full matching always exists and no greedy fall-back is needed).
    ``method`` says which ran (``hungarian`` or ``sparse``; truth.json
    ``xi[].matching.method``).

    Parameters
    ----------
    modes : BandModes
    roots : BandSpectrum
        With vectors (``band_roots(..., vectors=True)``).

    Returns
    -------
    RootMatch
        ``mode`` holds the dense route's mode indices (−1: a guard mode or
        elsewhere, i.e. a mode outside the band); ``n_inconsistent`` counts band
        modes whose roots are neither one underdamped pair nor overdamped roots.
    """
    if roots.vectors is None:
        raise ValueError("match_band_roots needs the roots' vectors (band_roots(vectors=True))")
    X = roots.vectors
    r = X.shape[1]
    W = np.concatenate([modes.vectors, modes.guard_vectors], axis=1)
    p_band, p = modes.vectors.shape[1], W.shape[1]
    mode = np.full(r, -1, dtype=int)
    overlap = np.zeros(r)
    if r == 0:
        return RootMatch(mode=mode, overlap=overlap, n_inconsistent=0, method="hungarian")
    ov = np.abs(W.T @ X) ** 2
    ov /= np.maximum(np.sum(np.abs(X) ** 2, axis=0), np.finfo(float).tiny)[None, :]
    outside = np.clip(1.0 - ov.sum(axis=0), 0.0, 1.0)
    ud = np.flatnonzero(roots.cls == UNDERDAMPED)
    src = np.concatenate([np.arange(r), ud])              # rows: roots, then mirrors
    R = src.size
    got = np.full(R, -1, dtype=int)                         # mode position per row
    if R <= HUNGARIAN_MAX:
        method = "hungarian"
        score = np.concatenate([np.repeat(ov[:, src], 2, axis=0).T,
                                np.repeat(outside[src][:, None], R, axis=1)], axis=1)
        rows, cols = linear_sum_assignment(score, maximize=True)
        got[rows[cols < 2 * p]] = cols[cols < 2 * p] // 2
    else:                       # "elsewhere" as one dummy slot per row: always a full matching
        method = "sparse"
        assigned, rows = sparse_assignment(ov[:, src], rest=outside[src])
        got[rows] = assigned
    first = got[:r]
    inb = (first >= 0) & (first < p_band)
    mode[inb] = modes.mode[first[inb]]
    overlap[first >= 0] = ov[first[first >= 0], np.flatnonzero(first >= 0)]
    bad = 0
    for n_ in np.unique(got[(got >= 0) & (got < p_band)]):
        taken = src[got == n_]
        cls = roots.cls[taken]
        pair = taken.size == 2 and taken[0] == taken[1] and cls[0] == UNDERDAMPED
        if not (pair or np.all(cls == OVERDAMPED)):
            bad += 1
    return RootMatch(mode=mode, overlap=overlap, n_inconsistent=bad, method=method)


def band_counts(modes: BandModes, roots: BandSpectrum, match: RootMatch) -> dict:
    """How the band's modes and the band's roots correspond at one ξ.

    Parameters
    ----------
    modes : BandModes
    roots : BandSpectrum
    match : RootMatch
        From :func:`match_band_roots`.

    Returns
    -------
    dict
        ``n_modes``, ``n_roots``; ``modes_without_root`` (band modes none of whose
        roots is in the band: they left it, e.g. overdamped pairs at high ξ) and
        their indices (first 20); ``overdamped_modes_one_root`` (one root of the
        overdamped pair in the band, the other outside); ``roots_from_outside``
        (roots in the band whose mode lies outside it, mode −1).
    """
    got = match.mode[match.mode >= 0]
    per = {int(m): int(np.sum(got == m)) for m in modes.mode}
    none = [m for m, c in per.items() if c == 0]
    one_od = [m for m, c in per.items() if c == 1 and np.all(
        roots.cls[match.mode == m] == OVERDAMPED)]
    return {"n_modes": int(modes.mode.size), "n_roots": int(roots.omega.size),
            "modes_without_root": len(none), "modes_without_root_first": none[:20],
            "overdamped_modes_one_root": len(one_od),
            "roots_from_outside": int(np.sum(match.mode < 0))}


def band_warning(xi: float, counts: dict) -> str | None:
    """One line when roots left or entered the band at ξ (None when they did not).

    Parameters
    ----------
    xi : float
        ξ in s.
    counts : dict
        From :func:`band_counts`.

    Returns
    -------
    str or None
    """
    parts = []
    if counts["modes_without_root"]:
        parts.append(f"{counts['modes_without_root']} of the band's {counts['n_modes']} modes "
                     "have no damped root in the band (their roots left it)")
    if counts["overdamped_modes_one_root"]:
        parts.append(f"{counts['overdamped_modes_one_root']} overdamped modes have one of "
                     "their two roots outside the band")
    if counts["roots_from_outside"]:
        parts.append(f"{counts['roots_from_outside']} roots in the band belong to modes "
                     "outside it")
    if not parts:
        return None
    return (f"band validation, xi {xi:.6g} s: " + "; ".join(parts)
            + " (counted in truth.json, band_levels; the DOS and omega0 comparisons see "
              "only the band's roots)")


def window_depth(modes: BandModes, Bt: sp.sparray, xi: float,
                 im_floor: float | None = None) -> float:
    """How far below the real axis the band's Arnoldi windows look, −Im ω in rad/s.

    Twice the first-order depth ξ B̃_nn / 2 of the band's and guard modes' underdamped
    roots (which also bounds the overdamped roots of the single-mode equation, depth
    ≤ ξ B̃_nn), never below the band's own radius hi: min(hi, ξ max B̃_nn); or the
    user's floor.

    Parameters
    ----------
    modes : BandModes
    Bt : sparse, shape (3N, 3N)
        Mass-normalised damping B̃ in (rad/s)².
    xi : float
        ξ in s.
    im_floor : float, optional
        The user's floor (``--im-floor``) in rad/s (< 0): the depth is −im_floor.

    Returns
    -------
    float
        The depth in rad/s (≥ 0; the windows cover Im ω ≥ −depth).
    """
    if im_floor is not None:
        return -float(im_floor)
    W = np.concatenate([modes.vectors, modes.guard_vectors], axis=1)
    bnn_max = float(np.max(np.einsum("ij,ij->j", W, Bt @ W), initial=0.0))
    return min(float(modes.band[1]), float(xi) * bnn_max)


def write_band_spectrum(out: Path, K: sp.sparray, B: sp.sparray, masses: np.ndarray,
                        xis: np.ndarray, band: tuple[float, float], *, unit: str,
                        quantity: str, n_windows: int, window_roots: int,
                        damping_ratio: float | None, executor, seed: int, meta: dict,
                        progress: bool,
                        im_floor: float | None = None,
                        lu_ordering: str = "auto") -> tuple[dict, BandModes]:
    """The band's truth and roots, written as the dense route's files (module docstring).

    Parameters
    ----------
    out : pathlib.Path
        Existing folder.
    K, B : sparse, shape (3N, 3N)
        N/m.
    masses : ndarray, shape (N,)
        kg.
    xis : ndarray
        ξ in s.
    band : (float, float)
        lo, hi in rad/s.
    unit, quantity : str
        Of the measured CSVs.
    n_windows, window_roots : int
        First-round Arnoldi windows and roots per window.
    damping_ratio : float or None
        c with B ≤ c K (:func:`simulate.spectrum.large.damping_ratio`).
    executor : Executor
        Runs the windows.
    seed : int
        Seed of the Lanczos and Arnoldi start vectors.
    meta : dict
        Extra entries of truth.json.
    progress : bool
        tqdm bars.
    im_floor : float, optional
        rad/s (< 0): the user's floor (``--im-floor``), the windows cover only
        Im ω ≥ it at every ξ; default ``-min(hi, ξ max B̃_nn)`` (below).
    lu_ordering : {"auto", "nd", "mmd"}
        Fill-reducing ordering of the windows' sparse LU
        (:func:`simulate.spectrum.damped_windows.band_roots`); the one that ran is
        recorded per ξ (``xi[].band.lu_ordering``, as ``simulate spectrum --method arnoldi``).

    Returns
    -------
    doc : dict
        The content of truth.json (``method`` ``arnoldi``, ``band``, ``band_levels``,
        ``warnings``).
    modes : BandModes
    """
    modes = band_modes(K, masses, band, B=B, seed=seed, progress=progress)
    Bt = mass_normalise(B, masses)
    truth = mode_truth(modes.undamped, Bt)
    table = truth.table.copy()
    table["mode"] = modes.mode[table["mode"].to_numpy()]
    truth = replace(truth, table=table)
    spectra, matches, levels, warns = [], [], [], []
    for xi in xis:
        depth = window_depth(modes, Bt, float(xi), im_floor)
        bs = band_roots(K, B, masses, float(xi), band, n_windows=n_windows, k=window_roots,
                        damping_ratio=damping_ratio, executor=executor, seed=seed,
                        im_floor=-depth if depth > 0 else None, ordering=lu_ordering,
                        progress=progress, vectors=True)
        match = match_band_roots(modes, bs)
        counts = band_counts(modes, bs, match)
        summary = bs.summary()
        spectra.append(DampedSpectrum(xi=float(xi), omega=bs.omega, cls=bs.cls, vectors=None,
                                      zero_atol=0.0, n_deflated=0))
        matches.append(match)
        levels.append({"xi": float(xi), **counts, "im_floor_rad_s": -depth,
                       "im_floor_rule": "-min(hi, xi max B~_nn) over the band's and guard "
                                        "modes (twice the first-order depth)"
                                        if im_floor is None else "user (--im-floor)",
                       "lu_ordering": summary["lu_ordering"], "windows": summary})
        w = band_warning(float(xi), counts)
        if w:
            warns.append(w)
        if not bs.covered:
            warns.append(f"band validation, xi {xi:.6g} s: the Arnoldi windows did not cover "
                         "the whole band region after the last refinement round; roots may "
                         "be missing")
    meta = {**meta, "method": "arnoldi",
            "band": {**modes.summary(), "truth_route": "band: undamped modes by inertia-"
                     "checked shift-invert Lanczos slices, damped roots by shift-invert "
                     "Arnoldi windows with eigenvectors"},
            "band_levels": levels,
            "warnings": list(meta.get("warnings", [])) + warns}
    doc = write_spectrum_files(out, spectra=spectra, matches=matches, truth=truth,
                               undamped=modes.undamped, meta=meta, unit=unit,
                               quantity=quantity)
    for e, lev in zip(doc["xi"], levels, strict=True):
        e["band"] = {k: v for k, v in lev.items() if k != "windows"}
    write_text(out / "truth.json", json.dumps(doc, indent=1, default=_json_default) + "\n")
    return doc, modes


__all__ = ["GUARD", "MAX_PER_SLICE", "BandModes", "band_counts", "band_modes", "band_warning",
           "inertia_below", "match_band_roots", "window_depth", "write_band_spectrum"]
