"""Signs and pairs: growing modes refused (with the convention that would fit), and the
mirrored partners ω⁻ = −(ω⁺)* of listed modes recognised (Sec. II A of Johnson, Hu & Makse,
PRE 91, 062208 (2015)); docs/csv_contract.md states the tolerances.
"""

from __future__ import annotations

import numpy as np

from invert.io.cells import _cplx, _first
from invert.io.forms import _apply_convention
from invert.io.headers import CONVENTIONS, _Context
from invert.modes import AXIS_RTOL

#: A mode is "growing" (wrong sign) when Im ω > max(IM_RTOL·max|ω|, IM_NSIGMA·σ(Im ω)).
IM_RTOL = 1e-9
IM_NSIGMA = 3.0
#: Relative tolerance of mirror recognition (−ω* against a listed entry), and its floor
#: relative to the largest |ω| of the input.
MIRROR_RTOL = 1e-9
MIRROR_ATOL_REL = 1e-12

def _scale(omega: np.ndarray) -> float:
    """max(|Re ω|, |Im ω|) over the input: ≈ max |ω| without overflow."""
    if omega.size == 0:
        return 0.0
    re_w, im_w = omega.real, omega.imag
    return float(max(re_w.max(), -re_w.min(), im_w.max(), -im_w.min()))


def _sign_tolerance(omega: np.ndarray, s_im: np.ndarray) -> np.ndarray:
    scale = _scale(omega)
    return np.fmax(IM_RTOL * scale, IM_NSIGMA * s_im)  # fmax: NaN σ (none given) ignored


def _check_sign(omega: np.ndarray, s_im: np.ndarray, z: np.ndarray, s_zre: np.ndarray,
                s_zim: np.ndarray, conv: str, c: float, column: object,
                ctx: _Context) -> None:
    """Reject growing modes (Im ω > tolerance) and name the convention that would fit."""
    bad = omega.imag > IM_RTOL * _scale(omega)
    if not bad.any():
        return
    bad &= ~(omega.imag <= IM_NSIGMA * s_im)  # within 3σ of 0 is no sign error
    if not bad.any():
        return
    i = _first(bad)
    nbad = int(np.count_nonzero(bad))
    fits = []
    if conv in CONVENTIONS:
        for other in CONVENTIONS:
            if other == conv:
                continue
            w2, _, s2 = _apply_convention(z, s_zre, s_zim, other, c)
            if not (w2.imag > _sign_tolerance(w2, s2)).any():
                fits.append(other)
    if conv == "laplace":
        head = (f"Re s = {float(z[i].real)!r} > 0 is a growing pole under 'laplace' (e^(st)); "
                f"{nbad} of {omega.size} rows grow")
    else:
        head = (f"positive imaginary part {float(z[i].imag)!r} under {conv!r} is a growing mode; "
                f"{nbad} of {omega.size} rows grow")
    if fits:
        hint = (f": the data look like {fits[0]}; pass convention={fits[0]!r} "
                f"(or write '# convention: {fits[0]}')")
    else:
        hint = ": no convention makes every mode decay; check the signs"
    raise ctx.err(head + hint, row=i + 1, column=column)


# ---------------------------------------------------------------------------------------
# Mirrored partners
# ---------------------------------------------------------------------------------------

