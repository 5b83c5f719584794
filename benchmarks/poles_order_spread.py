"""Coverage of the poles' σ with and without the model-order σ (issue 12).

Two exact rational spectra with complex Gaussian noise of known σ, seeded
replicas through ``extract_poles`` (σ given), the 68 %/95 % coverage of the
strong poles' errors by σ_fit (the covariance) and by σ_total =
√(σ_fit² + σ_model²) (:mod:`invert.poles.systematic`):

* ``weak``: 20 poles, 5 of modal mass 0.3 and 15 of 0.003 one to three
  half-widths from them, 2000 frequencies, 1 % noise (the slow test of
  ``tests/test_poles_coverage.py``);
* ``clean``: two pairs 1.5 half-widths apart and an isolated one, 400
  frequencies, 2 % noise (its fast test).

Run: ``python benchmarks/poles_order_spread.py --replicas 15``.
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from invert.poles import PoleModel, extract_poles, spectrum_from_arrays  # noqa: E402
from invert.poles.extract import _weights  # noqa: E402
from invert.poles.systematic import order_spread  # noqa: E402

CONFIGS = {"+1+2 snr25": ((1, 2), 25.0), "+1..+4 snr25": ((1, 2, 3, 4), 25.0),
           "+2..+4 snr25": ((2, 3, 4), 25.0), "+1..+3 snr25": ((1, 2, 3), 25.0),
           "+2+3 snr25": ((2, 3), 25.0),
           "+1+2 snr4": ((1, 2), 4.0), "+1..+4 snr4": ((1, 2, 3, 4), 4.0),
           "+1+2 snr1": ((1, 2), 1.0)}


def weak_case(rng):
    re = np.sort(rng.uniform(1e3, 5e3, 20))
    p = re - 1j * 0.01 * re
    m = np.where(np.arange(20) % 4 == 0, 0.3, 0.003)
    truth = PoleModel(p, -m * p ** 2 / (2 * re), 0.1)
    return truth, np.linspace(800.0, 5200.0, 2000), 0.01, np.nonzero(m > 0.1)[0]


def clean_case(rng):
    re = np.array([2.0e3, 2.06e3, 3.0e3])
    p = re - 1j * 0.02 * re
    m = np.array([0.3, 0.2, 0.4])
    truth = PoleModel(p, -m * p ** 2 / (2 * re) * (1 + 0.1j), 0.1)
    return truth, np.linspace(1.5e3, 3.6e3, 400), 0.02, np.arange(3)


def run(case: str, replicas: int, seed: int):
    rng = np.random.default_rng(seed)
    truth, w, eps, strong = (weak_case if case == "weak" else clean_case)(rng)
    h0 = truth(w)
    s = eps * np.abs(h0) / np.sqrt(2)
    zf, zt = [], []
    zc = {k: [] for k in CONFIGS}
    raw = []  # (true error, sigma_fit re/im, deviations, their sigma_fit, deltas)
    t0 = time.perf_counter()
    for _ in range(replicas):
        h = h0 + s * (rng.normal(size=w.size) + 1j * rng.normal(size=w.size))
        spec = spectrum_from_arrays(w, h, sigma=s)
        res = extract_poles(spec)
        tab = res.table()
        wt, given = _weights(spec)
        conf = {k: order_spread(res.model, res.chosen_order, w, h, wt, sigma_given=given,
                                band=spec.band, sigma_re=s, sigma_im=s, deltas=dl, snr_min=sn)
                for k, (dl, sn) in CONFIGS.items()}
        got = (tab["re"] + 1j * tab["im"]).to_numpy()
        for j in strong:
            p = truth.poles[j]
            i = int(np.argmin(np.abs(got - p)))
            if abs(got[i] - p) > 0.01 * abs(p):
                continue
            d = got[i] - p
            r = tab.iloc[i]
            zf += [d.real / r["re_err_fit"], d.imag / r["im_err_fit"]]
            zt += [d.real / r["re_err"], d.imag / r["im_err"]]
            sp = res.spread
            ii = int(np.nonzero(res.physical)[0][i])
            for k, c in conf.items():
                zc[k] += [d.real / np.hypot(r["re_err_fit"], c.sigma_re[ii]),
                          d.imag / np.hypot(r["im_err_fit"], c.sigma_im[ii])]
            raw.append((d, r["re_err_fit"], r["im_err_fit"], sp.deviation[:, ii],
                        sp.sigma_fit[:, ii], np.array(sp.orders) - res.chosen_order))
    zf, zt = np.abs(zf), np.abs(zt)
    n = zf.size // 2
    sd68 = np.sqrt(0.6827 * 0.3173 / max(n, 1))
    sd95 = np.sqrt(0.9545 * 0.0455 / max(n, 1))
    print(f"{case}: {replicas} replicas, {zf.size} z values, {time.perf_counter() - t0:.0f} s; "
          f"band (3 sd, n_eff {n}) 68 %: {0.6827 - 3 * sd68:.2f}-{0.6827 + 3 * sd68:.2f}, "
          f"95 %: {0.9545 - 3 * sd95:.2f}-{min(0.9545 + 3 * sd95, 1):.2f}")
    print(f"  sigma_fit   covers {np.mean(zf < 1):.2f} / {np.mean(zf < 1.96):.2f}, "
          f"rms z {np.sqrt(np.mean(zf ** 2)):.2f}")
    print(f"  sigma_total covers {np.mean(zt < 1):.2f} / {np.mean(zt < 1.96):.2f}, "
          f"rms z {np.sqrt(np.mean(zt ** 2)):.2f}", flush=True)
    variants(raw)
    for name, z in zc.items():
        print(f"  config {name:13s} covers {_cov(z)}", flush=True)


def _cov(z):
    z = np.abs(np.asarray(z))
    return f"{np.mean(z < 1):.2f} / {np.mean(z < 1.96):.2f}, rms z {np.sqrt(np.mean(z ** 2)):.2f}"


def variants(raw):
    """Other ways of turning the deviations into σ_model (experiment)."""
    out = {}
    for name in ("all", "up", "hausman", "hausman_up", "max"):
        z = []
        for d, fre, fim, dev, sig, dl in raw:
            sel = ~np.isnan(dev)
            if name.endswith("up"):
                sel &= dl > 0
            dv, sg = dev[sel], sig[sel]
            tot = []
            for comp, f0, c in ((dv.real, fre, 0), (dv.imag, fim, 1)):
                if not comp.size:
                    tot.append(f0)
                    continue
                if name.startswith("hausman"):
                    ex = comp ** 2 - np.abs(sg[:, c] ** 2 - f0 ** 2)
                    m2 = max(float(np.mean(ex)), 0.0)
                elif name == "max":
                    m2 = float(np.max(comp ** 2))
                else:
                    m2 = float(np.mean(comp ** 2))
                tot.append(np.sqrt(f0 ** 2 + m2))
            z += [d.real / tot[0], d.imag / tot[1]]
        out[name] = _cov(z)
        print(f"  variant {name:11s} covers {out[name]}", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", default="weak,clean")
    ap.add_argument("--replicas", type=int, default=15)
    ap.add_argument("--seed", type=int, default=5)
    a = ap.parse_args()
    for c in a.case.split(","):
        run(c, a.replicas, a.seed)


if __name__ == "__main__":
    main()
