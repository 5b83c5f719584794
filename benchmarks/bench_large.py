"""Large-N spectra (issue 16): KPM DOS vs dense eigh, one shift-invert window vs dense eig,
and the error of the first-order fast path (Eqs. 9, 14) against ξ.

Every measurement runs in a fresh child process (``--one``) so that its peak
memory is its own: ``tracemalloc`` peak (numpy/scipy allocations made through
Python's allocator, incl. LAPACK work arrays that numpy owns) and the child's
``ru_maxrss`` (all memory, incl. SuperLU's and OpenBLAS's own mallocs). The
two routes of one N run one after the other in the same invocation, so their
ratio is taken under the same load; the load average is printed.

Networks: N = 314 is the settled packing of ``sample_data/paper``; other N are
synthetic contact networks (:func:`simulate.spectrum.matrices.random_network`: jittered
fcc, contacts within 1.15 diameters, Hertz-like stiffness, walls and floor)
with ~12 contacts per sphere, about twice a settled packing's, so the matvec
and LU costs are upper estimates of a packing's; ``--packing DIR`` uses a
settled packing instead.

    python benchmarks/bench_large.py --sizes 314,1000,3000 --kpm-sizes 10000,30000

``--lu-sizes`` repeats the KPM at those N with the zero-mode search forced to the
sparse LU (``zero_method="lu"``) for the side-by-side ratio with the default
(AMG-preconditioned LOBPCG above ``AMG_MIN_DOFS``); ``--colamd-sizes`` repeats the
window with SuperLU's default COLAMD ordering instead of ``LU_OPTIONS``; ``--mmd-sizes``
repeats it with SuperLU's minimum degree (``--lu-ordering mmd``) beside the window's own
``--lu-ordering`` (default ``auto``: METIS nested dissection when pymetis is installed).
The window's time includes computing its ordering (once per band in ``band_roots``).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent


def _network(n: int, packing: str | None):
    from simulate.spectrum.matrices import damping_matrix, random_network, stiffness_matrix

    dirs = {314: str(ROOT / "sample_data" / "paper")}
    for d in (packing or "").split(","):
        if d.strip():
            dirs[int(json.loads((Path(d) / "packing.json").read_text())["n_spheres"])] = d
    if n in dirs:
        from simulate.packing.result import Packing

        pk = Packing.load(dirs[n])
        c, m, src = pk.contacts, pk.masses, f"settled packing {Path(dirs[n]).name}"
    elif n <= 3000:
        c, m, _ = random_network(n, seed=1)
        src = "synthetic random_network (seed 1)"
    else:
        c, m = _synthetic(n, seed=1)
        src = "synthetic fcc network, KD-tree (seed 1)"
    n = m.size
    return c, m, stiffness_matrix(c, n), damping_matrix(c, n), src


def _synthetic(n: int, seed: int = 1, radius: float = 1e-3, k_scale: float = 1e5):
    """random_network's construction in O(N log N) (KD-tree, no periodic image), for N > 3000."""
    from scipy.spatial import cKDTree

    from simulate.model.contacts import Contacts

    rng = np.random.default_rng(seed)
    d = 2 * radius
    a = d * np.sqrt(2.0)
    basis = np.array([[0, 0, 0], [0.5, 0.5, 0], [0.5, 0, 0.5], [0, 0.5, 0.5]]) * a
    nc = max(1, int(round((n / 4) ** (1 / 3))))
    nz = int(np.ceil(n / (4 * nc * nc)))
    cells = np.stack(np.meshgrid(np.arange(nc), np.arange(nc), np.arange(nz), indexing="ij"),
                     axis=-1).reshape(-1, 3)
    sites = (cells[:, None, :] * a + basis[None]).reshape(-1, 3)
    sites = sites[np.lexsort((sites[:, 1], sites[:, 0], sites[:, 2]))][:n]
    pos = sites + radius + rng.normal(0, 0.02 * radius, sites.shape)
    pairs = cKDTree(pos).query_pairs(1.15 * d, output_type="ndarray")
    ii, jj = pairs[:, 0], pairs[:, 1]
    dv = pos[jj] - pos[ii]
    dist = np.linalg.norm(dv, axis=1)
    lists = [(ii, jj, dv / dist[:, None], dist)]
    for code, axis, sgn, sel in ((-1, 2, -1.0, pos[:, 2] < pos[:, 2].min() + 0.25 * a),
                                 (-2, 0, -1.0, pos[:, 0] < pos[:, 0].min() + 0.25 * a),
                                 (-3, 0, 1.0, pos[:, 0] > pos[:, 0].max() - 0.25 * a)):
        idx = np.flatnonzero(sel)
        nrm = np.zeros((idx.size, 3))
        nrm[:, axis] = sgn
        lists.append((idx, np.full(idx.size, code), nrm, np.full(idx.size, radius)))
    i = np.concatenate([x[0] for x in lists]).astype(np.int64)
    j = np.concatenate([x[1] for x in lists]).astype(np.int64)
    normal = np.concatenate([x[2] for x in lists])
    distance = np.concatenate([x[3] for x in lists]).astype(float)
    overlap = 1e-3 * radius * rng.lognormal(0.0, 0.8, i.size)
    stiff = k_scale * np.sqrt(overlap / (1e-3 * radius))
    c = Contacts(i=i, j=j, normal=normal, overlap=overlap, force=(2 / 3) * stiff * overlap,
                 stiffness=stiff, distance=distance)
    return c, np.full(n, 7800.0 * 4 / 3 * np.pi * radius ** 3)


