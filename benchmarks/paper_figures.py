"""Reproduce the paper's case and refresh ``docs/validation/`` and ``sample_data/paper/``.

Runs ``granular-dos validate --paper --seed 1 --out RUN --force`` (in this
process, the same code as the command) — the setup of Johnson, Hu & Makse,
Phys. Rev. E 91, 062208 (2015), Secs. III-IV, with our choices of
:mod:`simulate.validation.paper` (314 glass spheres of radius 4 mm, Eq. 22 damping, six
levels 2πξ = 0.0008, 0.008, 0.08, 0.4, 0.8, 1.6 ms, of which 0.8 and 1.6 are
our reading) — and records its wall time. Then it

* copies into ``docs/validation/``: the figures (PNG, as 64-colour palette
  images), ``animation.gif``, ``validation.md``, ``validation.json`` and
  ``validation.html``; files of an earlier run that this one no longer makes
  are removed;
* writes ``sample_data/paper/``: the six measured-frequencies CSVs, the truth
  (``truth.csv``, ``truth.json``), the packing (``packing.npz``,
  ``packing.json``) and ``metadata.json`` (seed, command, software versions,
  wall time, sha256 of every file); its ``README.md`` is kept.

It prints the stage timings and the paper's claims beside ours.

Usage::

    python benchmarks/paper_figures.py [--out DIR] [--seed 1] [--docs DIR] [--sample DIR]

It takes several minutes (the 314-sphere spectrum with eigenvectors at six ξ,
three mode trajectories, 64 animation frames); it sets one BLAS thread unless
``OPENBLAS_NUM_THREADS`` is given.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import shutil  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
#: What docs/validation/ holds: these kinds of files, all from the last run.
DOC_SUFFIXES = (".png", ".gif", ".md", ".json", ".html")
SAMPLE_FILES = ("truth.csv", "truth.json")


def compact_png(src: Path, dst: Path, colors: int = 64) -> None:
    """Copy a PNG as an adaptive 64-colour palette image (~3-4x smaller, for the README)."""
    from PIL import Image  # a dependency of matplotlib

    tmp = dst.with_name(f".{dst.name}.tmp{os.getpid()}")
    with Image.open(src) as im:
        im.convert("RGB").quantize(colors=colors, method=Image.Quantize.MEDIANCUT).save(
            tmp, format="PNG", optimize=True)
    os.replace(tmp, dst)


def copy_atomic(src: Path, dst: Path) -> None:
    """Copy a file to ``dst`` through a temporary file in the same folder."""
    tmp = dst.with_name(f".{dst.name}.tmp{os.getpid()}")
    shutil.copyfile(src, tmp)
    os.replace(tmp, dst)


def refresh_docs(run: Path, doc: dict, docs: Path) -> list[str]:
    """Copy the run's report files into ``docs``; remove older ones it no longer makes."""
    docs.mkdir(parents=True, exist_ok=True)
    figures = list((doc.get("files") or {}).get("figures") or [])
    extra = [f for f in ((doc.get("paper") or {}).get("files") or []) if f not in figures]
    names = []
    for name in figures + extra:
        src = run / name
        if not src.is_file():
            continue
        if src.suffix == ".png":
            compact_png(src, docs / Path(name).name)
        else:
            copy_atomic(src, docs / Path(name).name)
        names.append(Path(name).name)
    for name in ("validation.md", "validation.json", "validation.html"):
        if (run / name).is_file():
            copy_atomic(run / name, docs / name)
            names.append(name)
    for old in docs.iterdir():
        if old.is_file() and old.suffix in DOC_SUFFIXES and old.name not in names:
            old.unlink()
    return names


