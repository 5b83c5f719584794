"""Poles of a simulated effective-mass spectrum: granular-dos poles against two peers.

The same noisy spectra M̃(ω) (the simulator's direct solves, complex Gaussian
noise of 0.1 %, 1 %, 5 % of |M̃| per point, σ known) go through

* ``invert.poles.extract_poles`` (vector fitting + order by AICc + clean-up +
  lmfit refinement with covariance),
* sdypy-EMA's LSCF (``sdypy.EMA.Model(...).get_poles("lscf")``), the poles of
  its polynomial at the same model order (number of pole pairs),
* scikit-rf's vector fitting (``skrf.vectorFitting.VectorFitting``), the same
  number of complex pole pairs,

and each is scored against the true poles (dense eigenproblem of Eq. 23,
``simulate.spectrum.effmass_poles``): the fraction of visible poles recovered (visible:
|modal mass| ≥ ``--visible`` × grain mass; recovered: within 1 % of |ω_p|), the
median relative error of the recovered poles, the spurious poles (in the band,
matching no true pole within 1 %, of any modal mass), and the wall/CPU time.
Only ours gives σ; its 68 %/95 % coverage is reported too, of the total σ
(fit covariance and model order) and, in brackets, of the covariance's alone.

Benchmark-only dependencies: ``pip install "granular-dos[bench]"`` (sdypy-ema,
scikit-rf). Run: ``python benchmarks/bench_poles.py`` (paper packing) or
``--packing DIR`` for another ``packing.npz``. ``--repeat R`` runs every method R times
on each noisy spectrum (ours and the peers in turn, side by side) and reports the median
wall/CPU times with their range, and the median and range of the per-repetition CPU ratio
ours / scikit-rf (the results themselves do not change between repetitions).
"""

from __future__ import annotations

import argparse
import os
import platform
import time
import warnings
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402


def truth_and_spectrum(packing: Path, xi_2pi_ms: float, fmin: float, fmax: float, n: int):
    from simulate.packing.result import Packing
    from simulate.spectrum.effective_mass import effective_mass
    from simulate.spectrum.effmass_poles import effective_mass_poles
    from simulate.spectrum.matrices import damping_matrix, stiffness_matrix

    pk = Packing.load(packing)
    K = stiffness_matrix(pk.contacts, pk.n)
    B = damping_matrix(pk.contacts, pk.n)
    xi = xi_2pi_ms * 1e-3 / (2 * np.pi)
    w = 2 * np.pi * np.linspace(fmin, fmax, n) * 1e3
    t = time.perf_counter()
    em = effective_mass(K, B, pk.masses, w, xi)
    t_em = time.perf_counter() - t
    t = time.perf_counter()
    tp = effective_mass_poles(K, B, pk.masses, xi)
    t_tp = time.perf_counter() - t
    return w, em.mass, tp, xi, pk.n, t_em, t_tp


def score(found: np.ndarray, tp, band, visible_frac: float):
    from simulate.spectrum.effmass_poles import match_poles

    lo, hi = band
    inb = (np.abs(tp.poles) >= lo) & (np.abs(tp.poles) <= hi)
    vis = inb & (np.abs(tp.modal_mass) >= visible_frac * tp.grain_mass)
    f = found[(np.abs(found) >= lo) & (np.abs(found) <= hi)]
    of_t, of_f = match_poles(f, tp.poles, rtol=0.01)
    rec = vis & (of_t >= 0)
    err = np.abs(f[of_t[rec]] - tp.poles[rec]) / np.abs(tp.poles[rec])
    return {"visible": int(vis.sum()), "recovered": int(rec.sum()),
            "fraction": rec.sum() / max(vis.sum(), 1),
            "median_err": float(np.median(err)) if err.size else float("nan"),
            "max_err": float(np.max(err)) if err.size else float("nan"),
            "spurious": int(np.count_nonzero(of_f < 0)), "found": int(f.size),
            "of_t": of_t, "f": f, "rec": rec}


def ours(w, data, sigma, grain, max_pairs):
    from invert.poles import extract_poles, spectrum_from_arrays

    spec = spectrum_from_arrays(w, data, sigma=sigma, grain_mass=grain)
    t, c = time.perf_counter(), time.process_time()
    res = extract_poles(spec, max_pairs=max_pairs)
    return res, time.perf_counter() - t, time.process_time() - c


