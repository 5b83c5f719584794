"""``granular-dos simulate packing`` in-process: files, figures, exit codes."""

import json

import numpy as np
import pytest

from simulate.cli.main import main as simulate_main
from simulate.cli.packing import main
from simulate.packing.result import Packing

SMALL = ["--spheres", "12", "--radius", "1e-3", "--width", "0.006", "--length", "0.0065",
         "--seed", "2", "--quiet"]


def test_writes_packing_and_figures(tmp_path):
    out = tmp_path / "run"
    assert simulate_main(["packing", *SMALL, "--out", str(out)]) == 0
    names = sorted(p.name for p in out.iterdir())
    assert names == [".granular-dos", "packing.json", "packing.npz", "profiles.png",
                     "side_view.png"]
    for png in ("profiles.png", "side_view.png"):
        assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    meta = json.loads((out / "packing.json").read_text())
    assert meta["n_spheres"] == 12 and meta["seed"] == 2 and meta["converged"] is True
    assert meta["residual"]["max_all"] <= 1e-10
    assert meta["material"]["name"] == "glass"
    pk = Packing.load(out)
    assert pk.positions.shape == (12, 3)
    assert np.all(pk.positions[:, 0] > 0) and np.all(pk.positions[:, 0] < 0.006)
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temp folder left
    assert json.loads((out / ".granular-dos").read_text())["command"] == "simulate packing"


def test_a_monolayer_is_named_as_too_shallow(tmp_path, capsys):
    # 6 spheres of R = 1 mm on a 20 x 20 mm floor: one layer, each on the floor alone
    mono = ["--spheres", "6", "--radius", "1e-3", "--width", "0.02", "--length", "0.02",
            "--seed", "1", "--quiet"]
    assert main([*mono, "--out", str(tmp_path / "mono")]) == 0
    pk = Packing.load(tmp_path / "mono")
    assert np.all(pk.positions[:, 2] - pk.radii < 1e-6)  # precondition: all on the floor
    err = capsys.readouterr().err
    assert "note: 6 of 6 spheres are rattlers" in err and "1.0 mean diameters deep" in err
    assert main([*SMALL, "--out", str(tmp_path / "deep")]) == 0
    assert "rattlers" not in capsys.readouterr().err


