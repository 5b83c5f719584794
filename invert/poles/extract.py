"""From a spectrum M̃(ω) to poles with uncertainties: the whole pipeline.

1. weights 1/σ from the spectrum's σ columns (σ² the mean of the Re and Im
   variances), else 1 (σ then estimated from the residuals);
2. vector fitting at each order of a scan (:mod:`invert.poles.order`; its pole
   relocations by the normal equations, the refinement polishes the poles), or from
   the AAA approximant's poles (``start="aaa"``, :mod:`invert.poles.rational`);
3. clean-up of spurious poles (:mod:`invert.poles.cleanup`);
4. the order with the least AICc (or BIC);
5. lmfit refinement of that model and its covariance (:mod:`invert.poles.refine`);
   poles that the refinement moves into the wrong half-plane, whose term falls
   below the noise, or that are not significant (residue within 2σ of zero, or
   σ(Im ω_p) > |Im ω_p|: the place of the pole unknown; the weakest first, and
   only when the fit without it is no worse by AIC) are removed and the
   refinement repeated.

The poles in the measured band are the result; out-of-band poles stay in the
model as background and are reported apart. ``mass`` units are the spectrum's.
The poles are the damped frequencies of Eq. 4 of Johnson, Hu & Makse,
PRE 91, 062208 (2015), in its convention e^{-iωt} (Im ω < 0), which is what
``granular-dos invert`` reads.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from invert.poles.cleanup import NOISE_FLOOR, SNR_MIN, cleanup
from invert.poles.model import PoleModel
from invert.poles.order import OrderFit, default_orders, scan_orders
from invert.poles.rational import aaa_poles, vector_fit
from invert.poles.refine import PoleFit, refine
from invert.poles.spectrum import Spectrum
from invert.poles.systematic import order_spread

__all__ = ["PoleResult", "extract_poles", "CRITERIA", "STARTS"]

CRITERIA = ("aicc", "bic")
STARTS = ("vf", "aaa")


@dataclass
class PoleResult:
    """Poles of one spectrum.

    Attributes
    ----------
    spectrum : Spectrum
        The input.
    fit : PoleFit
        The refined model (every pole kept, background included) and its covariance.
    background : ndarray of bool
        Out-of-band poles of ``fit.model``.
    removed : list of dict
        Poles removed by the clean-up, with the reason.
    orders : list of OrderFit
        The scan (empty with ``start="aaa"``).
    chosen_order : int
        Number of trial pairs of the chosen fit (AAA: its number of poles).
    criterion : str
        ``aicc`` or ``bic``.
    noise : float
        RMS residual per real number (mass unit) of the refined fit.
    timing : dict
        Seconds spent per stage.
    start : str
        ``vf`` or ``aaa``.
    sigma_model : ndarray of float, shape (poles, 2), optional
        σ_model of Re and Im of each pole of ``fit.model`` (rad/s): its spread over
        the refits at the neighbouring orders (:mod:`invert.poles.systematic`);
        None when not computed (then zero).
    """

    spectrum: Spectrum
    fit: PoleFit
    background: np.ndarray
    removed: list
    orders: list
    chosen_order: int
    criterion: str
    noise: float
    timing: dict = field(default_factory=dict)
    start: str = "vf"
    sigma_model: np.ndarray | None = None
    spread: object = None

    @property
    def model(self) -> PoleModel:
        """The refined model (all poles, background included)."""
        return self.fit.model

    @property
    def physical(self) -> np.ndarray:
        """Mask of the in-band poles: the result."""
        return ~self.background

    def table(self) -> pd.DataFrame:
        """The in-band poles, SI units (rad/s; residues in (mass unit)·rad/s).

        Columns ``dataset, mode_id, re, im, re_err, im_err, re_err_fit, im_err_fit,
        re_err_model, im_err_model, cov_re_im, abs, zeta, modal_mass, modal_mass_err,
        residue_re, residue_im, residue_re_err, residue_im_err, class`` (class
        ``underdamped`` or ``overdamped``), and ``modal_mass_fraction`` (m_p/M_grains)
        when the grain mass is known. ``re_err``/``im_err`` are the total 1σ
        √(σ_fit² + σ_model²); ``*_err_fit`` the covariance's (statistical, given the
        model), ``*_err_model`` the spread over the neighbouring orders; ``cov_re_im``
        is the covariance's.
        """
        f, m = self.fit, self.fit.model
        keep = self.physical
        p, a = m.poles[keep], m.residues[keep]
        cov = f.cov_pole[keep]
        mm = m.modal_mass[keep]
        fre = np.sqrt(np.maximum(cov[:, 0, 0], 0.0))
        fim = np.sqrt(np.maximum(cov[:, 1, 1], 0.0))
        sm = (np.zeros((p.size, 2)) if self.sigma_model is None
              else np.asarray(self.sigma_model)[keep])
        df = pd.DataFrame({
            "dataset": self.spectrum.name,
            "mode_id": np.arange(1, p.size + 1),
            "re": p.real, "im": p.imag,
            "re_err": np.hypot(fre, sm[:, 0]), "im_err": np.hypot(fim, sm[:, 1]),
            "re_err_fit": fre, "im_err_fit": fim,
            "re_err_model": sm[:, 0], "im_err_model": sm[:, 1],
            "cov_re_im": cov[:, 0, 1],
            "abs": np.abs(p), "zeta": -p.imag / np.abs(p),
            "modal_mass": mm, "modal_mass_err": f.sigma_modal_mass[keep],
            "residue_re": a.real, "residue_im": a.imag,
            "residue_re_err": f.sigma_residue[keep, 0],
            "residue_im_err": f.sigma_residue[keep, 1],
            "class": np.where(m.axis[keep], "overdamped", "underdamped"),
        })
        if self.spectrum.grain_mass:
            df["modal_mass_fraction"] = mm / self.spectrum.grain_mass
        return df


def _weights(spec: Spectrum) -> tuple[np.ndarray, bool]:
    if spec.has_sigma:
        s = np.sqrt(0.5 * (spec.sigma_re ** 2 + spec.sigma_im ** 2))
        if np.all(s > 0):
            return 1.0 / s, True
    return np.ones(len(spec)), False


def extract_poles(spec: Spectrum, *, orders: list[int] | None = None,
                  max_pairs: int | None = None, criterion: str = "aicc", start: str = "vf",
                  snr_min: float = SNR_MIN, n_iter: int = 8, model_sigma: bool = True,
                  progress: bool = False) -> PoleResult:
    """Poles, residues and modal masses of a spectrum with 1σ (module docstring).

    Parameters
    ----------
    spec : Spectrum
        The measured M̃(ω) (rad/s, e^{-iωt}).
    orders : list of int, optional
        Numbers of trial pairs to scan (default :func:`~invert.poles.order.default_orders`).
    max_pairs : int, optional
        Largest order of the default scan.
    criterion : {"aicc", "bic"}
        Information criterion choosing the order.
    start : {"vf", "aaa"}
        Order scan of vector fitting from evenly spread trial poles, or the AAA
        approximant's poles (Froissart doublets removed) relocated by vector fitting.
    snr_min : float
        Threshold of the clean-up's "below noise" test.
    n_iter : int
        Most vector-fitting iterations per order.
    model_sigma : bool
        Also the model-order σ of each pole (refits at the chosen order + 2 … + 4
        pairs, :mod:`invert.poles.systematic`), added in quadrature in
        :meth:`PoleResult.table`'s ``re_err``/``im_err``.
    progress : bool
        tqdm progress bar over the orders.

    Returns
    -------
    PoleResult
    """
    if criterion not in CRITERIA:
        raise ValueError(f"criterion must be one of {CRITERIA}, got {criterion!r}")
    if start not in STARTS:
        raise ValueError(f"start must be one of {STARTS}, got {start!r}")
    w, h = spec.omega, spec.mass
    weight, given = _weights(spec)
    band = spec.band
    timing = {}
    t0 = time.perf_counter()
    fits: list[OrderFit] = []
    if start == "aaa":
        rtol = 1e-13
        if given:
            rtol = max(float(np.median(1.0 / weight)) / float(np.max(np.abs(h))), 1e-13)
        aaa, zeros = aaa_poles(w, h, rtol=rtol)
        cl0 = cleanup(aaa, w, h, weight, sigma_given=given, zeros=zeros, band=band,
                      snr_min=snr_min)
        vf = vector_fit(w, h, weight=weight, poles=cl0.model.poles, n_iter=n_iter, tol=1e-10)
        best = cleanup(vf, w, h, weight, sigma_given=given, band=band, snr_min=snr_min)
        removed = cl0.removed + best.removed
        chosen = len(aaa)
    else:
        orders = default_orders(w.size, max_pairs) if orders is None else list(orders)
        fits = scan_orders(w, h, weight, orders, sigma_given=given, snr_min=snr_min,
                           n_iter=n_iter, criterion=criterion, progress=progress, fast=True,
                           desc=f"poles {spec.name}")
        score = [f.aicc if criterion == "aicc" else f.bic for f in fits]
        k = int(np.argmin(score))
        best, chosen = fits[k].cleaned, fits[k].order
        removed = list(best.removed)
    timing["rational"] = time.perf_counter() - t0
    t1 = time.perf_counter()
    sr = spec.sigma_re if given else None
    si = spec.sigma_im if given else None
    model = best.model
    fit = refine(model, w, h, sigma_re=sr, sigma_im=si)
    for _ in range(6):
        m = fit.model
        noise = 1.0 if given else max(
            np.sqrt(fit.chi2 / max(fit.n_data - fit.n_params, 1)),
            NOISE_FLOOR * float(np.max(np.abs(h))))
        t = m.terms(w) * weight[:, None]
        energy = np.sum(np.abs(t) ** 2, axis=0) / noise ** 2
        wrong = m.poles.imag > 0
        low = (energy < snr_min) & ~wrong
        bad = wrong | low
        for p, a in zip(m.poles[wrong], m.residues[wrong], strict=True):
            removed.append({"pole": complex(p), "residue": complex(a),
                            "reason": "wrong half-plane (after refinement)"})
        for p, a in zip(m.poles[low], m.residues[low], strict=True):
            removed.append({"pole": complex(p), "residue": complex(a),
                            "reason": "below noise (after refinement)"})
        if not bad.any() and len(m) > 1:
            # not significant: the residue within 2σ of zero, or the pole's place unknown
            # (σ of Im ω above |Im ω|). The weakest such pole is dropped when the fit
            # without it is no worse by AIC (Δχ² < 2 × its parameters); then again.
            s_a = np.hypot(fit.sigma_residue[:, 0], fit.sigma_residue[:, 1])
            z_a = np.abs(m.residues) / np.maximum(s_a, 1e-300)
            z_p = np.abs(m.poles.imag) / np.maximum(fit.sigma_im, 1e-300)
            z = np.minimum(z_a / 2.0, z_p)
            k = int(np.argmin(z))
            if z[k] < 1.0:
                trial = refine(m.take(np.arange(len(m)) != k), w, h, sigma_re=sr, sigma_im=si,
                               max_nfev=40)
                scale = 1.0 if given else max(fit.redchi, 1e-300)
                if (trial.chi2 - fit.chi2) / scale < 2.0 * (2 if m.axis[k] else 4):
                    removed.append({"pole": complex(m.poles[k]), "residue": complex(m.residues[k]),
                                    "reason": "not significant (after refinement)"})
                    # a trial that converged within its budget is the refit itself
                    fit = trial if trial.success and trial.info["nfev"] < 40 else refine(
                        trial.model, w, h, sigma_re=sr, sigma_im=si)
                    continue
        if not bad.any():
            break
        fit = refine(m.take(~bad), w, h, sigma_re=sr, sigma_im=si)
    timing["refine"] = time.perf_counter() - t1
    m = fit.model
    order = np.argsort(np.abs(m.poles), kind="stable")
    fit = _reorder(fit, order)
    f = np.where(fit.model.axis, np.abs(fit.model.poles), fit.model.poles.real)
    background = (f < band[0]) | (f > band[1])
    resid = fit.model(w) - h
    noise = float(np.sqrt(np.mean(0.5 * (resid.real ** 2 + resid.imag ** 2))))
    sigma_model = spread = None
    if model_sigma and len(fit.model):
        t2 = time.perf_counter()
        n0 = chosen if start == "vf" else max(1, int(np.ceil(len(fit.model) / 2)))
        sp = order_spread(fit.model, n0, w, h, weight, sigma_given=given, band=band,
                          sigma_re=sr, sigma_im=si, snr_min=snr_min, n_iter=n_iter,
                          fitted={f.order: f.raw for f in fits if f.raw is not None})
        sigma_model = np.stack([sp.sigma_re, sp.sigma_im], axis=1)
        spread = sp
        timing["model_sigma"] = time.perf_counter() - t2
    timing["total"] = time.perf_counter() - t0
    return PoleResult(spectrum=spec, fit=fit, background=background, removed=removed,
                      orders=fits, chosen_order=chosen, criterion=criterion, noise=noise,
                      timing=timing, start=start, sigma_model=sigma_model,
                      spread=spread)


def _reorder(fit: PoleFit, order: np.ndarray) -> PoleFit:
    m = fit.model
    return PoleFit(model=PoleModel(m.poles[order], m.residues[order], m.constant, m.info),
                   cov_pole=fit.cov_pole[order], sigma_residue=fit.sigma_residue[order],
                   sigma_modal_mass=fit.sigma_modal_mass[order],
                   sigma_constant=fit.sigma_constant, chi2=fit.chi2, redchi=fit.redchi,
                   n_data=fit.n_data, n_params=fit.n_params, success=fit.success,
                   info=fit.info)

