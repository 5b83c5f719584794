"""Several damping levels of one medium inverted together: one DOS and the test of Fig. 4.

The paper's Fig. 4 (Johnson, Hu & Makse, Phys. Rev. E 91, 062208 (2015))
shows that the total DOS deduced at six values of ξ, over a factor 2000, lie
on top of each other: the undamped DOS is a property of the medium, not of
its damping. Given the datasets of one medium (each with its own ξ̂, fitted
apart by :func:`invert.analysis.analyze`), this module

* tests that collapse: the two-sample Kolmogorov-Smirnov distance D between
  the total ω0 of every pair of levels with its p-value, and the verdict
  "collapse" when no pair is significant at 5 % after Bonferroni's correction
  for the number of pairs (the levels are then consistent with one DOS);
* builds one DOS from all of them: on the levels' common bins, the mean of the
  levels' densities (each level weighs the same, whatever its number of
  modes), with the Poisson error of that mean and the mean of their 68 % bands.

ω0 in rad/s; densities in the unit of the DOS's ``norm``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import pandas as pd

from invert.dos import collapse

__all__ = ["ALPHA", "JOINT_NAME", "joint_dos", "joint_name", "joint_summary"]

#: family-wise significance level of the collapse test
ALPHA = 0.05
#: dataset label of the joint DOS rows (``joint*`` … when a dataset already has it)
JOINT_NAME = "joint"


def joint_name(names: Sequence[str]) -> str:
    """A label for the joint rows that no dataset uses."""
    name = JOINT_NAME
    while name in names:
        name += "*"
    return name


def joint_dos(dos: pd.DataFrame, names: Sequence[str], label: str) -> pd.DataFrame:
    """Rows of the joint DOS: per part and bin, the mean over the levels ``names``.

    Parameters
    ----------
    dos : DataFrame
        dos.csv rows of the levels (common bins; columns of :mod:`invert.dos`,
        optionally ``density_lo``, ``density_hi``).
    names : sequence of str
        The levels to join.
    label : str
        The ``dataset`` value of the joint rows.

    Returns
    -------
    DataFrame
        Same columns; ``count`` and ``cumulative`` are the levels' mean (modes
        per level), ``density_err`` = sqrt(Σ err²)/L.
    """
    d = dos[dos["dataset"].isin(list(names))]
    if d.empty:
        return d.iloc[0:0]
    L = len(set(d["dataset"]))
    keys = ["part", "omega0_lo", "omega0_hi"]
    g = d.groupby(keys, sort=False)
    out = g[["count", "density"]].mean()
    out["density_err"] = np.sqrt(g["density_err"].apply(lambda e: float(np.sum(e * e)))) / L
    for c in ("density_lo", "density_hi"):
        if c in d:
            out[c] = g[c].mean()
    out = out.reset_index()
    out["cumulative"] = out.groupby("part", sort=False)["count"].cumsum()
    out.insert(0, "dataset", label)
    return out[[c for c in dos.columns if c in out.columns]]


def joint_summary(omega0: Mapping[str, np.ndarray], xi: Mapping[str, float], *,
                  alpha: float = ALPHA) -> dict | None:
    """The collapse test of Fig. 4 over the levels: every pair's KS D and p, and the verdict.

    Parameters
    ----------
    omega0 : mapping of str to ndarray
        Counted total ω0 (rad/s) per level.
    xi : mapping of str to float
        ξ of Eq. 25 per level in s (for the record).
    alpha : float
        Family-wise significance level (Bonferroni over the pairs).

    Returns
    -------
    dict or None
        ``{"levels", "xi", "pairs": [{"pair", "ks", "pvalue"}], "ks_max",
        "pvalue_of_max", "pair_of_max", "alpha", "threshold", "collapse",
        "verdict"}``; None with fewer than two levels with modes.
    """
    c = collapse(omega0)
    if c is None:
        return None
    n_pairs = len(c["pairs"])
    thr = alpha / n_pairs
    p_min = min(q["pvalue"] for q in c["pairs"])
    ok = bool(p_min >= thr)
    worst = c["pair"]
    verdict = (f"the {len(omega0)} levels are consistent with one DOS: no pair differs at "
               f"{100 * alpha:g} % (Bonferroni, p >= {thr:.3g}); largest KS D = {c['ks']:.3f} "
               f"({' vs '.join(worst)})" if ok else
               f"the levels do not collapse: KS D = {c['ks']:.3f} between {' and '.join(worst)} "
               f"(p = {c['pvalue']:.2g}); smallest p = {p_min:.2g} < {thr:.3g} "
               f"({100 * alpha:g} % Bonferroni over {n_pairs} pairs)")
    return {"levels": list(omega0), "xi": {k: float(v) for k, v in xi.items()},
            "pairs": c["pairs"], "ks_max": c["ks"], "pvalue_of_max": c["pvalue"],
            "pair_of_max": worst, "alpha": alpha, "threshold": thr, "collapse": ok,
            "verdict": verdict}