def test_foreign_folder_needs_force_and_an_own_output_is_replaced(tmp_path, capsys):
    out = tmp_path / "run"
    out.mkdir()
    (out / "thesis.tex").write_text("mine")
    assert main([*SMALL, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "not empty" in err and "--force" in err and "Traceback" not in err
    assert [p.name for p in out.iterdir()] == ["thesis.tex"]
    assert main([*SMALL, "--out", str(out), "--force", "--tol", "1e-8"]) == 0
    assert json.loads((out / "packing.json").read_text())["tolerance"] == 1e-8
    # its own output: a rerun replaces it without --force
    assert main([*SMALL, "--out", str(out), "--tol", "1e-9"]) == 0
    assert json.loads((out / "packing.json").read_text())["tolerance"] == 1e-9
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


@pytest.mark.parametrize("args, words", [
    (["--spheres", "0"], "--spheres: must be between 1 and"),
    (["--spheres", "-3"], "--spheres: must be between 1 and"),
    (["--width", "0.001"], "--width: must be between 0.002"),
    (["--radius", "-1"], "radius"),
    (["--gravity", "-9.8"], "gravity"),
    (["--spheres", "5000", "--height", "0.005"], "cannot fit"),
    (["--polydispersity", "0.9"], "polydispersity"),
])
def test_bad_parameters_exit_2_with_one_line(tmp_path, capsys, args, words):
    out = tmp_path / "run"
    argv = [*SMALL, "--out", str(out)]
    for k in range(0, len(args), 2):  # override
        i = argv.index(args[k]) if args[k] in argv else None
        if i is None:
            argv += args[k:k + 2]
        else:
            argv[i + 1] = args[k + 1]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert words in err and "Traceback" not in err and len(err.splitlines()) == 1
    assert not out.exists()


def test_unknown_material_is_a_usage_error(tmp_path, capsys):
    assert main([*SMALL, "--material", "cheese", "--out", str(tmp_path / "x")]) == 2
    assert "invalid choice" in capsys.readouterr().err


def test_not_converged_exit_1_writes_nothing(tmp_path, capsys, monkeypatch):
    import simulate.packing.params as pp

    orig = pp.PackingParams.__init__

    def one_newton_step(self, *a, **kw):
        kw["max_newton_steps"] = 1
        orig(self, *a, **kw)

    monkeypatch.setattr(pp.PackingParams, "__init__", one_newton_step)
    out = tmp_path / "run"
    assert main([*SMALL, "--out", str(out)]) == 1
    assert "did not converge" in capsys.readouterr().err
    assert not out.exists()


def test_placement_option_reaches_the_parameters_and_bad_values_exit_2(tmp_path, capsys):
    from simulate.cli.packing import get_parser, params_from_args

    args = get_parser().parse_args([*SMALL, "--placement", "deposition", "--out", "x"])
    assert params_from_args(args).placement == "deposition"
    args = get_parser().parse_args([*SMALL, "--out", "x"])
    assert params_from_args(args).placement == "insertion"
    assert main([*SMALL, "--placement", "gas", "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err.strip()
    assert "--placement" in err and "invalid choice" in err and len(err.splitlines()) == 1
    assert "Traceback" not in err and not (tmp_path / "x").exists()


def test_relaxation_option_reaches_the_parameters_and_bad_values_exit_2(tmp_path, capsys):
    from simulate.cli.packing import get_parser, params_from_args

    args = get_parser().parse_args([*SMALL, "--relaxation", "slp", "--out", "x"])
    assert params_from_args(args).relaxation == "slp"
    args = get_parser().parse_args([*SMALL, "--out", "x"])
    assert params_from_args(args).relaxation == "fire"
    out = tmp_path / "slp"
    assert main([*SMALL, "--relaxation", "slp", "-q", "--out", str(out)]) == 0
    doc = json.loads((out / "packing.json").read_text())
    assert doc["converged"] is True and doc["stages"][0]["name"] == "SLP"
    assert doc["params"]["relaxation"] == "slp"
    assert main([*SMALL, "--relaxation", "cg", "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err.strip()
    assert "--relaxation" in err and "invalid choice" in err and len(err.splitlines()) == 1
    assert "Traceback" not in err and not (tmp_path / "x").exists()


def test_bad_kernel_environment_variable_exits_2_with_one_line(tmp_path, capsys, monkeypatch):
    """GRANULAR_DOS_KERNEL must be auto, numpy or numba: one line naming it, nothing written."""
    monkeypatch.setenv("GRANULAR_DOS_KERNEL", "fortran")
    out = tmp_path / "run"
    assert main([*SMALL, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert "GRANULAR_DOS_KERNEL='fortran': expected one of auto, numpy, numba" in err
    assert "Traceback" not in err and len(err.splitlines()) == 1
    assert not out.exists()


def test_packing_json_records_the_force_kernel(tmp_path, monkeypatch):
    """The deposition and FIRE stages of packing.json name the kernel that ran and why
    (12 spheres under auto: numpy, below the numba threshold)."""
    monkeypatch.delenv("GRANULAR_DOS_KERNEL", raising=False)
    out = tmp_path / "run"
    assert main([*SMALL, "--out", str(out)]) == 0
    stages = {s["name"]: s for s in json.loads((out / "packing.json").read_text())["stages"]}
    for name in ("deposition", "FIRE"):
        assert stages[name]["force_kernel"] == "numpy"
        assert stages[name]["force_kernel_rule"].startswith("auto: N = 12 < ")
