"""Benchmark: ξ estimators at heavy damping against the median-ξ_n baseline and the best ξ.

Runs ``granular-dos validate`` (Eq. 22 damping, the paper's six levels 2πξ =
0.0008, 0.008, 0.08, 0.4, 0.8, 1.6 ms, seed 1) on two geometries and prints,
per geometry, one table from ``validation.json`` → ``heavy_damping``
(:mod:`simulate.validation.heavy_damping`): per level the KS distance of the recovered
total DOS to the truth for every estimator of
``invert.analysis.ESTIMATOR_CHOICES``, the recommended one (``auto``), the
median-ξ_n baseline, the oracle (best single ξ), the oracle gap and the
largest pairwise KS of that level against the others (recommended ξ), then the
targets of the issue pass/fail:

* ``paper``: the committed packing of the paper's case, ``sample_data/paper``
  (314 glass spheres, R = 4 mm, 20 × 20 radii, about 3.4 diameters deep);
* ``paper-bk``: the same packing with B = K (Eq. 8): ξ̂ and every ω0 must be
  exact to 1e-8 at the same levels (nothing lost at the easy end);
* ``deep``: a deeper, wider bed, 1000 glass spheres, R = 4 mm, 104 × 104 mm
  (13 × 13 diameters), about 5.8 diameters deep, settled with seed 1 by
  ``granular-dos simulate packing --spheres 1000 --material glass --radius
  0.004 --width 0.104 --length 0.104 --seed 1`` (about 70 s; cached in
  ``--cache``, not committed). Its dense damped eigenproblem (6N = 6000) takes
  about a minute per level on an idle core.

Writes ``benchmarks/results/heavy_damping_<label>.json`` (the setup, timings and
the ``heavy_damping`` section of each run; a rerun with the same label replaces
the geometries it runs and keeps the others) and
``benchmarks/results/heavy_damping_<label>_<geometry>.png`` (the degradation
figure with the heavy-damping panels, drawn from the JSON).

Usage::

    python benchmarks/heavy_damping.py [--geometry paper paper-bk deep] [--label before]
        [--keep DIR] [--reuse DIR]

``--keep DIR`` keeps the validation folders (DIR/paper, DIR/paper-bk, DIR/deep);
``--reuse DIR`` inverts the CSVs of such a folder again with the code now (the
spectra do not depend on the estimators), without solving the spectra again.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))      # paper_figures.compact_png
RESULTS = ROOT / "benchmarks" / "results"
DEEP_PACKING = ["--spheres", "1000", "--material", "glass", "--radius", "0.004",
                "--width", "0.104", "--length", "0.104", "--seed", "1"]
LEVELS = ("0.0008", "0.008", "0.08", "0.4", "0.8", "1.6")
GEOMETRIES = ("paper", "paper-bk", "deep")


def deep_packing(cache: Path, quiet: bool) -> Path:
    """The 1000-sphere packing folder (settled into ``cache`` the first time)."""
    if (cache / "packing.npz").is_file() and (cache / "packing.json").is_file():
        return cache
    from simulate.cli import packing as cli_packing

    cache.parent.mkdir(parents=True, exist_ok=True)
    argv = [*DEEP_PACKING, "--out", str(cache), "--force"] + (["--quiet"] if quiet else [])
    t0 = time.perf_counter()
    rc = cli_packing.main(argv)
    if rc != 0:
        raise SystemExit(f"settling the deep packing failed (exit {rc})")
    print(f"settled {cache} in {time.perf_counter() - t0:.0f} s", file=sys.stderr)
    return cache


def run_validate(packing: Path, out: Path, n_boot: int, quiet: bool,
                 damping: str = "eq22") -> tuple[dict, float]:
    """``granular-dos validate PACKING`` (no figures); validation.json and the wall time."""
    from simulate.cli import validate

    argv = [str(packing), "--damping", damping, "--xi", *LEVELS, "--xi-form", "2pi-ms",
            "--seed", "1",
            "--n-boot", str(n_boot), "--no-figures", "--out", str(out), "--force"]
    if quiet:
        argv.append("--quiet")
    t0 = time.perf_counter()
    rc = validate.main(argv)
    wall = time.perf_counter() - t0
    if rc != 0:
        raise SystemExit(f"granular-dos validate {packing} failed (exit {rc})")
    return json.loads((out / "validation.json").read_text()), wall


def reinvert(run: Path, n_boot: int) -> tuple[dict, float]:
    """Invert a kept validation folder's CSVs again (no new spectrum): the numbers of
    ``validation.json`` this script uses, with the estimators of the code now."""
    import pandas as pd

    from invert.analysis import analyze
    from invert.common.jsonio import jsonable
    from simulate.validation import compare, pipeline
    from simulate.validation.heavy_damping import exact_numbers, heavy_damping_measures

    t0 = time.perf_counter()
    spec = run / "spectrum"
    old = json.loads((run / "validation.json").read_text())
    doc = json.loads((spec / "truth.json").read_text())
    modes, _, skipped = pipeline._read_inversion(spec, doc)
    an = analyze(modes, n_boot=n_boot, seed=1)
    truth = pd.read_csv(spec / "truth.csv")
    left = {d["dataset"] for d in skipped}
    comps = [compare.compare_dataset(an.datasets[e["dataset"]], float(e["xi"]),
                                      pd.read_csv(spec / e["roots_file"]), truth)
             for e in doc["xi"] if e["dataset"] not in left]
    datasets = jsonable([c.summary for c in comps])
    prop = old["setup"]["damping"] == "proportional"
    heavy = heavy_damping_measures(an, {c.name: c.xi_true for c in comps},
                                   truth["omega0"].to_numpy(float), n_boot=n_boot, seed=1,
                                   exact=exact_numbers(datasets) if prop else None)
    wall = time.perf_counter() - t0
    out = {**old, "datasets": datasets, "heavy_damping": jsonable(heavy),
           "timing_s": {**old.get("timing_s", {}), "reinverted_s": wall}}
    return out, wall


def _f(x, digits: int = 3) -> str:
    return "–" if x is None else f"{x:.{digits}g}"


def _pf(x) -> str:
    return "–" if x is None else ("pass" if x else "FAIL")


def level_collapse(pairs: list[dict], name: str) -> float | None:
    """Largest pairwise KS of level ``name`` against the other levels."""
    ks = [p["ks"] for p in pairs if name in p["pair"]]
    return max(ks) if ks else None


def table(doc: dict) -> str:
    """The per-geometry table (Markdown) and the targets."""
    h = doc["heavy_damping"]
    names = list(h["estimators"])
    pairs = (h["collapse"].get("recommended") or {}).get("pairs") or []
    head = (["2πξ (ms)"] + [f"KS {n}" for n in names]
            + ["KS recommended", "KS baseline", "KS oracle", "ξ_oracle/ξ", "gap",
               "collapse (rec.)", "≤ baseline", "gap ≤ 0.01"])
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    per = h["targets"]["per_level"]
    for lv in h["levels"]:
        rec = lv["recommended"]
        cells = [_f(lv["two_pi_xi_ms"], 4)]
        cells += [_f(lv["estimators"][n].get("ks")) if not lv["estimators"][n].get("error")
                  else "error" for n in names]
        cells += [f"{_f(rec.get('ks'))} ({rec.get('chosen')})", _f(lv["baseline"].get("ks")),
                  _f(lv["oracle"]["ks"]), _f(lv["oracle"]["xi_over_true"]),
                  _f(lv.get("oracle_gap")), _f(level_collapse(pairs, lv["name"])),
                  _pf(per[lv["name"]].get("not_worse_than_baseline")),
                  _pf(per[lv["name"]].get("gap_ok"))]
        lines.append("| " + " | ".join(cells) + " |")
    col = h["collapse"]
    tg = h["targets"]
    c = tg["collapse"]
    lines += ["", "collapse (largest pairwise KS, p-value): recommended "
              f"{_f(col['recommended']['ks'])} (p {_f(col['recommended']['pvalue'], 2)}), "
              f"baseline {_f(col['baseline']['ks'])}, oracle {_f(col['oracle']['ks'])}; "
              + ", ".join(f"{n} {_f((col['estimators'].get(n) or {}).get('ks'))}"
                          for n in names),
              f"targets: recommended ≤ baseline at every level: "
              f"{_pf(tg['overall']['not_worse_than_baseline'])}; gap ≤ 0.01 at every level: "
              f"{_pf(tg['overall']['gap_ok'])}; collapse {_f(c['value'])} ≤ {_f(c['limit'])} "
              f"({c['criterion']}): {_pf(c['pass'])}"
              + (f"; B = K exact to 1e-8 at every level: {_pf(tg['overall']['exact'])}"
                 if "exact" in tg["overall"] else "")
              + f"; all: {_pf(tg['all_pass'])}"]
    return "\n".join(lines)


def _git(*args: str) -> str:
    try:
        return subprocess.run(["git", "-C", str(ROOT), *args], capture_output=True, text=True,
                              check=False).stdout.strip()
    except OSError:
        return ""


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--geometry", nargs="+", choices=GEOMETRIES, default=list(GEOMETRIES),
                   help="which runs (default all): paper, paper-bk (the paper's packing "
                        "with B = K), deep")
    p.add_argument("--label", default="run",
                   help="name of the JSON and figures in benchmarks/results (default run)")
    p.add_argument("--cache", type=Path, default=ROOT / "benchmarks" / "out" / "heavy_damping"
                   / "packing_N1000", help="folder of the deep packing (settled if missing)")
    p.add_argument("--keep", type=Path, default=None,
                   help="keep the validation folders here (default: a temporary folder)")
    p.add_argument("--n-boot", type=int, default=200, help="bootstrap replicates (default 200)")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.add_argument("--reuse", type=Path, default=None,
                   help="a --keep folder of an earlier run: invert its CSVs again with the "
                        "code now instead of solving the spectra again (minutes instead of "
                        "an hour for the 1000-sphere bed); geometries missing there run in full")
    args = p.parse_args(argv)

    from paper_figures import compact_png

    from invert.common.figure_files import save_figure
    from simulate.plots.validation import degradation_figure

    RESULTS.mkdir(parents=True, exist_ok=True)
    report = {"schema": "granular-dos/bench-heavy-damping/1", "label": args.label,
              "commit": _git("rev-parse", "HEAD"), "dirty": bool(_git("status", "--porcelain")),
              "machine": {"platform": platform.platform(), "cpus": os.cpu_count(),
                          "loadavg_start": list(os.getloadavg()),
                          "OPENBLAS_NUM_THREADS": os.environ.get("OPENBLAS_NUM_THREADS")},
              "levels_two_pi_xi_ms": [float(x) for x in LEVELS], "geometries": {}}
    out = RESULTS / f"heavy_damping_{args.label}.json"
    if out.is_file():            # the same label: keep the geometries not rerun now
        old = json.loads(out.read_text())
        if old.get("schema") == report["schema"]:
            report["geometries"] = old.get("geometries", {})
    with tempfile.TemporaryDirectory(prefix="heavy-damping-") as tmp:
        base = args.keep or Path(tmp)
        for geo in args.geometry:
            packing = (deep_packing(args.cache, args.quiet) if geo == "deep"
                       else ROOT / "sample_data" / "paper")
            damping = "proportional" if geo == "paper-bk" else "eq22"
            kept = None if args.reuse is None else args.reuse / geo
            if kept is not None and (kept / "spectrum" / "truth.json").is_file():
                doc, wall = reinvert(kept, args.n_boot)
            else:
                doc, wall = run_validate(packing, base / geo, args.n_boot, args.quiet, damping)
            h = doc["heavy_damping"]
            report["geometries"][geo] = {
                "packing": str(packing.relative_to(ROOT) if packing.is_relative_to(ROOT)
                               else packing),
                "packing_command": ("granular-dos simulate packing " + " ".join(DEEP_PACKING)
                                    if geo == "deep" else None),
                "damping": damping, "commit": report["commit"], "dirty": report["dirty"],
                "reused_spectra": (str(kept) if kept is not None
                                   and (kept / "spectrum" / "truth.json").is_file() else None),
                "n_spheres": doc["setup"]["packing"]["n_spheres"],
                "n_modes": doc["truth"]["n_modes"], "wall_s": wall,
                "timing_s": doc["timing_s"], "heavy_damping": h,
                "xi": [{"name": d["name"], "two_pi_xi_ms": d["two_pi_xi_ms"], **d["xi"]}
                       for d in doc["datasets"]],
            }
            fig = degradation_figure(doc["datasets"], heavy=h)
            fig.suptitle(f"{geo}: {doc['setup']['packing']['n_spheres']} spheres, "
                         f"{doc['truth']['n_modes']} modes — how the inversion degrades as ξ "
                         "grows")
            png = RESULTS / f"heavy_damping_{args.label}_{geo}.png"
            save_figure(fig, png)
            compact_png(png, png)          # a 64-colour palette: ~3x smaller in the repository
            print(f"\n## {geo}: {doc['setup']['packing']['n_spheres']} spheres, "
                  f"{doc['truth']['n_modes']} modes (validate {wall:.0f} s, heavy-damping "
                  f"measurements {h['seconds']:.1f} s)\n")
            print(table(doc))
            sys.stdout.flush()
            report["machine"]["loadavg_end"] = list(os.getloadavg())
            out.write_text(json.dumps(report, indent=1) + "\n")
    print(f"\nwrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
