"""Per-mode truth the inversion should recover (Eqs. 6, 7, 9, 15), and root ↔ mode matching.

For every undamped mode n (ω_n0, ẽ_n0 of K̃, unit norm):

* B̃_nn = ẽ_n0ᵀ B̃ ẽ_n0 and ΔB̃_nn = ẽ_n0ᵀ (B̃ − K̃) ẽ_n0 = B̃_nn − ω_n0² (Eq. 15),
  in (rad/s)²;
* ξ_nc if B were K: 2/ω_n0 (Eq. 9);
* ξ_nc to first order in ΔB (modal approximation): the single-mode equation
  λ² + ξ B̃_nn λ + ω_n0² = 0 coalesces at ξ = 2 ω_n0 / B̃_nn (exact for
  classical damping, where ẽ_n0 is also an eigenvector of B̃);
* the actual ξ_nc (Eq. 7), where the damped pair of mode n coalesces on the
  negative imaginary axis, followed from ξ = 0 by continuation in ξ
  (:func:`simulate.spectrum.trajectories.follow_mode`, which also gives λ_n of Eq. 7).
  It costs many sparse LUs per mode, so it is done only for the modes asked
  for; the others carry the first-order value, and the column
  ``xi_nc_method`` says which is which. (A cheaper fixed point on the real
  symmetric T(s, ξ) = K̃ + s²I − ξsB̃ finds genuine coalescence points but,
  with Eq. 22 damping, attributes many of them to the wrong mode, so it is
  not offered.)

Matching damped roots to undamped modes at one ξ: squared overlaps
|ẽ_n0ᵀ ẽ_r|² of each root's (unit) displacement vector with every undamped
mode; each nonzero mode takes two roots (a ± pair, or two overdamped roots),
assigned by ``scipy.optimize.linear_sum_assignment`` on the overlaps; for
more than ``HUNGARIAN_MAX`` roots the same maximum-overlap assignment on the sparse
graph of the overlaps that matter (``scipy.sparse.csgraph.min_weight_full_bipartite_matching``
on every overlap ≥ ``SPARSE_OVERLAP`` and each root's ``SPARSE_TOP`` largest), and a
greedy assignment in decreasing overlap only if that graph has no full matching.
"""

from __future__ import annotations

import json
import os
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import scipy.sparse as sp
from scipy.optimize import linear_sum_assignment
from scipy.sparse.csgraph import min_weight_full_bipartite_matching
from tqdm.auto import tqdm

from invert.common.files import write_text
from invert.io import write_modes_csv
from invert.modes import OVERDAMPED, UNDERDAMPED, ZERO
from simulate.spectrum.solvers import DampedSpectrum, UndampedSpectrum
from simulate.spectrum.trajectories import follow_mode

#: Largest number of roots matched by the Hungarian algorithm on the dense overlaps (else
#: on the sparse graph of :data:`SPARSE_OVERLAP` and :data:`SPARSE_TOP`, else greedy).
HUNGARIAN_MAX = 4000
#: Overlaps kept in the sparse assignment: all at least this large ...
SPARSE_OVERLAP = 1e-5
#: ... and each root's this many largest. (A 700-sphere network, 4200 roots, Eq. 22 damping
#: at ξ = 0.3/median ω0: the dense Hungarian's total overlap to 1e-12 in 5 s, where the
#: greedy assignment lost 1 % of it; 6 and 1e-3 lost 7e-5.)
SPARSE_TOP = 50


