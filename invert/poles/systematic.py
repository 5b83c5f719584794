"""A model-order (systematic) 1σ of each pole: its spread over the neighbouring orders.

The covariance of :func:`invert.poles.refine.refine` is the statistical error
of the poles *given the model*. When weak neighbour poles that the data cannot
resolve are left out of the chosen model, they bias the strong poles by more
than that σ. The standard remedy of modal analysis is to read the scatter of a
pole across the orders of the stabilisation chart: here the spectrum is fitted
again at the orders n + 2 … n + 4 trial pairs above the chosen order n (vector
fitting, clean-up, lmfit refinement, as for the chosen one), each reported pole
is matched to the nearest pole of each of these fits (within ``match``
half-widths |Im ω_p|), and

    σ_model² = mean over the matched fits of (ω_p(n') − ω_p(n))²,

separately for Re and Im. The interval written out is σ_total =
√(σ_fit² + σ_model²).

Only higher orders: a lower order drops or merges real poles the criterion
kept, and its large shifts over-cover a correctly chosen model (measured in
``benchmarks/poles_order_spread.py``: 0.84 / 0.97 of the 68 % / 95 % intervals
on a clean three-pair spectrum with n ± 1, ± 2, against 0.71 / 0.94 with
n + 1 … n + 4). The higher orders may take up the weak neighbours the chosen
model leaves out, and their shift of the strong pole is the bias sought. It is
an estimate, not a bound: where no higher order resolves the neighbour either,
σ_model misses its bias.

Not n + 1: the fit one pair above the chosen one moves the poles least, and it
added nothing to the coverage but a quarter of the refits' time (issue 12, fifth
round in ``benchmarks/README.md``). With n + 2 … n + 4 instead of n + 1 … n + 4
the total σ covers 0.73 / 0.95 instead of 0.71 / 0.93 on the clean three-pair spectrum (30
replicas of ``benchmarks/poles_order_spread.py``), 0.65 / 0.91 instead of 0.64 /
0.91 with 15 weak neighbours (15 replicas), and 0.62 / 0.96, 0.75 / 0.92, 0.67 / 0.83
instead of 0.62 / 0.92, 0.75 / 0.96, 0.71 / 0.83 at 0.1 / 1 / 5 % noise on the
benchmark packing's visible poles (24 z values per level, one z = 0.04).

Each refit's Levenberg–Marquardt is stopped after ``REFIT_NFEV`` = 30 evaluations
(the chosen model's own refinement runs to convergence): the fits run to
convergence spend a further 20–120 evaluations mostly on weak poles wandering in
flat directions of χ². On the benchmark spectrum of ``benchmarks/README.md``
(issue 12) the median over the poles of the capped σ_model is 1.0–1.2 × that of
the fits run to convergence (a capped fit leaves a pole a little further from
the chosen model's), at a third to a half of the time. Starting the refits from
the chosen model's converged poles instead of vector fitting's (warm start) was
tried and dropped: it saved few evaluations (the extra poles still wander) and
kept the refits in the chosen model's basin, so the spread shrank (coverage of
the total σ 0.38 / 0.79 instead of about 0.67 / 0.96 at 0.1 % noise there).

The poles are those of Eq. 4 of Johnson, Hu & Makse,
PRE 91, 062208 (2015), in the e^{-iωt} convention (Im ω < 0).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from invert.poles.cleanup import SNR_MIN, cleanup
from invert.poles.model import PoleModel
from invert.poles.rational import vector_fit
from invert.poles.refine import refine

__all__ = ["OrderSpread", "order_spread", "DELTAS", "MATCH", "REFIT_NFEV"]

DELTAS = (2, 3, 4)
MATCH = 3.0
REFIT_NFEV = 30


@dataclass
class OrderSpread:
    """Result of :func:`order_spread`.

    Attributes
    ----------
    sigma_re, sigma_im : ndarray of float
        σ_model of Re and Im of each pole of the chosen model (rad/s).
    n_matched : ndarray of int
        Number of neighbouring fits in which the pole was found.
    orders : list of int
        The neighbouring orders fitted (trial pairs).
    deviation : ndarray of complex, shape (orders, poles)
        ω_p(n') − ω_p(n) per neighbouring fit (NaN where not matched).
    sigma_fit : ndarray of float, shape (orders, poles, 2)
        The covariance's σ of Re and Im of the matched pole in each fit (NaN where
        not matched).
    """

    sigma_re: np.ndarray
    sigma_im: np.ndarray
    n_matched: np.ndarray
    orders: list
    deviation: np.ndarray | None = None
    sigma_fit: np.ndarray | None = None


def match_spread(poles: np.ndarray, others: Sequence[np.ndarray], match: float = MATCH
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """RMS deviation of each pole from its nearest counterpart in other fits.

    Parameters
    ----------
    poles : array of complex
        The chosen model's poles (rad/s).
    others : sequence of arrays of complex
        The poles of the other fits.
    match : float
        A counterpart must lie within ``match`` × |Im ω_p| of ω_p (half-widths).

    Returns
    -------
    (ndarray, ndarray, ndarray)
        σ of Re, σ of Im (rad/s; 0 where no counterpart), and the counts matched.
    """
    poles = np.asarray(poles, dtype=complex)
    s_re = np.zeros(poles.size)
    s_im = np.zeros(poles.size)
    cnt = np.zeros(poles.size, dtype=int)
    for q in others:
        q = np.asarray(q, dtype=complex)
        if not q.size:
            continue
        d = q[None, :] - poles[:, None]
        k = np.argmin(np.abs(d), axis=1)
        dk = d[np.arange(poles.size), k]
        ok = np.abs(dk) <= match * np.maximum(np.abs(poles.imag), 1e-300)
        s_re[ok] += dk[ok].real ** 2
        s_im[ok] += dk[ok].imag ** 2
        cnt[ok] += 1
    n = np.maximum(cnt, 1)
    return np.sqrt(s_re / n), np.sqrt(s_im / n), cnt


def order_spread(model: PoleModel, order: int, omega: np.ndarray, data: np.ndarray,
                 weight: np.ndarray, *, sigma_given: bool, band: tuple[float, float],
                 sigma_re: np.ndarray | None = None, sigma_im: np.ndarray | None = None,
                 deltas: Sequence[int] = DELTAS, match: float = MATCH,
                 snr_min: float = SNR_MIN, n_iter: int = 8,
                 max_nfev: int | None = REFIT_NFEV,
                 fitted: Mapping[int, PoleModel] | None = None) -> OrderSpread:
    """σ_model of each pole of ``model`` from refits at the neighbouring orders.

    Parameters
    ----------
    model : PoleModel
        The chosen, refined model (rad/s, mass unit).
    order : int
        Its number of trial pairs.
    omega, data, weight : arrays
        Spectrum (rad/s, mass unit, e^{-iωt}) and weights (1/σ or 1).
    sigma_given : bool
        The weights are 1/σ of known noise.
    band : (float, float)
        Measured band (rad/s) for the clean-up.
    sigma_re, sigma_im : array of float, optional
        1σ of Re/Im M̃ for the refinement.
    deltas : sequence of int
        Orders fitted: ``order + delta`` (those below 1 are skipped).
    match : float
        Matching radius in half-widths |Im ω_p|.
    snr_min : float
        The clean-up's "below noise" threshold.
    n_iter : int
        Most vector-fitting iterations.
    max_nfev : int or None
        Most function evaluations of each refit's Levenberg–Marquardt (module
        docstring; None: the refinement's own bound, run to convergence).
    fitted : mapping of int to PoleModel, optional
        Vector fits already made at some orders with the same ``weight``, ``n_iter``,
        ``tol=1e-10`` and ``fast=True`` (the order scan's ``OrderFit.raw``): used
        instead of fitting those orders again (the same model, so the same result).

    Returns
    -------
    OrderSpread
    """
    others, used, devs, sigs = [], [], [], []
    p0 = model.poles
    for dlt in deltas:
        n = int(order) + int(dlt)
        if n < 1:
            continue
        if fitted is not None and n in fitted:
            vf = fitted[n]
        else:
            vf = vector_fit(omega, data, weight=weight, n_pairs=n, n_iter=n_iter, tol=1e-10,
                            fast=True)
        cl = cleanup(vf, omega, data, weight, sigma_given=sigma_given, band=band,
                     snr_min=snr_min)
        if not len(cl.model):
            continue
        fit = refine(cl.model, omega, data, sigma_re=sigma_re, sigma_im=sigma_im,
                     max_nfev=max_nfev)
        q = fit.model.poles
        others.append(q)
        used.append(n)
        d = q[None, :] - p0[:, None]
        k = np.argmin(np.abs(d), axis=1)
        dk = d[np.arange(p0.size), k]
        ok = np.abs(dk) <= match * np.maximum(np.abs(p0.imag), 1e-300)
        devs.append(np.where(ok, dk, np.nan))
        sg = np.stack([fit.sigma_re[k], fit.sigma_im[k]], axis=1)
        sigs.append(np.where(ok[:, None], sg, np.nan))
    s_re, s_im, cnt = match_spread(p0, others, match)
    dev = np.array(devs) if devs else np.zeros((0, p0.size), complex)
    sig = np.array(sigs) if sigs else np.zeros((0, p0.size, 2))
    return OrderSpread(s_re, s_im, cnt, used, dev, sig)