def lscf(w, data, order):
    import sdypy.EMA as EMA

    f = w / (2 * np.pi)
    t, c = time.perf_counter(), time.process_time()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        m = EMA.Model(frf=np.conj(data)[None, :], freq=f, lower=f[0], upper=f[-1],
                      pol_order_high=order, frf_form="accelerance")
        m.get_poles(method="lscf", show_progress=False)
    s = np.asarray(m.all_poles[order - 1])
    p = 1j * s                                       # e^{+iωt} data: ω = i s
    p = p[(p.real > 0) & (p.imag < 0)]
    return p, time.perf_counter() - t, time.process_time() - c


def skrf_vf(w, data, order):
    import skrf
    from skrf.vectorFitting import VectorFitting

    f = w / (2 * np.pi)
    nw = skrf.Network(frequency=skrf.Frequency.from_f(f, unit="hz"),
                      s=np.conj(data).reshape(-1, 1, 1))
    t, c = time.perf_counter(), time.process_time()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        vf = VectorFitting(nw)
        vf.vector_fit(n_poles_real=0, n_poles_cmplx=order, enforce_dc=False)
    s = np.asarray(vf.poles)
    s = np.concatenate([s, np.conj(s[s.imag != 0])])
    p = 1j * s
    p = p[(p.real > 0) & (p.imag < 0) | (np.abs(p.real) < 1e-9 * np.abs(p))]
    return p, time.perf_counter() - t, time.process_time() - c


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--packing", default="sample_data/paper")
    ap.add_argument("--xi-2pi-ms", type=float, default=0.08)
    ap.add_argument("--fmin", type=float, default=0.2, help="kHz")
    ap.add_argument("--fmax", type=float, default=1.6, help="kHz")
    ap.add_argument("--n-freq", type=int, default=3000)
    ap.add_argument("--noise", default="0.001,0.01,0.05")
    ap.add_argument("--visible", type=float, default=0.005)
    ap.add_argument("--max-pairs", type=int, default=None)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--repeat", type=int, default=1, metavar="R",
                    help="run each method R times per level; median times and their range")
    ap.add_argument("--perturb", type=float, default=0.0, metavar="EPS",
                    help="multiply each noisy spectrum by (1 + EPS N(0, 1)) (e.g. 1e-15: how "
                         "far rounding alone moves the results)")
    ap.add_argument("--perturb-seed", type=int, default=1, metavar="S",
                    help="seed of the --perturb factors (one draw, the same at every level)")
    ap.add_argument("--cache", metavar="NPZ",
                    help="keep the clean spectrum and the truth in this file (read it when "
                         "it exists: the same --packing/--xi-2pi-ms/--fmin/--fmax/--n-freq)")
    a = ap.parse_args()
    if a.repeat < 1:
        ap.error("--repeat must be >= 1")
    from simulate.spectrum.effmass_poles import TruePoles

    if a.cache and Path(a.cache).exists():
        d = np.load(a.cache)
        w, clean = d["w"], d["clean"]
        tp = TruePoles(d["poles"], d["residues"], d["mm"], float(d["grain"]))
        n, t_em, t_tp = int(d["n"]), float("nan"), float("nan")
    else:
        w, clean, tp, xi, n, t_em, t_tp = truth_and_spectrum(Path(a.packing), a.xi_2pi_ms,
                                                             a.fmin, a.fmax, a.n_freq)
        if a.cache:
            np.savez(a.cache, w=w, clean=clean, poles=tp.poles, residues=tp.residues,
                     mm=tp.modal_mass, grain=tp.grain_mass, n=n)
    band = (w[0], w[-1])
    inb = (np.abs(tp.poles) >= band[0]) & (np.abs(tp.poles) <= band[1])
    print(f"packing {a.packing}: {n} spheres, 2 pi xi = {a.xi_2pi_ms} ms, band "
          f"{a.fmin}-{a.fmax} kHz, {a.n_freq} frequencies; {inb.sum()} true poles in the band, "
          f"{np.sum(inb & (np.abs(tp.modal_mass) >= a.visible * tp.grain_mass))} visible "
          f"(|m| >= {a.visible:g} M_grains); zeta in band "
          f"{np.min(-tp.poles[inb].imag / np.abs(tp.poles[inb])):.3g}-"
          f"{np.max(-tp.poles[inb].imag / np.abs(tp.poles[inb])):.3g}; "
          f"M~ {t_em:.1f} s, truth {t_tp:.1f} s", flush=True)
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"load {os.getloadavg()[0]:.1f}, OPENBLAS_NUM_THREADS="
          f"{os.environ.get('OPENBLAS_NUM_THREADS')}")
    rng = np.random.default_rng(a.seed)
    print("| noise | method | order (pairs) | recovered | median err | max err | spurious "
          "| found | wall s | CPU s | coverage 68/95 % |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for eps in (float(x) for x in a.noise.split(",")):
        s = eps * np.abs(clean) / np.sqrt(2)
        data = clean + s * (rng.normal(size=w.size) + 1j * rng.normal(size=w.size))
        if a.perturb:
            data = data * (1 + a.perturb * np.random.default_rng(a.perturb_seed).normal(
                size=w.size))
        times: dict[str, list] = {}
        peers: dict[str, tuple] = {}
        for _ in range(a.repeat):
            res, tw, tc = ours(w, data, s, tp.grain_mass, a.max_pairs)
            times.setdefault("ours", []).append((tw, tc))
            order = res.chosen_order
            for name, fn in (("sdypy-EMA LSCF", lscf), ("scikit-rf VectorFitting", skrf_vf)):
                try:
                    pp, tw2, tc2 = fn(w, data, order)
                    peers[name] = pp
                    times.setdefault(name, []).append((tw2, tc2))
                except Exception as exc:  # noqa: BLE001 - a peer failing is a result
                    print(f"{name} failed: {type(exc).__name__}: {exc}")
        tab = res.table()
        p = (tab["re"] + 1j * tab["im"]).to_numpy()
        sc = score(p, tp, band, a.visible)
        # coverage of ours on the recovered visible poles
        keep = (np.abs(p) >= band[0]) & (np.abs(p) <= band[1])
        idx = sc["of_t"][sc["rec"]]
        cov = []
        for suffix in ("", "_fit"):   # total σ, and the fit covariance's alone
            re_err = tab["re_err" + suffix].to_numpy()[keep]
            im_err = tab["im_err" + suffix].to_numpy()[keep]
            z = np.abs(np.r_[(sc["f"][idx].real - tp.poles[sc["rec"]].real) / re_err[idx],
                             (sc["f"][idx].imag - tp.poles[sc["rec"]].imag) / im_err[idx]])
            cov.append(f"{np.mean(z < 1):.2f} / {np.mean(z < 1.96):.2f}")
        rows = [("granular-dos poles", sc, times["ours"], f"{cov[0]} (σ_fit {cov[1]})")]
        for name, pp in peers.items():
            rows.append((name, score(pp, tp, band, a.visible), times[name], "–"))
        for name, r, tt, cov in rows:
            print(f"| {100 * eps:g} % | {name} | {order} | {r['recovered']}/{r['visible']} "
                  f"({100 * r['fraction']:.0f} %) | {r['median_err']:.2g} | {r['max_err']:.2g} "
                  f"| {r['spurious']} | {r['found']} | {_median_range([t[0] for t in tt])} "
                  f"| {_median_range([t[1] for t in tt])} | {cov} |", flush=True)
        sk = times.get("scikit-rf VectorFitting", [])
        if len(sk) == len(times["ours"]):
            ratio = [o[1] / k[1] for o, k in zip(times["ours"], sk, strict=True)]
            print(f"CPU ours / scikit-rf at {100 * eps:g} %: {_median_range(ratio)} "
                  f"({len(ratio)} repetitions, load {os.getloadavg()[0]:.1f})", flush=True)


def _median_range(v) -> str:
    """``median`` of the values, with ``(min–max)`` when there are several."""
    v = np.asarray(v, dtype=float)
    if v.size == 1:
        return f"{v[0]:.2f}"
    return f"{np.median(v):.2f} ({v.min():.2f}–{v.max():.2f})"

if __name__ == "__main__":
    main()