def sparse_assignment(ov: np.ndarray, rest: np.ndarray | None = None
                      ) -> tuple[np.ndarray, np.ndarray] | None:
    """Maximum-overlap assignment of roots to modes (two roots per mode) on a sparse graph.

    Parameters
    ----------
    ov : ndarray, shape (p, r)
        Squared overlaps (dimensionless, in [0, 1]) of p modes with r roots.
    rest : ndarray, shape (r,), optional
        Score of a choice "elsewhere" open to every root and to any number of them (the
        band map's weight outside the modes considered, in [0, 1]). It enters as one
        private dummy mode slot per root, joined to that root alone: with shared,
        unlimited capacity and a score depending only on the root, this has the same
        optimum as the dense problem's r columns "elsewhere" open to every root, without
        its r² edges. Every root then has an edge of its own, so a full matching always
        exists and None is never returned.

    Returns
    -------
    (modes, roots) : tuple of ndarray of int, or None
        Mode index and root index of each assigned pair (mode −1: "elsewhere", only with
        ``rest``), with every root (or every mode slot, if fewer) assigned and Σ overlaps
        (+ Σ ``rest`` of the roots sent elsewhere) maximal over the graph of the
        overlaps ≥ :data:`SPARSE_OVERLAP` and each root's :data:`SPARSE_TOP` largest;
        None if that graph has no full matching.
    """
    p, r = ov.shape
    top = min(SPARSE_TOP, p)
    best = np.argpartition(ov, p - top, axis=0)[p - top:]          # (top, r) mode indices
    keep = ov >= SPARSE_OVERLAP
    keep[best, np.arange(r)[None, :]] = True
    m_, c_ = np.nonzero(keep)
    tiny = np.finfo(float).tiny
    w = np.maximum(ov[m_, c_], tiny)                              # a kept edge is never 0
    rows_e, cols_e, w_e = [2 * m_, 2 * m_ + 1], [c_, c_], [w, w]
    if rest is not None:                                          # slot 2p + j: root j only
        rest = np.asarray(rest, dtype=float)
        if rest.shape != (r,):
            raise ValueError(f"rest has shape {rest.shape}, expected ({r},)")
        rows_e.append(2 * p + np.arange(r))
        cols_e.append(np.arange(r))
        w_e.append(np.maximum(rest, tiny))
    graph = sp.csr_array((np.concatenate(w_e), (np.concatenate(rows_e),
                                                np.concatenate(cols_e))),
                         shape=(2 * p + (0 if rest is None else r), r))
    try:
        rows, cols = min_weight_full_bipartite_matching(graph, maximize=True)
    except ValueError:                                           # no full matching
        return None
    return np.where(rows < 2 * p, rows // 2, -1), cols


def modal_damping(undamped: UndampedSpectrum, Bt: sp.sparray) -> np.ndarray:
    """B̃_nn = ẽ_n0ᵀ B̃ ẽ_n0 / ẽ_n0ᵀ ẽ_n0 for every undamped mode.

    Parameters
    ----------
    undamped : UndampedSpectrum
        With vectors.
    Bt : sparse, shape (3N, 3N)
        Mass-normalised damping matrix B̃ in (rad/s)².

    Returns
    -------
    ndarray, shape (3N,)
        B̃_nn in (rad/s)².
    """
    v = undamped.vectors
    if v is None:
        raise ValueError("modal_damping needs the undamped eigenvectors (vectors=True)")
    return np.einsum("ij,ij->j", v, Bt @ v) / np.einsum("ij,ij->j", v, v)


@dataclass(frozen=True)
class ModeTruth:
    """Truth per undamped mode (module docstring), as a table.

    Attributes
    ----------
    table : pandas.DataFrame
        One row per nonzero undamped mode: ``mode`` (index in the ascending
        list of all 3N undamped modes), ``omega0`` (rad/s), ``B_nn``, ``dB_nn``
        ((rad/s)²), ``xi_nc_prop`` (2/ω0, s), ``xi_nc_first_order`` (2ω0/B̃_nn, s),
        ``xi_nc`` (s, the actual value where computed, else the first-order
        one), ``lambda_nc`` (λ_n of Eq. 7 in rad/s, NaN where not computed),
        ``xi_nc_method`` (``continuation`` or ``first-order``).
    """

    table: pd.DataFrame


def mode_truth(undamped: UndampedSpectrum, Bt: sp.sparray, *,
               continuation: np.ndarray | None = None, K: sp.sparray | None = None,
               B: sp.sparray | None = None, masses: np.ndarray | None = None,
               progress: bool = False) -> ModeTruth:
    """ω0, ΔB̃_nn and ξ_nc of every nonzero undamped mode.

    Parameters
    ----------
    undamped : UndampedSpectrum
        With vectors.
    Bt : sparse, shape (3N, 3N)
        Mass-normalised B̃ in (rad/s)².
    continuation : array of int, optional
        Modes (indices in the ascending undamped list) whose actual ξ_nc is
        found by continuation; needs ``K``, ``B`` (N/m) and ``masses`` (kg).
    K, B : sparse, optional
        Stiffness and damping in N/m, for the continuation.
    masses : ndarray, optional
        Sphere masses in kg, for the continuation.
    progress : bool
        tqdm progress bar over the continued modes.

    Returns
    -------
    ModeTruth
    """
    nz = undamped.nonzero
    w0 = undamped.omega0[nz]
    bnn = modal_damping(undamped, Bt)[nz]
    xi_fo = np.where(bnn > 0, 2.0 * w0 / np.where(bnn > 0, bnn, 1.0), np.inf)
    xi_col, s_col = xi_fo.copy(), np.full(nz.size, np.nan)
    meth = np.full(nz.size, "first-order", dtype=object)
    todo = np.asarray([] if continuation is None else continuation, dtype=int).ravel()
    if todo.size:
        if K is None or B is None or masses is None:
            raise ValueError("the continuation of xi_nc needs K, B and masses")
        pos = {int(m): k for k, m in enumerate(nz)}
        missing = [int(m) for m in todo if int(m) not in pos]
        if missing:
            raise ValueError(f"xi_nc continuation: modes {missing[:5]} are near-zero or not "
                             f"in 0..{undamped.omega0.size - 1}")

        inv_sqrt_m = 1.0 / np.sqrt(np.repeat(np.asarray(masses, dtype=float), 3))
        for mode in tqdm(todo, desc="xi_nc by continuation", leave=False, unit="mode",
                         disable=not progress):
            k = pos[int(mode)]
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", sp.SparseEfficiencyWarning)
                tr = follow_mode(K, B, masses, float(w0[k]),
                                 inv_sqrt_m * undamped.vectors[:, mode], mode=int(mode))
            if tr.critical:
                xi_col[k], s_col[k], meth[k] = tr.xi_nc, tr.lambda_n, "continuation"
    table = pd.DataFrame({
        "mode": nz, "omega0": w0, "B_nn": bnn, "dB_nn": bnn - undamped.omega0_sq[nz],
        "xi_nc_prop": 2.0 / w0, "xi_nc_first_order": xi_fo, "xi_nc": xi_col,
        "lambda_nc": s_col, "xi_nc_method": meth,
    })
    return ModeTruth(table=table)


@dataclass(frozen=True)
class RootMatch:
    """Which undamped mode each damped root belongs to, at one ξ.

    Attributes
    ----------
    mode : ndarray of int, shape (6N,)
        Index (in the ascending list of undamped modes) of the mode of each
        root; −1 for zero roots and unmatched ones.
    overlap : ndarray of float, shape (6N,)
        |ẽ_n0ᵀ ẽ_r|² with the assigned mode (0 where unmatched).
    n_inconsistent : int
        Modes whose two roots are neither a ± pair (ω₂ = −ω₁*) nor two
        overdamped roots.
    method : str
        ``hungarian`` (dense), ``sparse`` (the same on the sparse graph of the
        overlaps that matter) or ``greedy``.
    """

    mode: np.ndarray
    overlap: np.ndarray
    n_inconsistent: int
    method: str


def match_roots(undamped: UndampedSpectrum, damped: DampedSpectrum, *,
                pair_rtol: float = 1e-8) -> RootMatch:
    """Assign every nonzero damped root to an undamped mode by eigenvector overlap.

    Parameters
    ----------
    undamped : UndampedSpectrum
        With vectors.
    damped : DampedSpectrum
        With vectors.
    pair_rtol : float
        Tolerance of the ± pair check (relative to |ω|).

    Returns
    -------
    RootMatch
    """
    if undamped.vectors is None or damped.vectors is None:
        raise ValueError("match_roots needs undamped and damped eigenvectors (vectors=True)")
    nz = undamped.nonzero
    roots = np.flatnonzero(damped.cls != ZERO)
    X = damped.vectors[:, roots]
    ov = np.abs(undamped.vectors[:, nz].T @ X) ** 2          # (p, r)
    ov /= np.maximum(np.sum(np.abs(X) ** 2, axis=0), np.finfo(float).tiny)[None, :]
    p, r = ov.shape
    mode = np.full(damped.omega.size, -1, dtype=int)
    overlap = np.zeros(damped.omega.size)
    if 2 * p <= HUNGARIAN_MAX and r <= HUNGARIAN_MAX:
        method = "hungarian"
        rows, cols = linear_sum_assignment(np.repeat(ov, 2, axis=0), maximize=True)
        assigned_mode = rows // 2
    elif (found := sparse_assignment(ov)) is not None:
        method = "sparse"
        assigned_mode, cols = found
    else:
        method = "greedy"
        order = np.argsort(ov, axis=None)[::-1]
        cap = np.full(p, 2)
        taken = np.zeros(r, dtype=bool)
        rows_l, cols_l = [], []
        for flat in order:
            m_, c_ = divmod(int(flat), r)
            if taken[c_] or cap[m_] == 0:
                continue
            taken[c_] = True
            cap[m_] -= 1
            rows_l.append(m_)
            cols_l.append(c_)
            if taken.all() or not cap.any():
                break
        assigned_mode, cols = np.array(rows_l, dtype=int), np.array(cols_l, dtype=int)
    mode[roots[cols]] = nz[assigned_mode]
    overlap[roots[cols]] = ov[assigned_mode, cols]
    bad = 0
    for m_ in np.unique(mode[mode >= 0]):
        idx = np.flatnonzero(mode == m_)
        if idx.size != 2:
            bad += 1
            continue
        w1, w2 = damped.omega[idx]
        c1, c2 = damped.cls[idx]
        pair = abs(w2 + np.conj(w1)) <= pair_rtol * max(abs(w1), abs(w2))
        both_od = c1 == OVERDAMPED and c2 == OVERDAMPED
        if not (pair and c1 == UNDERDAMPED and c2 == UNDERDAMPED) and not both_od:
            bad += 1
    return RootMatch(mode=mode, overlap=overlap, n_inconsistent=bad, method=method)


# ----- files ---------------------------------------------------------------------------

TRUTH_SCHEMA = "granular-dos/spectrum-truth/1"


def roots_table(spec: DampedSpectrum, match: RootMatch | None,
                listed: np.ndarray) -> pd.DataFrame:
    """All 6N roots of one ξ with class, branch, matched mode and row in the measured CSV.

    Parameters
    ----------
    spec : DampedSpectrum
    match : RootMatch or None
    listed : ndarray of int
        Root indices written to the measured CSV, in file order.

    Returns
    -------
    pandas.DataFrame
        ``root``, ``re``, ``im`` (rad/s), ``class``, ``branch`` (``+``/``-`` for
        overdamped roots by Eq. 24, else empty), ``mode`` (−1: none),
        ``overlap``, ``row`` (1-based data row in the measured CSV, 0: not listed).
    """
    row = np.zeros(spec.omega.size, dtype=int)
    row[listed] = np.arange(1, listed.size + 1)
    od = spec.cls == OVERDAMPED
    branch = np.full(spec.omega.size, "", dtype=object)
    if spec.xi > 0:
        branch[od] = np.where(np.abs(spec.omega[od]) * spec.xi < 2.0, "+", "-")
    return pd.DataFrame({
        "root": np.arange(spec.omega.size), "re": spec.omega.real, "im": spec.omega.imag,
        "class": spec.cls, "branch": branch,
        "mode": match.mode if match is not None else np.full(spec.omega.size, -1),
        "overlap": match.overlap if match is not None else np.full(spec.omega.size, np.nan),
        "row": row,
    })


def write_spectrum_files(out: str | os.PathLike, *, spectra: list[DampedSpectrum],
                         matches: list[RootMatch | None], truth: ModeTruth,
                         undamped: UndampedSpectrum, meta: dict, all_roots: bool = False,
                         unit: str = "rad/s", quantity: str = "omega") -> dict:
    """Write the measured-frequencies CSVs, the roots tables, truth.csv and truth.json.

    Parameters
    ----------
    out : path-like
        Existing output folder.
    spectra : list of DampedSpectrum
        One per ξ.
    matches : list of RootMatch or None
        Root ↔ mode matching per ξ (None: not computed).
    truth : ModeTruth
        Per-mode truth.
    undamped : UndampedSpectrum
        For the zero-mode account.
    meta : dict
        Extra entries for truth.json (packing, matrices, software, ...).
    all_roots : bool
        Write all 6N roots to the measured CSVs (default: what an experiment
        lists, :meth:`DampedSpectrum.measured`).
    unit, quantity : str
        Unit of the measured CSVs (``rad/s``/``omega`` or e.g. ``kHz``/``f``).

    Returns
    -------
    dict
        The content of truth.json.
    """
    out = Path(out)
    entries = []
    for k, (spec, match) in enumerate(zip(spectra, matches, strict=True)):
        name = f"xi{k}"
        listed = spec.measured(all_roots=all_roots)
        fname, rname = f"frequencies_{name}.csv", f"roots_{name}.csv"
        write_modes_csv(out / fname, spec.omega[listed], unit=unit, quantity=quantity,
                        dataset=name, mode_id=np.array([f"r{r}" for r in listed], dtype=object),
                        header={"xi_s": repr(spec.xi),
                                # for reading; xi_s is the exact value
                                "two_pi_xi_ms": f"{2 * np.pi * spec.xi * 1e3:.12g}",
                                "source": "granular-dos simulate spectrum"})
        write_text(out / rname,
                          roots_table(spec, match, listed).to_csv(index=False,
                                                                  lineterminator="\n"))
        counts = spec.counts()
        entry = {"index": k, "dataset": name, "xi": spec.xi, "unit": "s",
                 "two_pi_xi_ms": 2 * np.pi * spec.xi * 1e3, "file": fname, "roots_file": rname,
                 "counts": counts, "n_listed": int(listed.size),
                 "n_zero_left_out": 0 if all_roots else counts[ZERO],
                 "n_deflated_exact_zeros": spec.n_deflated}
        if match is not None:
            ok = match.mode >= 0
            entry["matching"] = {"method": match.method, "n_inconsistent": match.n_inconsistent,
                                 "median_overlap": float(np.median(match.overlap[ok]))
                                 if ok.any() else None,
                                 "criterion": "squared overlap |e_n0^T e_r|^2 of unit "
                                              "mass-weighted displacement vectors"}
        entries.append(entry)
    write_text(out / "truth.csv", truth.table.to_csv(index=False, lineterminator="\n"))
    doc = {"schema": TRUTH_SCHEMA, "conventions": {"time": "exp(-iwt)", "omega": "rad/s",
                                                   "xi": "s", "dB_nn": "(rad/s)^2"},
           "truth_csv": "truth.csv", "n_modes": int(len(truth.table)),
           "zero_modes": undamped.zero_modes.to_dict(),
           "xi_nc_methods": {str(k): int(v) for k, v in
                             truth.table["xi_nc_method"].value_counts().items()},
           "all_roots": bool(all_roots), "xi": entries, **meta}
    write_text(out / "truth.json", json.dumps(doc, indent=1, default=_json_default) + "\n")
    return doc


def _json_default(obj):
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.floating):
        return float(obj)
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    raise TypeError(f"not JSON serialisable: {type(obj)}")
