"""The experimental path in a validation run: M̃(ω) with noise -> poles -> inversion.

An experiment measures the effective mass M̃(ω) of the grains in a shaken cup
(:mod:`simulate.spectrum.effective_mass`), not the damped frequencies; only the modes
with a vertical modal mass show in it. For each damping level of a
``granular-dos validate`` run and each stated noise level this stage

1. computes M̃(ω) of the packing on a linear grid (direct sparse solves) and
   adds complex Gaussian noise of ``eps``·|M̃| per point (σ given to the fit);
2. extracts the poles with :func:`invert.poles.extract_poles`;
3. scores them against the true poles (dense eigenproblem of Eq. 23 of
   Johnson, Hu & Makse, PRE 91, 062208 (2015), :mod:`simulate.spectrum.effmass_poles`):
   visible = |modal mass| ≥ :data:`VISIBLE` × grain mass, recovered = within
   1 % of |ω_p|, spurious = a reported pole of visible size matching no true
   pole, and the coverage of the 68 %/95 % intervals;
4. inverts the extracted poles with their σ (:func:`invert.analysis.analyze`)
   and compares ξ̂ with the simulated ξ and with ξ̂ of the same visible modes'
   true poles (given the same σ, so that both fits weigh the modes alike), and
   the undamped frequencies (the DOS of the visible modes) with
   those of the true poles (Kolmogorov–Smirnov distance).

It writes ``poles_path/summary.json`` and ``poles_path/summary.md`` and one
``poles.csv`` per level and noise. For small packings: the truth is dense and
the fit handles tens of poles, so levels with more than :data:`MAX_POLES` true
poles in the band are skipped with the reason.
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import scipy.linalg
from scipy.stats import ks_2samp
from tqdm.auto import tqdm

from invert.analysis import analyze
from invert.common.files import write_text
from invert.io import modes_from_array
from invert.poles import extract_poles, spectrum_from_arrays
from invert.poles.report import display_units, poles_csv
from simulate.packing.result import Packing
from simulate.spectrum.effective_mass import effective_mass
from simulate.spectrum.effmass_poles import effective_mass_poles, match_poles
from simulate.spectrum.matrices import damping_matrix, stiffness_matrix

__all__ = ["poles_stage", "VISIBLE", "MAX_POLES"]

#: A pole is visible when |modal mass| >= VISIBLE x grain mass.
VISIBLE = 0.01
#: Levels with more true poles than this in the band are skipped.
MAX_POLES = 120


def _ks(a: np.ndarray, b: np.ndarray) -> float | None:
    if a.size == 0 or b.size == 0:
        return None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return float(ks_2samp(a, b).statistic)


#: Columns of the experimental path's table (poles_path/summary.md and the validation report).
SUMMARY_HEADER = ("level", "noise", "true in band", "visible", "recovered", "spurious (visible)",
                  "coverage 68/95 %", "ξ̂/ξ", "ξ̂ (true poles)/ξ", "KS ω0 visible")


def _g(v: float | None, digits: int = 3) -> str:
    return "–" if v is None else f"{v:.{digits}g}"


def summary_rows(rows: list[dict]) -> list[list[str]]:
    """The cells of the experimental path's table, one row per level and noise.

    Parameters
    ----------
    rows : list of dict
        ``summary["rows"]`` of :func:`poles_stage` (SI: ξ in s).

    Returns
    -------
    list of list of str
        One list of :data:`SUMMARY_HEADER`'s length per row (ratios are dimensionless).
    """
    out = []
    for r in rows:
        if "skipped" in r:
            out.append([str(r["dataset"]), "–", str(r["n_true_in_band"]), str(r["n_visible"]),
                        f"skipped: {r['skipped']}", "", "", "", "", ""])
            continue
        xt = r.get("xi_hat_true_poles_s")
        out.append([
            str(r["dataset"]), f"{100 * r['noise']:g} %", str(r["n_true_in_band"]),
            str(r["n_visible"]), f"{r['recovered']} ({100 * r['recovered_fraction']:.0f} %)",
            str(r["spurious_visible"]), f"{_g(r['coverage68'], 2)} / {_g(r['coverage95'], 2)}",
            _g(r.get("xi_hat_over_xi")), _g(None if xt is None else xt / r["xi_s"]),
            _g(r.get("dos_ks_visible"), 2)])
    return out


def poles_stage(out: Path, packing_dir: Path, levels: list[dict], *, damping: str,
                noise: list[float], n_freq: int, seed: int, progress: bool = False
                ) -> dict[str, Any]:
    """Run the pole path for every level and noise (module docstring).

    Parameters
    ----------
    out : Path
        Folder to create (``poles_path`` of the validation folder).
    packing_dir : Path
        The settled packing.
    levels : list of dict
        ``dataset`` and ``xi`` (s) of each damping level.
    damping : {"eq22", "proportional"}
        Damping law of B.
    noise : list of float
        Noise levels eps (fractions of |M̃|).
    n_freq : int
        Frequencies of the grid (0.02 to 1.1 × the largest undamped frequency).
    seed : int
        Seed of the noise.
    progress : bool
        Progress bars.

    Returns
    -------
    dict
        The summary (also written as ``summary.json``).
    """
    out.mkdir(parents=True, exist_ok=True)
    pk = Packing.load(packing_dir)
    K = stiffness_matrix(pk.contacts, pk.n)
    B = damping_matrix(pk.contacts, pk.n, law=damping)
    m = np.repeat(pk.masses, 3)
    wmax = float(np.sqrt(abs(scipy.linalg.eigh(K.toarray(), np.diag(m),
                                               eigvals_only=True)[-1])))
    w = np.linspace(0.02 * wmax, 1.1 * wmax, int(n_freq))
    rng = np.random.default_rng(seed)
    rows = []
    for lev in tqdm(levels, desc="pole path", disable=not progress, leave=False):
        xi = float(lev["xi"])
        tp = effective_mass_poles(K, B, pk.masses, xi)
        inb = (np.abs(tp.poles) >= w[0]) & (np.abs(tp.poles) <= w[-1])
        vis = inb & (np.abs(tp.modal_mass) >= VISIBLE * tp.grain_mass)
        base = {"dataset": lev["dataset"], "xi_s": xi, "n_true_in_band": int(inb.sum()),
                "n_visible": int(vis.sum()), "n_modes": int(3 * pk.n)}
        if inb.sum() > MAX_POLES:
            rows.append({**base, "skipped": f"{int(inb.sum())} true poles in the band "
                                            f"(more than {MAX_POLES})"})
            continue
        clean = effective_mass(K, B, pk.masses, w, xi).mass
        for eps in noise:
            s = eps * np.abs(clean) / np.sqrt(2)
            data = clean + s * (rng.normal(size=w.size) + 1j * rng.normal(size=w.size))
            spec = spectrum_from_arrays(w, data, sigma=s, name=f"{lev['dataset']}_noise{eps:g}",
                                        unit="kHz", quantity="f", grain_mass=tp.grain_mass)
            res = extract_poles(spec)
            tab = res.table()
            got = (tab["re"] + 1j * tab["im"]).to_numpy()
            of_t, of_f = match_poles(got, tp.poles, rtol=0.01)
            rec = vis & (of_t >= 0)
            idx = of_t[rec]
            z = np.abs(np.r_[(got[idx].real - tp.poles[rec].real) / tab["re_err"].to_numpy()[idx],
                             (got[idx].imag - tp.poles[rec].imag) / tab["im_err"].to_numpy()[idx]])
            big = np.abs(tab["modal_mass"].to_numpy()) >= VISIBLE * tp.grain_mass
            row = {**base, "noise": eps, "n_found": int(got.size),
                   "recovered": int(rec.sum()),
                   "recovered_fraction": float(rec.sum() / max(vis.sum(), 1)),
                   "spurious_visible": int(np.count_nonzero(big & (of_f < 0))),
                   "spurious_any": int(np.count_nonzero(of_f < 0)),
                   "coverage68": float(np.mean(z < 1)) if z.size else None,
                   "coverage95": float(np.mean(z < 1.96)) if z.size else None,
                   "time_s": res.timing.get("total")}
            file = f"poles_{lev['dataset']}_noise{eps:g}.csv".replace("/", "_")
            write_text(out / file, poles_csv([res], display_units([spec])))
            row["file"] = file
            if idx.size >= 3:
                fm = modes_from_array(got[idx], sigma_re=tab["re_err"].to_numpy()[idx],
                                      sigma_im=tab["im_err"].to_numpy()[idx])
                tm = modes_from_array(tp.poles[rec], sigma_re=tab["re_err"].to_numpy()[idx],
                                      sigma_im=tab["im_err"].to_numpy()[idx])  # same weights
                try:
                    af = analyze(fm, estimator="wls", n_boot=0)
                    at = analyze(tm, estimator="wls", n_boot=0)
                    xf, xt = af.datasets["0"].xi, at.datasets["0"].xi
                    row.update({"xi_hat_s": xf.value, "xi_hat_err_s": xf.stderr,
                                "xi_hat_true_poles_s": xt.value,
                                "xi_hat_over_xi": xf.value / xi})
                    o_f = af.table["omega0"].to_numpy(dtype=float)
                    o_t = at.table["omega0"].to_numpy(dtype=float)
                    row["dos_ks_visible"] = _ks(o_f[np.isfinite(o_f)], o_t[np.isfinite(o_t)])
                except Exception as exc:  # noqa: BLE001 - recorded, the run goes on
                    row["inversion_error"] = f"{type(exc).__name__}: {exc}"
            rows.append(row)
    summary = {"what": "M~(omega) with complex Gaussian noise eps*|M~| -> granular-dos poles "
                       "-> inversion of the recovered poles",
               "visible": f"|modal mass| >= {VISIBLE} x grain mass",
               "recovered": "within 1 % of |omega_p|",
               "grid_rad_s": [float(w[0]), float(w[-1]), int(w.size)], "rows": rows}
    write_text(out / "summary.json", json.dumps(summary, indent=1) + "\n")
    lines = ["# The experimental path: M̃(ω) with noise → poles → inversion", "",
             f"Visible: {summary['visible']}; recovered: {summary['recovered']}.", "",
             "| " + " | ".join(SUMMARY_HEADER) + " |",
             "|" + "---|" * len(SUMMARY_HEADER)]
    lines += ["|" + "".join(f" {c} |" if c else " |" for c in cells)
              for cells in summary_rows(rows)]
    write_text(out / "summary.md", "\n".join(lines) + "\n")
    return summary
