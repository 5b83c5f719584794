"""Tests of the ``granular-dos`` dispatcher (in-process, Euphonic style)."""

import subprocess
import sys

from invert import __version__
from invert.dispatcher import main


def test_help_lists_subcommands(capsys):
    assert main(["--help"]) == 0
    out = capsys.readouterr().out
    for name in ("invert", "simulate", "validate"):
        assert name in out


def test_no_arguments_is_a_usage_error(capsys):
    assert main([]) == 2
    assert "usage" in capsys.readouterr().out


def test_unknown_command_exits_2(capsys):
    assert main(["frobnicate"]) == 2
    assert "unknown command 'frobnicate'" in capsys.readouterr().err


def test_version(capsys):
    assert main(["--version"]) == 0
    assert __version__ in capsys.readouterr().out


def test_invert_stays_importable_without_simulate():
    code = ("import sys, invert.dispatcher, invert.modes; "
            "assert not any(m == 'simulate' or m.startswith('simulate.') for m in sys.modules)")
    subprocess.run([sys.executable, "-c", code], check=True)