def write_sample(run: Path, doc: dict, sample: Path, meta: dict) -> list[str]:
    """The files a user needs to invert the paper's case and compare with the truth."""
    from invert.common.files import file_sha256, write_text

    sample.mkdir(parents=True, exist_ok=True)
    spec, pk = run / "spectrum", run / "packing"
    truth = json.loads((spec / "truth.json").read_text())
    files = [(spec / e["file"], e["file"]) for e in truth["xi"]]
    files += [(spec / n, n) for n in SAMPLE_FILES]
    files += [(pk / n, n) for n in ("packing.npz", "packing.json")]
    names = []
    for src, name in files:
        copy_atomic(src, sample / name)
        names.append(name)
    keep = set(names) | {"README.md", "metadata.json"}
    for old in sample.iterdir():
        if old.is_file() and old.name not in keep:
            old.unlink()
    meta = {**meta, "files": {n: {"sha256": file_sha256(sample / n),
                                  "bytes": (sample / n).stat().st_size} for n in names},
            "levels": [{"file": e["file"], "dataset": e["dataset"], "xi_s": e["xi"],
                        "two_pi_xi_ms": e["two_pi_xi_ms"], "counts": e["counts"]}
                       for e in truth["xi"]]}

    write_text(sample / "metadata.json", json.dumps(meta, indent=1) + "\n")
    return names + ["metadata.json"]


def main(argv: list[str] | None = None) -> int:
    """Run the paper's validation, refresh the docs and the sample data, print the claims.

    Parameters
    ----------
    argv : list of str, optional
        Command-line arguments.

    Returns
    -------
    int
        The exit status of the validation run.
    """
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", default=None, help="validation folder (default: a temporary one)")
    p.add_argument("--docs", default=str(ROOT / "docs" / "validation"),
                   help="where the report copies go (default docs/validation)")
    p.add_argument("--sample", default=str(ROOT / "sample_data" / "paper"),
                   help="where the sample data go (default sample_data/paper)")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--no-copy", action="store_true", help="run and print only")
    args = p.parse_args(argv)
    from simulate.cli import validate

    out = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="paper-validation-"))
    run = out / "run"
    cmd = ["--paper", "--seed", str(args.seed), "--out", str(run), "--force"]
    t0 = time.perf_counter()
    rc = validate.main(cmd)
    wall = time.perf_counter() - t0
    if rc:
        return rc
    doc = json.loads((run / "validation.json").read_text())
    print(f"\n{'stage':<12}{'seconds':>10}")
    for stage, t in doc["timing_s"].items():
        print(f"{stage:<12}{t:>10.1f}")
    print(f"{'wall':<12}{wall:>10.1f}")
    claims = (doc.get("paper") or {}).get("claims") or []
    print("\nthe paper's claims beside ours:")
    for c in claims:
        mark = {True: "agrees", False: "DIFFERS", None: "info"}[c["agrees"]]
        print(f"- [{mark}] {c['claim']}\n    paper: {c['paper']}\n    ours:  {c['ours']}")
    if args.no_copy:
        return 0
    import simulate

    software = doc.get("software") or {}
    meta = {"schema": "granular-dos/sample-paper/1",
            "command": "granular-dos validate " + " ".join(
                "RUN" if a == str(run) else a for a in cmd),
            "made_by": "python benchmarks/paper_figures.py --seed " + str(args.seed),
            "seed": args.seed, "wall_time_s": wall, "timing_s": doc["timing_s"],
            "software": {**software, "simulate": simulate.__version__,
                         "python": platform.python_version()},
            "machine": {"platform": platform.platform(), "cpus": os.cpu_count(),
                        "OPENBLAS_NUM_THREADS": os.environ.get("OPENBLAS_NUM_THREADS")},
            "choices": (doc.get("paper") or {}).get("choices")}
    names = refresh_docs(run, doc, Path(args.docs))
    print(f"\ncopied {len(names)} files to {args.docs}: {', '.join(names)}")
    names = write_sample(run, doc, Path(args.sample), meta)
    size = sum((Path(args.sample) / n).stat().st_size for n in names)
    print(f"wrote {len(names)} files ({size / 1e6:.2f} MB) to {args.sample}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
