"""An uncertainty band on the DOS: the ξ interval and the modes' σ propagated by resampling.

The DOS (Figs. 2-4 of Johnson, Hu & Makse, Phys. Rev. E 91, 062208 (2015))
depends on ξ only through the overdamped roots: their split into branches
(Eq. 24) and their undamped frequencies ω0 = s/√(ξs − 1) (Eq. 25, ω0 ∝ ξ^{-1/2}
on the fast roots); the underdamped ω0 = |ω| (Eq. 18) depend on the modes'
measurement σ alone. So the band draws, ``n`` times,

* ξ of Eqs. 24-25 from its estimate's bootstrap replicates where it has them,
  else from a normal law with its standard error (kept > 0);
* every |ω| from a normal law with its 1σ (where given; kept > 0);

redoes the split and Eq. 25 with the drawn values, histograms each draw on the
DOS's own bins (and smearing), and reports per bin the 15.87 and 84.13
percentiles of the drawn densities (a 68 % band). The Poisson error
``density_err`` of :mod:`invert.dos` is a different thing — the spread of a
histogram of so many modes — and is kept beside it.

Units: ω0 in rad/s, ξ in s; densities in the unit of the DOS's ``norm``.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import pandas as pd

from invert.dos import smeared_weights
from invert.undamped import omega0_overdamped
from invert.xi.heavy import split_axis

__all__ = ["BAND_COLUMNS", "MAX_BAND_CELLS", "dos_band", "draw_omega0"]

BAND_COLUMNS = ["density_lo", "density_hi"]
#: at most this many (draws × modes) per dataset; fewer draws beyond it (said in attrs)
MAX_BAND_CELLS = 50_000_000
_P = (100 * 0.15865525393145707, 100 * 0.8413447460685429)


def _positive_normal(rng: np.random.Generator, mean: np.ndarray, sd: np.ndarray) -> np.ndarray:
    x = mean + rng.standard_normal(mean.shape) * sd
    bad = ~(x > 0)
    while bad.any():                                  # redraw the rare non-positive ones
        x[bad] = mean[bad] + rng.standard_normal(int(bad.sum())) * sd[bad]
        bad = ~(x > 0)
    return x


def draw_omega0(absw_ud: np.ndarray, sig_ud: np.ndarray, absw_od: np.ndarray,
                sig_od: np.ndarray, xi: float, xi_err: float, xi_reps: np.ndarray | None,
                split: str, n: int, rng: np.random.Generator):
    """Yield ``n`` draws ``{"underdamped": ω0, "overdamped": ω0}`` in rad/s.

    Parameters
    ----------
    absw_ud, sig_ud : ndarray of float
        |ω| and its 1σ (NaN: not given) of the counted underdamped modes, rad/s.
    absw_od, sig_od : ndarray of float
        |ω| and its 1σ of the overdamped roots (both branches), rad/s.
    xi, xi_err : float
        ξ of Eqs. 24-25 and its 1σ in s.
    xi_reps : ndarray or None
        Bootstrap replicates of that ξ in s (drawn from when given).
    split : str
        Branch rule of :func:`invert.xi.heavy.split_axis`.
    n : int
        Number of draws.
    rng : numpy.random.Generator
        Source of the draws.
    """
    su = np.nan_to_num(sig_ud, nan=0.0)
    so = np.nan_to_num(sig_od, nan=0.0)
    reps = None if xi_reps is None else xi_reps[np.isfinite(xi_reps) & (xi_reps > 0)]
    for _ in range(n):
        wu = _positive_normal(rng, absw_ud, su) if su.any() else absw_ud
        out = {"underdamped": wu}
        if absw_od.size:
            if reps is not None and reps.size >= 10:
                x = float(reps[rng.integers(reps.size)])
            elif xi_err > 0:
                x = float(_positive_normal(rng, np.array([xi]), np.array([xi_err]))[0])
            else:
                x = xi
            s = _positive_normal(rng, absw_od, so) if so.any() else absw_od
            minus, _ = split_axis(s, x, split)
            w0, _ = omega0_overdamped(s, None, x, minus=minus)
            out["overdamped"] = w0[np.isfinite(w0)]
        yield out


def _counts(x: np.ndarray, edges: np.ndarray, smear: float | None) -> np.ndarray:
    if smear is None:
        return np.histogram(x, edges)[0].astype(float)
    return smeared_weights(x[(x >= edges[0]) & (x <= edges[-1])], edges, smear)[0]


def dos_band(draws: Mapping[str, list[dict[str, np.ndarray]]], edges: np.ndarray, *,
             norm: str = "count", smear: float | None = None) -> pd.DataFrame:
    """68 % band per dataset, part and bin from drawn ω0 (:func:`draw_omega0`).

    Parameters
    ----------
    draws : mapping of str to list of dict
        Per dataset, the draws ``{"underdamped": ω0, "overdamped": ω0}`` (rad/s).
    edges : ndarray of float
        Bin edges in rad/s (the DOS's ``attrs["edges"]``).
    norm : {"count", "density", "area"}
        As :func:`invert.dos.dos_histogram`.
    smear : float, optional
        Gaussian smearing width in rad/s.

    Returns
    -------
    pandas.DataFrame
        ``dataset``, ``part``, ``omega0_lo``, ``omega0_hi``, ``density_lo``,
        ``density_hi`` (the 15.87 and 84.13 percentiles of the drawn densities).
    """
    width = np.diff(edges)
    frames = []
    for name, ds_draws in draws.items():
        if not ds_draws:
            continue
        per_part: dict[str, list[np.ndarray]] = {"underdamped": [], "overdamped": [],
                                                 "total": []}
        for d in ds_draws:
            n_tot = sum(a.size for a in d.values())
            tot = np.zeros(width.size)
            for part in ("underdamped", "overdamped"):
                c = _counts(d.get(part, np.empty(0)), edges, smear)
                tot += c
                per_part[part].append(c)
            per_part["total"].append(tot)
            scale = np.ones_like(width) if norm == "count" else 1.0 / width
            if norm == "area":
                scale = scale / n_tot if n_tot else np.full_like(width, np.nan)
            for part in per_part:
                per_part[part][-1] = per_part[part][-1] * scale
        for part, rows in per_part.items():
            lo, hi = np.percentile(np.vstack(rows), _P, axis=0)
            frames.append(pd.DataFrame({"dataset": name, "part": part,
                                        "omega0_lo": edges[:-1], "omega0_hi": edges[1:],
                                        "density_lo": lo, "density_hi": hi}))
    return pd.concat(frames, ignore_index=True) if frames else pd.DataFrame(
        columns=["dataset", "part", "omega0_lo", "omega0_hi", *BAND_COLUMNS])
