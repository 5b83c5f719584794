"""Every command that writes a folder obeys the shared output rules (in-process and killed).

The cases are those measured in issue 15 on the code before the shared guard:
``simulate packing --out . --force`` deleted the user's files, ``validate``
did the same, ``spectrum --out PACKING_DIR`` wrote into the packing folder,
``spectrum``/``effective-mass`` wrote into a non-empty folder, the README's
first command failed when run twice, a killed ``spectrum`` left a half-written
folder, SIGINT printed a traceback. Every assertion below fails on that code.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from invert.common.output import MARKER

PACKING = ["--spheres", "10", "--radius", "1e-3", "--width", "0.005", "--length", "0.005",
           "--seed", "1", "--quiet"]
FAST_INVERT = ["--n-boot", "0", "--format", "json,csv", "-q"]


def _tree(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file()}


@pytest.fixture(scope="module")
def packing_dir(tmp_path_factory) -> Path:
    from simulate.cli.packing import main

    out = tmp_path_factory.mktemp("pk") / "packing"
    assert main([*PACKING, "--out", str(out)]) == 0
    return out


@pytest.fixture()
def modes_csv(tmp_path) -> Path:
    w0 = np.linspace(1e3, 1.5e4, 30)
    xi = 1e-4
    w = np.sqrt(w0 ** 2 - (xi * w0 ** 2 / 2) ** 2) - 0.5j * xi * w0 ** 2
    p = tmp_path / "modes.csv"
    p.write_text("re,im\n" + "".join(f"{float(z.real)!r},{float(z.imag)!r}\n" for z in w))
    return p


def _user_folder(path: Path) -> dict[str, bytes]:
    path.mkdir(parents=True, exist_ok=True)
    (path / "thesis.tex").write_text("\\documentclass{article} my thesis")
    return _tree(path)


# --------------------------------------------------------------------------- the current folder


def test_packing_out_dot_force_never_deletes_the_current_folder(tmp_path, monkeypatch,
                                                                capsys):
    # before: exit 0 and thesis.tex was gone
    from simulate.cli.packing import main

    before = _user_folder(tmp_path / "work")
    monkeypatch.chdir(tmp_path / "work")
    assert main([*PACKING, "--out", ".", "--force"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "current folder" in err and "--force" in err
    assert _tree(tmp_path / "work") == before


def test_validate_out_dot_force_never_deletes_the_current_folder(tmp_path, monkeypatch,
                                                                 capsys):
    from simulate.validation.pipeline import main

    before = _user_folder(tmp_path / "work")
    monkeypatch.chdir(tmp_path / "work")
    assert main([*PACKING, "--out", ".", "--force", "--xi", "0.01"]) == 2
    assert "current folder" in capsys.readouterr().err
    assert _tree(tmp_path / "work") == before


def test_validate_never_replaces_the_folder_of_its_packing(packing_dir, tmp_path, capsys):
    # before: `validate PK --out DIR --force` with PK inside DIR deleted packing.npz
    import shutil

    from simulate.validation.pipeline import main

    top = tmp_path / "top"
    shutil.copytree(packing_dir, top / "pk")
    before = _tree(top)
    assert main([str(top / "pk"), "--out", str(top), "--force", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "packing.npz" in err and "even with --force" in err
    assert _tree(top) == before


# --------------------------------------------------------------------------- spectrum, effmass


def test_spectrum_never_writes_into_the_packing_folder(packing_dir, capsys):
    # before: exit 0, K.npz, truth.csv, ... written beside packing.npz
    from simulate.cli.spectrum import main

    before = _tree(packing_dir)
    assert main([str(packing_dir), "--xi", "1e-5", "--out", str(packing_dir),
                 "--no-progress", "--force"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "packing.npz" in err
    assert _tree(packing_dir) == before


@pytest.mark.parametrize("command", ["spectrum", "effective-mass"])
def test_spectrum_and_effmass_refuse_a_foreign_folder_and_replace_their_own(
        packing_dir, tmp_path, capsys, command):
    # before: both wrote into a non-empty --out without a word (exit 0)
    from simulate.cli.main import main

    out = tmp_path / "o"
    before = _user_folder(out)
    extra = ["--freq", "0:5:5"] if command == "effective-mass" else []
    argv = [command, str(packing_dir), "--xi", "1e-5", "2e-5", *extra, "--no-progress"]
    if command == "spectrum":
        argv.append("--no-figures")
    assert main([*argv, "--out", str(out)]) == 2
    assert "not empty" in capsys.readouterr().err and _tree(out) == before
    (out / "thesis.tex").unlink()
    out.rmdir()
    assert main([*argv, "--out", str(out)]) == 0
    first = set(_tree(out))
    # the same command again, with fewer levels, no --force: replaced as a whole
    argv[argv.index("2e-5")] = "--no-progress"
    assert main([*argv, "--out", str(out)]) == 0
    second = set(_tree(out))
    if command == "spectrum":
        assert "frequencies_xi1.csv" in first and "frequencies_xi1.csv" not in second
    assert json.loads((out / MARKER).read_text())["command"] == f"simulate {command}"
    assert [p.name for p in tmp_path.iterdir()] == ["o"]


# --------------------------------------------------------------------------- invert twice


def test_the_readme_first_command_can_be_run_twice(modes_csv, tmp_path, monkeypatch, capsys):
    # before: the second run refused "granular-dos-out is not empty"
    from invert.cli.invert import main

    monkeypatch.chdir(tmp_path)
    assert main([str(modes_csv), *FAST_INVERT]) == 0
    assert main([str(modes_csv), *FAST_INVERT]) == 0, capsys.readouterr().err
    assert (tmp_path / "granular-dos-out" / "report.json").is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["granular-dos-out", "modes.csv"]


def test_invert_into_the_folder_of_another_command_needs_force(packing_dir, modes_csv,
                                                               tmp_path, capsys):
    import shutil

    from invert.cli.invert import main

    out = tmp_path / "pk"
    shutil.copytree(packing_dir, out)
    assert main([str(modes_csv), "--out", str(out), *FAST_INVERT]) == 2
    assert "output of granular-dos simulate packing, not of invert" in capsys.readouterr().err
    assert main([str(modes_csv), "--out", str(out), *FAST_INVERT, "--force"]) == 0
    assert not (out / "packing.npz").exists() and (out / "report.json").is_file()


# --------------------------------------------------------------------------- signals, killed


def _spawn(args: list[str], cwd: Path) -> subprocess.Popen:
    env = {**os.environ, "PYTHONWARNINGS": "default"}
    return subprocess.Popen([sys.executable, "-m", "invert.cli.dispatcher", *args], cwd=cwd,
                            env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _wait_for(pred, proc: subprocess.Popen, timeout: float = 120.0) -> None:
    t0 = time.monotonic()
    while not pred():
        if proc.poll() is not None:
            raise AssertionError(f"the run ended first: {proc.returncode} "
                                 f"{proc.stderr.read()}")
        if time.monotonic() - t0 > timeout:
            proc.kill()
            raise AssertionError("timed out waiting for the moment to send the signal")
        time.sleep(0.005)


def _temps(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if ".tmp-" in p.name or ".old-" in p.name)


@pytest.mark.parametrize("sig, status", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_a_signal_while_settling_is_one_line_and_writes_nothing(tmp_path, sig, status):
    # before: SIGINT printed a Python traceback (simulate packing)
    proc = _spawn(["simulate", "packing", "--spheres", "300", "--seed", "3", "--out", "o"],
                  tmp_path)
    time.sleep(4.0)           # imports done, settling (300 spheres take far longer)
    assert proc.poll() is None
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    lines = [x for x in err.splitlines() if x.strip() and "\r" not in x]
    assert proc.returncode == status, err
    assert "Traceback" not in err
    assert lines[-1] == f"granular-dos simulate packing: interrupted by {sig.name}"
    assert sorted(p.name for p in tmp_path.iterdir()) == []


def test_sigterm_inside_the_build_of_invert_leaves_the_old_output(modes_csv, tmp_path):
    # before: `.out.tmp-*` folders were left beside out/
    from invert.cli.invert import main

    out = tmp_path / "out"
    assert main([str(modes_csv), "--out", str(out), "-q", "--n-boot", "0",
                 "--format", "json"]) == 0
    before = _tree(out)
    proc = _spawn(["invert", str(modes_csv), "--out", str(out), "-q", "--n-boot", "0",
                   "--format", "json,csv,md,png,svg,pdf,html"], tmp_path)
    _wait_for(lambda: _temps(tmp_path), proc)            # inside the build
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 143, err
    lines = [s for s in err.strip().splitlines() if ": warning: " not in s]
    assert lines == ["granular-dos invert: interrupted by SIGTERM"]
    assert _temps(tmp_path) == [] and _tree(out) == before


def test_sigkill_into_spectrum_leaves_no_half_output_and_the_next_run_cleans_up(
        packing_dir, tmp_path):
    # before: after SIGKILL `out/` held K.npz, B.npz and no truth.csv: it looked like a result
    out = tmp_path / "out"
    argv = ["simulate", "spectrum", str(packing_dir), "--xi", "1e-5", "2e-5", "--out",
            str(out), "--no-progress"]
    proc = _spawn(argv, tmp_path)
    _wait_for(lambda: any((tmp_path / t / "K.npz").exists() for t in _temps(tmp_path)), proc)
    proc.kill()
    proc.wait(timeout=30)
    assert not out.exists()
    left = _temps(tmp_path)
    assert len(left) == 1 and (tmp_path / left[0] / MARKER).is_file()
    proc = _spawn(argv, tmp_path)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err
    assert _temps(tmp_path) == []                      # the dead run's folder is removed
    assert {"truth.csv", "truth.json", "frequencies_xi1.csv"} <= set(_tree(out))


@pytest.mark.slow
@pytest.mark.parametrize("sig, status", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_a_signal_into_validate_is_one_line_and_leaves_nothing(packing_dir, tmp_path, sig,
                                                               status):
    proc = _spawn(["validate", str(packing_dir), "--xi", "0.001", "0.01", "--out", "o",
                   "--quiet"], tmp_path)
    _wait_for(lambda: _temps(tmp_path), proc)
    time.sleep(0.5)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == status, err
    assert "Traceback" not in err
    assert err.strip().splitlines()[-1] == f"granular-dos validate: interrupted by {sig.name}"
    assert sorted(p.name for p in tmp_path.iterdir()) == []


@pytest.mark.slow
def test_ctrl_c_into_an_ensemble_with_workers_ends_at_once(tmp_path):
    # Ctrl-C reaches the whole process group: the workers stay quiet, the parent
    # answers with one line and terminates them instead of waiting for their members
    env = {**os.environ, "PYTHONWARNINGS": "default"}
    proc = subprocess.Popen([sys.executable, "-m", "invert.cli.dispatcher", "validate",
                             "--packings", "2", "--workers", "2", "--spheres", "200",
                             "--xi", "0.01", "--quiet", "--out", "o"], cwd=tmp_path, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    time.sleep(8.0)                      # the members are settling in the workers
    assert proc.poll() is None
    os.killpg(proc.pid, signal.SIGINT)
    t0 = time.monotonic()
    _, err = proc.communicate(timeout=120)
    assert time.monotonic() - t0 < 30
    assert proc.returncode == 130, err
    assert "Traceback" not in err
    assert err.strip().splitlines() == ["granular-dos validate: interrupted by SIGINT"]
    assert sorted(p.name for p in tmp_path.iterdir()) == []
