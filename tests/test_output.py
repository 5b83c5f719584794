"""The output-folder rules every command shares (invert.common.output), in-process.

Each test names the behaviour of the code before the shared guard it replaces
(measured in issue 15): the assertions fail on that code.
"""

from __future__ import annotations

import json
import os
import signal
import stat
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from invert.common import files, output
from invert.common.errors import OutputError
from invert.common.output import (
    MARKER,
    check_out,
    interruptible,
    publish,
    read_marker,
)


def _build(names=("a.txt",)):
    def build(tmp: Path) -> list[str]:
        for n in names:
            (tmp / n).write_text(n)
        return list(names)
    return build


def _tree(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file()}


def _dotted(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.startswith("."))


# --------------------------------------------------------------------------- the guard


def test_current_folder_and_its_parents_are_never_replaced(tmp_path, monkeypatch):
    work = tmp_path / "thesis"
    work.mkdir()
    (work / "thesis.tex").write_text("mine")
    monkeypatch.chdir(work)
    for out in (".", "..", str(work), str(tmp_path)):
        with pytest.raises(OutputError, match="--out: folder .* (is|holds) the current "
                                              "folder") as err:
            check_out(out, command="simulate packing", force=True)
        assert "even with --force" in str(err.value)
    # an empty current folder is not replaced either (its name would point elsewhere)
    empty = tmp_path / "empty"
    empty.mkdir()
    monkeypatch.chdir(empty)
    with pytest.raises(OutputError, match="is the current folder"):
        check_out(".", command="invert", force=False)
    assert (work / "thesis.tex").read_text() == "mine"


def test_a_folder_holding_an_input_is_never_replaced(tmp_path):
    pk = tmp_path / "runs" / "packing"
    pk.mkdir(parents=True)
    (pk / "packing.npz").write_bytes(b"x")
    for out in (pk, pk.parent):
        with pytest.raises(OutputError, match="holds .*packing.npz.*even with --force"):
            check_out(out, command="simulate spectrum", force=True,
                      protect=[pk / "packing.npz"])
    # through a symbolic link to the folder: the same
    link = tmp_path / "link"
    link.symlink_to(pk)
    with pytest.raises(OutputError, match="holds"):
        check_out(link, command="simulate spectrum", force=True, protect=[pk / "packing.npz"])
    check_out(pk / "spectrum", command="simulate spectrum", force=False,   # a new sub-folder
              protect=[pk / "packing.npz"])


def test_foreign_own_and_other_commands_folders(tmp_path):
    out = tmp_path / "o"
    out.mkdir()
    check_out(out, command="invert", force=False)            # empty: fine
    (out / "notes.txt").write_text("mine")
    with pytest.raises(OutputError, match="not empty and was not written by granular-dos "
                                          "invert; use --force"):
        check_out(out, command="invert", force=False)
    check_out(out, command="invert", force=True)
    (out / "notes.txt").unlink()
    publish(out, _build(), command="invert", version="0", force=False)
    assert read_marker(out)["files"] == ["a.txt"] and read_marker(out)["command"] == "invert"
    check_out(out, command="invert", force=False)            # our own output: replaced
    with pytest.raises(OutputError, match="holds the output of granular-dos invert, not of "
                                          "simulate spectrum"):
        check_out(out, command="simulate spectrum", force=False)
    (out / "mine.txt").write_text("added by the user")
    with pytest.raises(OutputError, match="holds mine.txt, which granular-dos did not write"):
        check_out(out, command="invert", force=False)
    # a marker that is not ours (bad JSON, too big, a symbolic link) is no marker
    (out / "mine.txt").unlink()
    (out / MARKER).write_text("{not json")
    with pytest.raises(OutputError, match="was not written by granular-dos"):
        check_out(out, command="invert", force=False)


def test_a_file_or_a_folder_below_a_file_is_refused(tmp_path):
    (tmp_path / "f").write_text("x")
    with pytest.raises(OutputError, match="exists and is not a folder"):
        check_out(tmp_path / "f", command="invert", force=True)
    with pytest.raises(OutputError, match="is a file, not a folder"):
        check_out(tmp_path / "f" / "sub", command="invert", force=True)
    (tmp_path / "dangling").symlink_to(tmp_path / "missing")
    with pytest.raises(OutputError, match="symbolic link to a missing folder"):
        check_out(tmp_path / "dangling", command="invert", force=True)


# --------------------------------------------------------------------------- publication


def test_publish_replaces_atomically_and_leaves_no_temporaries(tmp_path):
    out = tmp_path / "o"
    publish(out, _build(("a.txt", "b.txt")), command="invert", version="0", force=False)
    publish(out, _build(("c.txt",)), command="invert", version="0", force=False)
    assert sorted(_tree(out)) == [MARKER, "c.txt"]
    assert _dotted(tmp_path) == []


@pytest.mark.parametrize("exchange", [True, False])
def test_force_onto_a_symlinked_out_keeps_the_link_and_leaves_nothing(tmp_path, monkeypatch,
                                                                       exchange):
    # before: `--force` onto a symlinked --out left `.out.old-*` beside it
    if not exchange:
        monkeypatch.setattr(output, "_exchange", lambda a, b: False)
    real = tmp_path / "real"
    real.mkdir()
    (real / "old.txt").write_text("old")
    link = tmp_path / "out"
    link.symlink_to(real)
    publish(link, _build(), command="invert", version="0", force=True)
    assert link.is_symlink() and link.resolve() == real
    assert sorted(_tree(real)) == [MARKER, "a.txt"]
    assert _dotted(tmp_path) == []


