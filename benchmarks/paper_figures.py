"""Reproduce the paper's validation run and refresh ``docs/validation/``.

Runs ``granular-dos validate`` in the setup of Johnson, Hu & Makse, Phys. Rev.
E 91, 062208 (2015), Sec. III: 314 frictionless Hertz glass spheres settled
under gravity, Eq. 22 damping, six levels 2πξ = 0.0008, 0.008, 0.08, 0.4, 0.8,
1.6 ms (the paper quotes the first four and "a factor of 2000" overall; 0.8 is
our choice for the fifth). It prints the stage timings and copies the figures
(PNG, as 64-colour palette images) and ``validation.md`` into ``docs/validation/``
so the README can show them.

Usage::

    python benchmarks/paper_figures.py [--out DIR] [--docs docs/validation] [--seed 1]

It takes minutes (the 314-sphere spectrum with eigenvectors at six ξ and three
mode trajectories); with a busy machine set ``OPENBLAS_NUM_THREADS=1``.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
from pathlib import Path


def compact_png(src: Path, dst: Path, colors: int = 64) -> None:
    """Copy a PNG as an adaptive 64-colour palette image (~3-4x smaller, for the README)."""
    from PIL import Image  # a dependency of matplotlib

    with Image.open(src) as im:
        im.convert("RGB").quantize(colors=colors, method=Image.Quantize.MEDIANCUT).save(
            dst, optimize=True)


def main(argv: list[str] | None = None) -> int:
    """Run the paper's validation and copy its figures and table.

    Parameters
    ----------
    argv : list of str, optional
        Command-line arguments.

    Returns
    -------
    int
        The exit status of the validation run.
    """
    from simulate import validate

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", default=None, help="validation folder (default: a temporary one)")
    p.add_argument("--docs", default=str(Path(__file__).resolve().parents[1] / "docs" /
                                         "validation"), help="where the copies go")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--spheres", type=int, default=314)
    args = p.parse_args(argv)
    out = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="paper-validation-"))
    run = out / "run"
    rc = validate.main(["--spheres", str(args.spheres), "--seed", str(args.seed),
                        "--out", str(run), "--force"])
    if rc:
        return rc
    doc = json.loads((run / "validation.json").read_text())
    docs = Path(args.docs)
    docs.mkdir(parents=True, exist_ok=True)
    for name in doc["files"]["figures"]:
        compact_png(run / name, docs / name)
    for name in ("validation.md", "validation.json"):
        shutil.copyfile(run / name, docs / name)
    print(f"{'stage':<12}{'seconds':>10}")
    for stage, t in doc["timing_s"].items():
        print(f"{stage:<12}{t:>10.1f}")
    print(f"copied {len(doc['files']['figures'])} figures and validation.md to {docs}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
