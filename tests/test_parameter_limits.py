"""Simulator parameters out of range are refused before any work, naming the option.

Before (issue 15): ``--radius 1e300`` and ``1e-300``, ``--spheres 10^12`` and
``effective-mass --freq 0:1:10000000000`` ended in tracebacks, a huge lognormal
polydispersity failed without naming the option, ``--xi 1e300`` printed a raw
overflow warning and left a partial folder.
"""

from __future__ import annotations

import pytest

from invert.cli.dispatcher import main

PK = ["--quiet"]
CASES = [
    (["simulate", "packing", "--radius", "1e300", *PK], "--radius"),
    (["simulate", "packing", "--radius", "1e-300", *PK], "--radius"),
    (["simulate", "packing", "--radius", "nan", *PK], "--radius"),
    (["simulate", "packing", "--spheres", "1000000000000", *PK], "--spheres"),
    (["simulate", "packing", "--distribution", "lognormal", "--polydispersity", "1e6", *PK],
     "--polydispersity"),
    (["simulate", "packing", "--gravity", "1e300", *PK], "--gravity"),
    (["simulate", "packing", "--width", "1e300", *PK], "--width"),
    (["simulate", "packing", "--tol", "1e-300", *PK], "--tol"),
    (["simulate", "packing", "--seed", "-1", *PK], "--seed"),
    (["validate", "--radius", "1e300", "--quiet"], "--radius"),
    (["validate", "--spheres", "1000000000000", "--quiet"], "--spheres"),
    (["validate", "--xi", "1e300", "--quiet"], "--xi"),
    (["simulate", "spectrum", "nowhere", "--xi", "1e300", "--no-progress"], "--xi"),
    (["simulate", "spectrum", "nowhere", "--xi", *["1e-5"] * 101, "--no-progress"], "--xi"),
    (["simulate", "effective-mass", "nowhere", "--xi", "1e300", "--freq", "0:1:10"], "--xi"),
    (["simulate", "effective-mass", "nowhere", "--xi", "1e-5", "--freq", "0:1:10000000000"],
     "--freq"),
    (["simulate", "effective-mass", "nowhere", "--xi", "1e-5", "--freq", "0:1e300:10"],
     "--freq"),
]


@pytest.mark.parametrize("argv, option", CASES, ids=[" ".join(c[0][:4]) for c in CASES])
def test_out_of_range_is_refused_naming_the_option(tmp_path, capsys, argv, option):
    assert main([*argv, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert f"error: {option}" in err, err
    assert not (tmp_path / "o").exists()


def test_help_states_the_limits(capsys):
    from simulate.cli import effective_mass as cli_effective_mass
    from simulate.cli import packing as cli_packing
    from simulate.cli import spectrum as cli_spectrum

    text = cli_packing.get_parser().format_help()
    assert "1 to 100000" in text and "1e-06 to 1" in text
    assert "at most 1000 s" in cli_spectrum.get_parser().format_help()
    assert "2 to 1000000" in cli_effective_mass.get_parser().format_help()