def test_a_failing_or_interrupted_build_keeps_the_old_output(tmp_path):
    out = tmp_path / "o"
    out.mkdir()
    (out / "old.txt").write_text("old")
    for exc in (RuntimeError("disk on fire"), KeyboardInterrupt(),
                output.Interrupted(signal.SIGTERM)):
        def build(tmp, exc=exc):
            (tmp / "half.txt").write_text("half")
            raise exc
        with pytest.raises(type(exc)):
            publish(out, build, command="invert", version="0", force=True)
        assert _tree(out) == {"old.txt": b"old"}
        assert _dotted(tmp_path) == []

    def fail(tmp):
        raise RuntimeError("x")

    with pytest.raises(RuntimeError):          # parents made for the output are removed
        publish(tmp_path / "new" / "deep" / "o", fail, command="invert", version="0",
                force=False)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["o"]


def test_stale_temporaries_of_dead_runs_are_removed_others_kept(tmp_path):
    out = tmp_path / "o"
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    stale = tmp_path / f".o.tmp-{dead.pid}-0123abcd"
    stale.mkdir()
    (stale / MARKER).write_text("{}")
    (stale / "K.npz").write_bytes(b"half")
    stale_old = tmp_path / f".o.old-{dead.pid}-89abcdef"
    stale_old.mkdir()
    alive = tmp_path / f".o.tmp-{os.getppid()}-0123abcd"   # a live process: maybe running
    alive.mkdir()
    (alive / MARKER).write_text("{}")
    unmarked = tmp_path / f".o.tmp-{dead.pid}-fedcba98"      # not provably ours
    unmarked.mkdir()
    (unmarked / "data.csv").write_text("x")
    # killed between mkdir and the marker's rename: empty, or a half-written marker only
    empty = tmp_path / f".o.tmp-{dead.pid}-11111111"
    empty.mkdir()
    half = tmp_path / f".o.tmp-{dead.pid}-22222222"
    half.mkdir()
    (half / f".{MARKER}.tmp-{dead.pid}-33333333").write_text('{"sch')
    other = tmp_path / f".p.tmp-{dead.pid}-0123abcd"          # another output's
    other.mkdir()
    (other / MARKER).write_text("{}")
    publish(out, _build(), command="invert", version="0", force=False)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        ["o", alive.name, unmarked.name, other.name])


def test_outputs_follow_the_umask(tmp_path):
    # before: simulate packing's folders were 0700 and files 0600 (mkdtemp/mkstemp)
    from invert.common.files import write_npz
    from simulate.spectrum.matrices import save_matrix

    def build(tmp):
        write_npz(tmp / "p.npz", {"x": np.arange(3)})
        import scipy.sparse as sp
        save_matrix(tmp / "K.npz", sp.eye(3))
        files.write_text(tmp / "t.txt", "t")

    for umask, fmode, dmode in ((0o022, 0o644, 0o755), (0o077, 0o600, 0o700)):
        old = os.umask(umask)
        try:
            out = tmp_path / f"o{umask:o}"
            publish(out, build, command="simulate packing", version="0", force=False)
        finally:
            os.umask(old)
        assert stat.S_IMODE(out.stat().st_mode) == dmode
        for f in ("p.npz", "K.npz", "t.txt", MARKER):
            assert stat.S_IMODE((out / f).stat().st_mode) == fmode, f


# --------------------------------------------------------------------------- interruption


def test_interruptible_turns_signals_into_one_line_and_128_plus_n(capsys):
    @interruptible("granular-dos demo")
    def main(signum):
        os.kill(os.getpid(), signum)
        raise AssertionError("the signal should have interrupted")

    before = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    assert main(signal.SIGTERM) == 143
    assert capsys.readouterr().err == "granular-dos demo: interrupted by SIGTERM\n"
    assert main(signal.SIGINT) == 130
    assert capsys.readouterr().err == "granular-dos demo: interrupted by SIGINT\n"
    assert {s: signal.getsignal(s) for s in before} == before     # handlers restored


def test_signals_are_held_back_during_the_swap(tmp_path, monkeypatch):
    out = tmp_path / "o"
    out.mkdir()
    (out / "old.txt").write_text("old")
    real = output._swap_into_place
    seen = []

    def swap(tmp, target):
        os.kill(os.getpid(), signal.SIGTERM)   # arrives mid-swap: delivered after it
        seen.append("swapping")
        real(tmp, target)
        seen.append("swapped")

    monkeypatch.setattr(output, "_swap_into_place", swap)

    @interruptible("demo")
    def main():
        publish(out, _build(), command="invert", version="0", force=True)
        return 0

    # another thread (tqdm and dask start some) may be the one the kernel delivers to
    import threading

    stop = threading.Event()
    other = threading.Thread(target=stop.wait, daemon=True)
    other.start()
    try:
        assert main() == 143
    finally:
        stop.set()
    assert seen == ["swapping", "swapped"]
    assert sorted(_tree(out)) == [MARKER, "a.txt"] and _dotted(tmp_path) == []


def test_marker_names_command_version_and_files(tmp_path):
    out = tmp_path / "o"
    publish(out, _build(("x.csv", "y.png")), command="simulate spectrum", version="9.9",
            force=False)
    doc = json.loads((out / MARKER).read_text())
    assert doc["schema"] == "granular-dos/output/1" and doc["command"] == "simulate spectrum"
    assert doc["version"] == "9.9" and doc["files"] == ["x.csv", "y.png"]
    assert doc["state"] == "complete"
