"""Render the HTML reports to PNG with headless Chromium, to look at them as a reader does.

Usage::

    python benchmarks/render_pages.py granular-dos-out/report.html validation/validation.html \
        [--out-dir pages] [--width 1280] [--height 2400]

Writes ``<folder>_<stem>.png`` per page (the top ``--height`` pixels of the page at ``--width``)
into ``--out-dir``. Needs the ``chromium`` binary (Debian: ``apt-get install chromium``);
each page is rendered in a fresh profile with networking features off (the reports are
self-contained, so nothing is fetched).
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
         "--disable-component-update", "--disable-sync", "--no-first-run",
         "--hide-scrollbars")


def chromium() -> str:
    """Path of the Chromium binary, or exit with a hint."""
    for name in ("chromium", "chromium-browser", "google-chrome"):
        path = shutil.which(name)
        if path:
            return path
    sys.exit("render_pages: no chromium binary found (Debian: apt-get install chromium)")


def render(page: Path, png: Path, *, width: int, height: int, timeout: float = 120.0) -> None:
    """Screenshot ``page`` into ``png`` (``width`` × ``height`` CSS pixels).

    Parameters
    ----------
    page : Path
        An HTML file.
    png : Path
        The PNG to write.
    width, height : int
        Window size in pixels.
    timeout : float
        Seconds before Chromium is given up on.
    """
    with tempfile.TemporaryDirectory(prefix="render-pages-") as profile:
        cmd = [chromium(), *FLAGS, f"--user-data-dir={profile}", f"--screenshot={png}",
               f"--window-size={width},{height}", page.resolve().as_uri()]
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    if r.returncode != 0 or not png.is_file():
        sys.exit(f"render_pages: chromium failed on {page} ({r.returncode}): "
                 f"{r.stderr.strip()[-500:]}")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python benchmarks/render_pages.py",
                                description=__doc__.split("\n\n")[0])
    p.add_argument("pages", nargs="+", type=Path, help="HTML files")
    p.add_argument("--out-dir", type=Path, default=Path("pages"), help="[default: pages]")
    p.add_argument("--width", type=int, default=1280)
    p.add_argument("--height", type=int, default=2400)
    args = p.parse_args(argv)
    args.out_dir.mkdir(parents=True, exist_ok=True)
    for page in args.pages:
        png = args.out_dir / f"{page.resolve().parent.name}_{page.stem}.png"
        render(page, png, width=args.width, height=args.height)
        print(f"wrote {png}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
