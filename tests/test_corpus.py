"""Runner of the generated corpus (tests/corpus.py): bad, hostile and interrupted runs.

For every in-process case: the exit status; for a failure exactly one stderr
line with ``error:``, bounded, naming the file/row/column/key/option; no
traceback; no raw Python warning (source path and line); nothing written or
deleted (no output folder, no temporary folder, inputs byte-identical). For a
hostile-but-valid input: exit 0 and the user text inert in the terminal,
report.md, report.html and modes.csv. The kill cases run the commands as
processes and send SIGINT, SIGTERM or SIGKILL early or while the output is
being built; a few run in CI, all with ``-m slow``.
"""

from __future__ import annotations

import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))
import corpus  # noqa: E402

from invert.common.output import MARKER, stale_temporaries  # noqa: E402

CASES = corpus.cases()
RAW_WARNING = re.compile(r"\.py:\d+|\b\w*Warning:")


@pytest.fixture(scope="module")
def good_packing(tmp_path_factory) -> Path:
    from simulate.cli.packing import main

    out = tmp_path_factory.mktemp("corpus") / "packing"
    assert main(["--spheres", "10", "--radius", "1e-3", "--width", "0.005", "--length",
                 "0.005", "--seed", "1", "--quiet", "--out", str(out)]) == 0
    return out


def _snapshot(root: Path) -> dict[str, bytes | str]:
    snap: dict[str, bytes | str] = {}
    for p in sorted(root.rglob("*")):
        rel = str(p.relative_to(root))
        if p.is_symlink():
            snap[rel] = "-> " + os.readlink(p)
        elif p.is_file():
            snap[rel] = p.read_bytes()
        else:
            snap[rel] = "dir"
    return snap


def _prepare(case: corpus.Case, tmp: Path, good: Path) -> list[str]:
    for rel, data in case.files.items():
        p = tmp / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_bytes(data)
    for rel, target in case.links.items():
        (tmp / rel).symlink_to(target)
    if case.packing is not None:
        shutil.copytree(good, tmp / "pk")
        (tmp / "pk" / MARKER).unlink(missing_ok=True)
        case.packing(tmp / "pk")
    (tmp / case.cwd).mkdir(parents=True, exist_ok=True)
    inputdir = str(tmp / "pk") if case.packing is not None else "inp"
    return [a.replace("{pk}", str(tmp / "pk")).replace("{out}", str(tmp / "out"))
            .replace("{inputdir}", inputdir) for a in case.argv]


def _check_stderr(err: str) -> None:
    assert "Traceback" not in err, err
    assert not RAW_WARNING.search(err), err
    for line in err.splitlines():
        assert len(line) <= 600, len(line)
        assert line.startswith("granular-dos"), line


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_case(case, tmp_path, good_packing, capsys, monkeypatch):
    from invert.cli.dispatcher import main

    argv = _prepare(case, tmp_path, good_packing)
    before = _snapshot(tmp_path)
    monkeypatch.chdir(tmp_path / case.cwd)
    rc = main(argv)
    stdout, err = capsys.readouterr()
    _check_stderr(err)
    assert rc == case.rc, err
    if case.rc != 0:
        errors = [x for x in err.splitlines() if " error: " in x]
        assert len(errors) == 1, err
        for needle in case.needles:
            assert needle in errors[0], (needle, errors[0])
        assert _snapshot(tmp_path) == before          # nothing written, nothing lost
        return
    # a hostile but valid input: inert text everywhere
    after = _snapshot(tmp_path)
    assert {k: v for k, v in after.items() if not k.startswith("out")} == before
    for text in (stdout, err):
        assert not re.search(r"[\x00-\x08\x0b-\x1f\x7f\u202e]", text), repr(text)
    out = tmp_path / "out"
    md = (out / "report.md").read_text()
    assert not re.search(r"(?<!\\)<", md) and not re.search(r"(?<!\\)\]\(", md.replace(
        "](complex_plane.", "").replace("](dos.", "").replace("](deviation.", "").replace(
        "](xi_per_mode.", ""))
    page = (out / "report.html").read_text()
    assert "<script>alert" not in page and "<img src=x" not in page
    csv = (out / "modes.csv").read_text()
    assert not re.search(r'(^|,)"?[=@]', csv, flags=re.M)
    assert not re.search(r'(^|,)"?\+[^,\n]', csv, flags=re.M)


def test_the_corpus_has_a_few_hundred_cases():
    counts = corpus.counts()
    assert sum(counts.values()) >= 300
    assert len({c.name for c in CASES}) == len(CASES)


# --------------------------------------------------------------------------- kill cases

def _kill_argv(command: str, pk: Path, src: Path) -> list[str]:
    return {
        "invert": ["invert", str(src), "--out", "out", "-q", "--n-boot", "0",
                   "--format", "json,csv,md,html,png,svg,pdf"],
        "simulate packing": ["simulate", "packing", "--spheres", "40", "--quiet", "--out",
                             "out"],
        "simulate spectrum": ["simulate", "spectrum", str(pk), "--xi", "1e-5", "3e-5",
                              "--no-progress", "--out", "out"],
        "validate": ["validate", str(pk), "--xi", "0.01", "0.1", "--quiet", "--out", "out"],
    }[command]


def _temps(folder: Path) -> list[Path]:
    return [p for p in folder.iterdir() if ".tmp-" in p.name or ".old-" in p.name]


CI_KILLS = {("invert", "SIGTERM", "building"), ("simulate spectrum", "SIGKILL", "building"),
            ("simulate packing", "SIGINT", "early"), ("validate", "SIGINT", "building")}


def _kill_params():
    for k in corpus.KILLS:
        marks = () if k in CI_KILLS else (pytest.mark.slow,)
        yield pytest.param(*k, marks=marks, id="-".join(k).replace(" ", "_"))


@pytest.mark.parametrize("command, sig, moment", list(_kill_params()))
def test_kill(command, sig, moment, tmp_path, good_packing):
    pk = tmp_path / "pk"
    shutil.copytree(good_packing, pk)
    src = tmp_path / "in.csv"
    src.write_bytes(corpus.GOOD)
    inputs = _snapshot(pk), src.read_bytes()
    work = tmp_path / "work"
    work.mkdir()
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    proc = subprocess.Popen([sys.executable, "-m", "invert.cli.dispatcher",
                             *_kill_argv(command, pk, src)], cwd=work, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    t0 = time.monotonic()
    if moment == "early":
        time.sleep(1.0)
    else:
        while not _temps(work) and proc.poll() is None and time.monotonic() - t0 < 300:
            time.sleep(0.003)
    finished_first = proc.poll() is not None
    proc.send_signal(getattr(signal, sig)) if not finished_first else None
    _, err = proc.communicate(timeout=300)
    _check_stderr(err)
    out = work / "out"
    if not finished_first:
        want = {"SIGINT": 130, "SIGTERM": 143, "SIGKILL": -9}[sig]
        assert proc.returncode in (want, 0), (proc.returncode, err)   # 0: done in between
        if sig != "SIGKILL" and proc.returncode != 0:
            assert err.strip().splitlines()[-1].endswith(f"interrupted by {sig}"), err
    if out.exists():                         # only ever a complete output
        assert '"state": "complete"' in (out / MARKER).read_text()
    left = _temps(work)
    if sig != "SIGKILL":
        assert left == [], left
    else:                                    # a killed run's folders are provably stale
        assert sorted(stale_temporaries(out)) == sorted(left)
    assert (_snapshot(pk), src.read_bytes()) == inputs
