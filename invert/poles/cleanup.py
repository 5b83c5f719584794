"""Removal of spurious poles from a rational fit of M̃(ω).

A rational fit of noisy data always has more poles than the medium: some model
the noise. Each pole of a :class:`~invert.poles.model.PoleModel` is judged by
four tests, in this order, and the reason of each verdict is kept:

* ``wrong half-plane``: Im ω_p > 0 — a growing mode under e^{-iωt} (the
  convention of Johnson, Hu & Makse, PRE 91, 062208 (2015), Sec. II A); a
  passive medium has none. Removed.
* ``Froissart doublet``: a pole with a zero of the approximant within
  ``froissart_rtol``·|ω_p| (AAA's zeros): pole and zero cancel, the pair models
  noise (a Froissart doublet). Removed.
* ``out of band``: an underdamped pole with Re ω_p, or an overdamped one with
  |ω_p|, outside the measured band. Such poles stand for modes outside the
  band (or for the background); they are kept in the model as *background*
  terms and never reported as measured poles.
* ``below noise``: the pole's own term t_p(ω) carries less than
  ``snr_min`` in Σ_k |t_p(ω_k)|²/σ_k² (σ_k the noise of point k, estimated from
  the residuals when not given): a term the data cannot tell from noise (for a
  term with 4 free numbers fitted to pure noise the sum is ≈ χ²₄, mean 4).
  Removed.

After a removal the residues are re-fitted with the poles left and the tests
run again, until nothing changes.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from invert.poles.model import PoleModel
from invert.poles.rational import linear_residues

__all__ = ["Cleaned", "cleanup", "SNR_MIN", "FROISSART_RTOL"]

#: Least Σ|t_p|²/σ² of a pole's term to count as signal (≈ 5σ for one number).
SNR_MIN = 25.0
#: A zero within this fraction of |ω_p| makes a Froissart doublet.
FROISSART_RTOL = 1e-4


@dataclass
class Cleaned:
    """Result of :func:`cleanup`.

    Attributes
    ----------
    model : PoleModel
        Every pole kept (physical and background), residues re-fitted.
    background : ndarray of bool
        True for the out-of-band (background) poles of ``model``.
    removed : list of dict
        One per removed pole: ``pole`` (complex, rad/s), ``residue``, ``reason``.
    noise : float
        The noise scale used: 1 when σ is given (weights 1/σ), else the RMS
        residual per real number of the fit, in the mass unit.
    rss : float
        Weighted residual sum of squares of ``model``.
    """

    model: PoleModel
    background: np.ndarray
    removed: list = field(default_factory=list)
    noise: float = 1.0
    rss: float = 0.0


def _band_mask(model: PoleModel, band: tuple[float, float]) -> np.ndarray:
    lo, hi = band
    f = np.where(model.axis, np.abs(model.poles), model.poles.real)
    return (f >= lo) & (f <= hi)


def noise_scale(rss: float, n_real: int, n_params: int, sigma_given: bool) -> float:
    """σ̂ of the weighted residuals: 1 when σ is given, else √(RSS/(n − k)).

    Parameters
    ----------
    rss : float
        Weighted residual sum of squares.
    n_real : int
        Number of real data (2 × frequencies).
    n_params : int
        Number of real parameters of the model.
    sigma_given : bool
        The weights are 1/σ of known noise.

    Returns
    -------
    float
    """
    if sigma_given:
        return 1.0
    return float(np.sqrt(rss / max(n_real - n_params, 1)))


#: Floor of the estimated noise relative to max |M̃| (exact data: round-off, not zero).
NOISE_FLOOR = 1e-9


def n_params(model: PoleModel) -> int:
    """Real parameters of a model: 4 per pair, 2 per axis pole, 1 for M_∞."""
    ax = int(np.count_nonzero(model.axis))
    return 4 * (len(model) - ax) + 2 * ax + 1


def cleanup(model: PoleModel, omega: np.ndarray, data: np.ndarray, weight: np.ndarray, *,
            sigma_given: bool, zeros: np.ndarray | None = None,
            band: tuple[float, float] | None = None, snr_min: float = SNR_MIN,
            froissart_rtol: float = FROISSART_RTOL, max_rounds: int = 10) -> Cleaned:
    """Apply the tests of the module docstring until no pole is removed.

    Parameters
    ----------
    model : PoleModel
        The fit (poles in rad/s).
    omega, data, weight : arrays
        The spectrum (rad/s, mass unit) and the weight of each point (1/σ or 1).
    sigma_given : bool
        The weights are 1/σ of known noise (else the noise is estimated).
    zeros : array of complex, optional
        Zeros of the approximant (AAA) for the Froissart test.
    band : (float, float), optional
        Measured band in rad/s (default: the frequencies' range).
    snr_min : float
        Threshold of the "below noise" test.
    froissart_rtol : float
        Threshold of the Froissart test.
    max_rounds : int
        Most rounds of test and re-fit.

    Returns
    -------
    Cleaned
    """
    band = (float(np.min(omega)), float(np.max(omega))) if band is None else band
    removed: list[dict] = []
    current = model
    wrong = current.poles.imag > 0
    for p, a in zip(current.poles[wrong], current.residues[wrong], strict=True):
        removed.append({"pole": complex(p), "residue": complex(a), "reason": "wrong half-plane"})
    current = current.take(~wrong)
    if zeros is not None and len(current) and np.size(zeros):
        z = np.asarray(zeros, dtype=complex)
        dist = np.min(np.abs(current.poles[:, None] - z[None, :]), axis=1)
        fro = dist <= froissart_rtol * np.abs(current.poles)
        for p, a in zip(current.poles[fro], current.residues[fro], strict=True):
            removed.append({"pole": complex(p), "residue": complex(a),
                            "reason": "Froissart doublet"})
        current = current.take(~fro)
    current, rss = linear_residues(omega, data, weight, current.poles)
    noise = 1.0
    floor = NOISE_FLOOR * float(np.max(np.abs(np.asarray(data) * np.asarray(weight))))
    for _ in range(max_rounds):
        noise = noise_scale(rss, 2 * omega.size, n_params(current), sigma_given)
        if not sigma_given:
            noise = max(noise, floor)
        if len(current) == 0:
            break
        t = current.terms(omega) * np.asarray(weight)[:, None]
        energy = np.sum(np.abs(t) ** 2, axis=0) / max(noise, 1e-300) ** 2
        low = energy < snr_min
        if not low.any():
            break
        for p, a, e in zip(current.poles[low], current.residues[low], energy[low],
                           strict=True):
            removed.append({"pole": complex(p), "residue": complex(a),
                            "reason": "below noise", "snr": float(e)})
        current, rss = linear_residues(omega, data, weight, current.poles[~low])
    current = current.sorted()
    return Cleaned(model=current, background=~_band_mask(current, band), removed=removed,
                   noise=noise, rss=rss)