def _match_mirrors(omega: np.ndarray, codes: np.ndarray | None, rtol: float) -> np.ndarray:
    """partner[q] = p where Re ω_q < 0 and −ω_q* matches ω_p (Re ω_p > 0), same code.

    Entries on the imaginary axis (|Re ω| ≤ ``modes.AXIS_RTOL``·|ω|) are never paired.

    Sort and binary search, O(n log n): the targets (Re ω > 0) are sorted by
    (code, Re ω); each query −ω_q* takes the window of targets whose Re lies within
    its tolerance, and the window's candidates are compared in the complex plane.
    One-to-one by rounds: each target takes its closest query, the others try again
    with that target gone (degenerate modes pair off in turn). ``codes`` None means
    one dataset.
    """
    n = omega.size
    partner = np.full(n, -1, dtype=np.intp)
    re_w = omega.real
    # Roots on the imaginary axis (overdamped, within the classification's tolerance) are
    # their own mirrors: two nearly coincident overdamped roots are two modes, not a pair.
    qmask = re_w < 0
    if not qmask.any():          # no 3rd-quadrant entries (the usual case): nothing to pair
        return partner
    off_axis = np.abs(re_w) > AXIS_RTOL * np.abs(omega)
    qmask &= off_axis
    if not qmask.any():
        return partner
    pmask = (re_w > 0) & off_axis
    if not pmask.any():
        return partner
    q_idx, p_idx = np.flatnonzero(qmask), np.flatnonzero(pmask)
    absmax = _scale(omega)
    m = _cplx(-re_w[q_idx], omega.imag[q_idx])  # the mirrors −ω*, Re > 0
    if codes is None or not codes.any():
        p_sorted = p_idx[np.argsort(re_w[p_idx])]
        qo = np.argsort(m.real)  # sorted queries: cache-friendly binary search
        q_idx, m = q_idx[qo], m[qo]
        tol = np.maximum(rtol * np.maximum(m.real, np.abs(m.imag)), MIRROR_ATOL_REL * absmax)
        w_sorted = omega[p_sorted]
        re_sorted = w_sorted.real
        lo = np.searchsorted(re_sorted, m.real - tol, "left")
        hi = np.searchsorted(re_sorted, m.real + tol, "right")
    else:
        # Exact composite keys: code·(N+1) + rank of Re among the targets.
        o = np.argsort(re_w[p_idx], kind="stable")
        o = o[np.argsort(codes[p_idx][o], kind="stable")]
        p_sorted = p_idx[o]
        w_sorted = omega[p_sorted]
        re_sorted = np.sort(re_w[p_idx])
        big = np.int64(p_idx.size + 1)
        p_key = codes[p_sorted].astype(np.int64) * big + np.searchsorted(
            re_sorted, w_sorted.real, "left")
        qo = np.argsort(m.real, kind="stable")
        qo = qo[np.argsort(codes[q_idx][qo], kind="stable")]
        q_idx, m = q_idx[qo], m[qo]
        tol = np.maximum(rtol * np.maximum(m.real, np.abs(m.imag)), MIRROR_ATOL_REL * absmax)
        q_code = codes[q_idx].astype(np.int64) * big
        lo = np.searchsorted(
            p_key, q_code + np.searchsorted(re_sorted, m.real - tol, "left"), "left")
        hi = np.searchsorted(
            p_key, q_code + np.searchsorted(re_sorted, m.real + tol, "right"), "left")
    width = hi - lo
    taken = np.zeros(p_sorted.size, dtype=bool)
    free = np.flatnonzero(width > 0)  # positions into the query arrays
    while free.size:
        wf = width[free]
        if wf.max() > 1:
            order = np.argsort(-wf, kind="stable")
            free, wf = free[order], wf[order]
        best = np.full(free.size, -1, dtype=np.intp)
        best_d = np.full(free.size, np.inf)
        for k in range(int(wf.max())):
            act = np.flatnonzero(wf > k) if k else np.arange(free.size)
            fa = free[act]
            cand = lo[fa] + k
            d = np.abs(m[fa] - w_sorted[cand])
            ok = ~taken[cand] & (d <= tol[fa]) & (d < best_d[act])
            best[act[ok]] = cand[ok]
            best_d[act[ok]] = d[ok]
        prop = np.flatnonzero(best >= 0)
        if not prop.size:
            break
        pc = best[prop]
        if pc.size < 2 or bool(np.all(pc[1:] > pc[:-1])):
            win = prop  # each target proposed to once (the usual case: sorted, exact)
        else:
            order = np.lexsort((free[prop], best_d[prop], pc))
            pc_s = pc[order]
            first = np.r_[True, pc_s[1:] != pc_s[:-1]]
            win = prop[order[first]]
        partner[q_idx[free[win]]] = p_sorted[best[win]]
        taken[best[win]] = True
        again = np.zeros(free.size, dtype=bool)
        again[prop] = True
        again[win] = False
        free = free[again]  # losers retry; queries without any candidate are done
    return partner