def one(kind: str, n: int, args) -> dict:
    """One measurement in this (fresh) process."""
    from simulate.spectrum import damped_windows
    from simulate.spectrum.damped_windows import WindowTask, locus, solve_window
    from simulate.spectrum.matrices import mass_normalise
    from simulate.spectrum.ordering import choose_ordering
    from simulate.spectrum.solvers import DampedSolver, isolated_dofs, undamped
    from simulate.spectrum.stochastic_dos import kpm_dos

    c, m, K, B, src = _network(n, args.packing)
    xi = args.xi_2pi_ms * 1e-3 / (2 * np.pi)
    out = {"kind": kind, "N": int(m.size), "dof": int(3 * m.size), "network": src,
           "nnz_K": int(K.nnz)}
    tracemalloc.start()
    t0, c0 = time.perf_counter(), time.process_time()
    if kind in ("kpm", "kpmlu"):
        est = kpm_dos(K, m, B=B, n_moments=args.moments, n_vectors=args.vectors, seed=0,
                      zero_method="lu" if kind == "kpmlu" else "auto")
        out.update(zero=est.zero_modes.count, bound=est.error_bound(), n_modes=est.n_modes,
                   trunc=est.truncation_error, stderr=float(est.stderr.max()),
                   zero_method=est.summary()["zero_method"])
        np.savez(args.tmp / f"{kind}_{n}.npz", omega=est.omega, cum=est.cumulative)
    elif kind == "eigh":
        u = undamped(K, m, B=B)
        np.save(args.tmp / f"eigh_{n}.npy", u.omega0[u.nonzero])
        out.update(zero=u.zero_modes.count)
    elif kind in ("window", "windowcolamd", "windowmmd", "eig"):
        Kt, Bt = mass_normalise(K, m), mass_normalise(B, m)
        act = np.flatnonzero(~isolated_dofs(Kt, Bt))
        w_mid = float(np.sqrt(0.25 * np.abs(Kt).sum(axis=1).max()))      # ≈ mid-spectrum
        shift = complex(locus(np.array([w_mid]), xi)[0])
        if kind in ("window", "windowcolamd", "windowmmd"):
            method = args.lu_ordering if kind == "window" else "mmd"
            if kind == "windowcolamd":
                damped_windows.LU_OPTIONS = {"permc_spec": "COLAMD"}
            Ka, Ba = Kt[act][:, act], Bt[act][:, act]
            c1 = time.process_time()
            order = choose_ordering(Ka + Ba, groups=act // 3, method=method)
            out["ordering_cpu_s"] = time.process_time() - c1
            r = solve_window(WindowTask(Kt=Ka, Bt=Ba, xi=xi, shift=shift, k=args.window_k,
                                        ordering=order))
            np.save(args.tmp / f"{kind}_{n}.npy", r.omega)
            out.update(k=args.window_k, radius=r.radius, berr=float(r.backward_error.max()),
                       ordering=r.ordering if kind != "windowcolamd" else "colamd",
                       lu_nnz=r.lu_nnz, fill_ratio=r.lu_nnz / (Ka + Ba).nnz)
        else:
            spec = DampedSolver.from_matrices(K, B, m).solve(xi)
            np.save(args.tmp / f"eig_{n}.npy", spec.omega)
    out["wall_s"] = time.perf_counter() - t0
    out["cpu_s"] = time.process_time() - c0
    out["traced_peak_MB"] = tracemalloc.get_traced_memory()[1] / 2 ** 20
    tracemalloc.stop()
    out["maxrss_MB"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return out


def run_child(kind, n, args) -> dict:
    cmd = [sys.executable, __file__, "--one", kind, str(n), "--tmp", str(args.tmp),
           "--moments", str(args.moments), "--vectors", str(args.vectors),
           "--window-k", str(args.window_k), "--xi-2pi-ms", str(args.xi_2pi_ms),
           "--lu-ordering", args.lu_ordering]
    if args.packing:
        cmd += ["--packing", args.packing]
    env = {**os.environ, "PYTHONPATH": str(ROOT), "OPENBLAS_NUM_THREADS": str(args.threads)}
    try:
        res = subprocess.run(cmd, capture_output=True, text=True, env=env, check=False,
                             timeout=args.child_timeout)
    except subprocess.TimeoutExpired:
        return {"kind": kind, "N": n, "failed": True, "timeout_s": args.child_timeout}
    if res.returncode:
        sys.stderr.write(res.stderr[-2000:])
        return {"kind": kind, "N": n, "failed": True}
    return json.loads(res.stdout.strip().splitlines()[-1])


def fast_path_table(args) -> list[dict]:
    from simulate.spectrum.first_order import fast_path_error

    c, m, K, B, src = _network(314, None)
    tp = np.array([0.01, 0.02, 0.04, 0.1, 0.2, 0.4, 0.8])             # 2πξ in ms (Fig. 1)
    rows = []
    for form in ("eq14", "modal"):
        t = fast_path_error(K, B, m, tp * 1e-3 / (2 * np.pi), form=form).table()
        t.insert(0, "form", form)
        rows += t.to_dict("records")
    return rows


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sizes", default="314,1000,2000,3000",
                   help="N with KPM and dense eigh side by side")
    p.add_argument("--kpm-sizes", default="", help="N with KPM only")
    p.add_argument("--window-sizes", default="314,1000", help="N with window and dense eig")
    p.add_argument("--window-only-sizes", default="", help="N with the window only")
    p.add_argument("--lu-sizes", default="",
                   help="N where the KPM also runs with the zero-mode search forced to the LU")
    p.add_argument("--colamd-sizes", default="",
                   help="N where the window also runs with SuperLU's COLAMD ordering")
    p.add_argument("--mmd-sizes", default="",
                   help="N where the window also runs with SuperLU's minimum degree ordering")
    p.add_argument("--lu-ordering", default="auto", choices=["auto", "nd", "mmd"],
                   help="fill-reducing ordering of the window's LU (simulate.spectrum.ordering)")
    p.add_argument("--moments", type=int, default=256)
    p.add_argument("--vectors", type=int, default=16)
    p.add_argument("--window-k", type=int, default=40)
    p.add_argument("--xi-2pi-ms", type=float, default=0.04)
    p.add_argument("--threads", type=int, default=1, help="OPENBLAS_NUM_THREADS of the children")
    p.add_argument("--packing", default=None,
                   help="comma-separated settled packing folders, used for their own N")
    p.add_argument("--no-fast-path", action="store_true")
    p.add_argument("--child-timeout", type=float, default=1800.0,
                   help="wall seconds after which one measurement is stopped (reported failed)")
    p.add_argument("--json", type=Path, default=HERE / "results" / "bench_large.json")
    p.add_argument("--tmp", type=Path, default=Path("/tmp/bench_large"))
    p.add_argument("--one", nargs=2, metavar=("KIND", "N"), help=argparse.SUPPRESS)
    args = p.parse_args()
    args.tmp.mkdir(parents=True, exist_ok=True)
    if args.one:
        print(json.dumps(one(args.one[0], int(args.one[1]), args)))
        return 0
    def ints(s):
        return [int(float(x)) for x in s.split(",") if x.strip()]

    load = os.getloadavg()
    print(f"load average {load[0]:.1f} {load[1]:.1f} {load[2]:.1f}; OPENBLAS_NUM_THREADS="
          f"{args.threads}; {os.cpu_count()} cores; KPM {args.moments} moments, "
          f"{args.vectors} vectors; window k = {args.window_k}; 2πξ = {args.xi_2pi_ms} ms")
    results = {"load": load, "threads": args.threads, "undamped": [], "damped": []}
    print("\n| N | DOF | network | KPM wall s | KPM CPU s | KPM traced MB | KPM maxrss MB | "
          "eigh wall s | eigh CPU s | eigh traced MB | eigh maxrss MB | CPU ratio eigh/KPM | "
          "max CDF diff (modes) | stated bound | fraction |")
    print("|" + "---|" * 15)
    for n in ints(args.sizes) + ints(args.kpm_sizes):
        k = run_child("kpm", n, args)
        e = run_child("eigh", n, args) if n in ints(args.sizes) else None
        row = {"kpm": k, "eigh": e}
        if n in ints(args.lu_sizes):
            row["kpmlu"] = run_child("kpmlu", n, args)
        if e and not e.get("failed") and not k.get("failed"):
            d = np.load(args.tmp / f"kpm_{n}.npz")
            w = np.sort(np.load(args.tmp / f"eigh_{n}.npy"))
            pts = np.concatenate([d["omega"], w, w * (1 - 1e-12)])
            ks = float(np.max(np.abs(np.interp(pts, d["omega"], d["cum"])
                                     - np.searchsorted(w, pts, side="right"))))
            row["ks"] = ks
            print(f"| {k['N']} | {k['dof']} | {k['network'][:9]} | {k['wall_s']:.2f} | "
                  f"{k['cpu_s']:.2f} | {k['traced_peak_MB']:.0f} | {k['maxrss_MB']:.0f} | "
                  f"{e['wall_s']:.2f} | {e['cpu_s']:.2f} | {e['traced_peak_MB']:.0f} | "
                  f"{e['maxrss_MB']:.0f} | {e['cpu_s'] / k['cpu_s']:.1f} | {ks:.1f} | "
                  f"{k['bound']:.1f} | {ks / k['n_modes']:.4f} |", flush=True)
        elif not k.get("failed"):
            print(f"| {k['N']} | {k['dof']} | {k['network'][:9]} | {k['wall_s']:.2f} | "
                  f"{k['cpu_s']:.2f} | {k['traced_peak_MB']:.0f} | {k['maxrss_MB']:.0f} | — | — "
                  f"| — | — | — | — | {k['bound']:.1f} | — |", flush=True)
        results["undamped"].append(row)
        _save(args, results)
    print("\n| N | DOF | ordering | fill nnz(L+U) | window wall s | window CPU s | "
          "window traced MB | window maxrss MB | eig wall s | eig CPU s | eig traced MB | "
          "eig maxrss MB | CPU ratio eig/window | "
          "max rel. diff of the k roots | backward error |")
    print("|" + "---|" * 15)
    for n in ints(args.window_sizes) + ints(args.window_only_sizes):
        wv = run_child("window", n, args)
        e = run_child("eig", n, args) if n in ints(args.window_sizes) else None
        row = {"window": wv, "eig": e}
        if n in ints(args.colamd_sizes):
            row["windowcolamd"] = run_child("windowcolamd", n, args)
        if n in ints(args.mmd_sizes):
            row["windowmmd"] = run_child("windowmmd", n, args)
            if not row["windowmmd"].get("failed") and not wv.get("failed"):
                ro = np.load(args.tmp / f"window_{n}.npy")
                rm = np.load(args.tmp / f"windowmmd_{n}.npy")
                row["max_rel_vs_mmd"] = float(
                    (np.abs(ro[:, None] - rm[None, :]).min(axis=1) / np.abs(ro)).max())
        if e and not e.get("failed") and not wv.get("failed"):
            ro = np.load(args.tmp / f"window_{n}.npy")
            ref = np.load(args.tmp / f"eig_{n}.npy")
            d = np.abs(ro[:, None] - ref[None, :]).min(axis=1) / np.abs(ro)
            row["max_rel"] = float(d.max())
            print(f"| {wv['N']} | {wv['dof']} | {wv['ordering']} | {wv['lu_nnz']:.3g} | "
                  f"{wv['wall_s']:.2f} | {wv['cpu_s']:.2f} | "
                  f"{wv['traced_peak_MB']:.0f} | {wv['maxrss_MB']:.0f} | {e['wall_s']:.1f} | "
                  f"{e['cpu_s']:.1f} | {e['traced_peak_MB']:.0f} | {e['maxrss_MB']:.0f} | "
                  f"{e['cpu_s'] / wv['cpu_s']:.1f} | {d.max():.1e} | {wv['berr']:.1e} |",
                  flush=True)
        elif not wv.get("failed"):
            print(f"| {wv['N']} | {wv['dof']} | {wv['ordering']} | {wv['lu_nnz']:.3g} | "
                  f"{wv['wall_s']:.2f} | {wv['cpu_s']:.2f} | "
                  f"{wv['traced_peak_MB']:.0f} | {wv['maxrss_MB']:.0f} | — | — | — | — | — | — "
                  f"| {wv['berr']:.1e} |", flush=True)
        results["damped"].append(row)
        _save(args, results)
    if not args.no_fast_path:
        rows = fast_path_table(args)
        results["fast_path"] = rows
        print("\nFast path vs exact roots (sample_data/paper, B of Eq. 22):\n")
        print("| form | 2πξ (ms) | ξ·max ω0 | max rel. error | median rel. error |")
        print("|---|---|---|---|---|")
        for r in rows:
            print(f"| {r['form']} | {r['two_pi_xi_ms']:.3g} | {r['xi_max_omega0']:.3g} | "
                  f"{r['max_rel_error']:.2e} | {r['median_rel_error']:.2e} |")
    _comparisons(results)
    _save(args, results)
    return 0


def _save(args, results) -> None:
    from invert.common.files import write_text

    args.json.parent.mkdir(parents=True, exist_ok=True)
    write_text(args.json, json.dumps(results, indent=1, default=float) + "\n")


def growth_exponent(ns, ts) -> float:
    """Least-squares slope of log t against log N."""
    return float(np.polyfit(np.log(np.asarray(ns, float)), np.log(np.asarray(ts, float)), 1)[0])


def _row(label, r) -> str:
    if not r or r.get("failed"):
        why = f"stopped after {r['timeout_s']:.0f} s" if r and "timeout_s" in r else "failed"
        return f"{label} {why}"
    extra = f", {r['zero_method']}, {r['zero']} zero modes" if "zero_method" in r else ""
    if "lu_nnz" in r:
        extra = f", {r['ordering']}, fill {r['lu_nnz']:.3g} ({r['fill_ratio']:.1f} x nnz)"
    return (f"{label} CPU {r['cpu_s']:.1f} s, wall {r['wall_s']:.1f} s, traced "
            f"{r['traced_peak_MB']:.0f} MB, maxrss {r['maxrss_MB']:.0f} MB{extra}")


def _comparisons(results) -> None:
    """Side-by-side pairs (LU vs AMG zero search, COLAMD or MMD vs the window's own ordering)
    and the growth exponents of every column measured at two N or more."""
    for key, base, alt in (("undamped", "kpm", "kpmlu"), ("damped", "window", "windowcolamd"),
                           ("damped", "window", "windowmmd")):
        for row in results[key]:
            if alt in row:
                b, a = row[base], row[alt]
                line = f"N = {b.get('N')}: {_row(base, b)} | {_row(alt, a)}"
                if not b.get("failed") and not a.get("failed"):
                    line += f" | CPU ratio {alt}/{base} {a['cpu_s'] / b['cpu_s']:.1f}"
                    if "lu_nnz" in b:
                        line += (f", fill ratio {a['lu_nnz'] / b['lu_nnz']:.2f}, maxrss ratio "
                                 f"{a['maxrss_MB'] / b['maxrss_MB']:.2f}")
                    if "max_rel_vs_mmd" in row and alt == "windowmmd":
                        line += f", roots differ by <= {row['max_rel_vs_mmd']:.1e} (relative)"
                print(line)
    for key, cols in (("undamped", ("kpm", "kpmlu")),
                      ("damped", ("window", "windowmmd", "windowcolamd"))):
        for col in cols:
            ok = [row[col] for row in results[key] if row.get(col) and not row[col].get("failed")]
            if len(ok) < 2:
                continue
            ns = [r["N"] for r in ok]
            qs = ("cpu_s", "wall_s", "maxrss_MB", "traced_peak_MB") + (
                ("lu_nnz",) if all("lu_nnz" in r for r in ok) else ())
            ex = {q: growth_exponent(ns, [r[q] for r in ok]) for q in qs}
            results.setdefault("exponents", {})[col] = {"N": ns, **ex}
            fill = f", fill {ex['lu_nnz']:.2f}" if "lu_nnz" in ex else ""
            print(f"{col}: growth exponents over N = {ns}: CPU {ex['cpu_s']:.2f}, wall "
                  f"{ex['wall_s']:.2f}, maxrss {ex['maxrss_MB']:.2f}, traced "
                  f"{ex['traced_peak_MB']:.2f}{fill}")


if __name__ == "__main__":
    raise SystemExit(main())
