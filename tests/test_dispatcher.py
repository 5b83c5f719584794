"""Tests of the ``granular-dos`` dispatcher (in-process, Euphonic style)."""

import signal
import subprocess
import sys

import pytest

import invert.cli.dispatcher as dispatcher
from invert import __version__
from invert.cli.dispatcher import main
from invert.common.errors import interrupt_of
from invert.common.output import Interrupted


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


def _import_interrupted(name):
    # what a SIGINT inside a C extension's initialisation looks like (scipy.optimize's
    # _highspy during `simulate packing`'s imports): ImportError chained to the interrupt
    try:
        raise Interrupted(signal.SIGINT)
    except Interrupted as exc:
        raise ImportError("initialization failed") from exc


@pytest.mark.parametrize("argv", [["invert", "x.csv"], ["simulate", "packing"]])
def test_interrupt_during_a_command_import_is_one_line_exit_130(capsys, monkeypatch, argv):
    monkeypatch.setattr(dispatcher.importlib, "import_module", _import_interrupted)
    assert main(argv) == 130
    err = capsys.readouterr().err
    assert err == f"granular-dos {' '.join(argv[:2]) if argv[0] == 'simulate' else argv[0]}:" \
                  " interrupted by SIGINT\n"


def test_an_import_error_without_an_interrupt_is_not_swallowed(monkeypatch):
    def broken(name):
        raise ImportError("no module named frob")
    monkeypatch.setattr(dispatcher.importlib, "import_module", broken)
    with pytest.raises(ImportError, match="frob"):
        main(["invert", "x.csv"])


def test_interrupt_of_walks_cause_and_context():
    ki = Interrupted(signal.SIGTERM)
    try:
        try:
            raise ki
        except Interrupted:
            raise ValueError("not caused by it") from None   # the context is suppressed
    except ValueError as exc:
        assert interrupt_of(exc) is None
    assert interrupt_of(ki) is ki
    outer = ImportError("x")
    outer.__context__ = RuntimeError("y")
    outer.__context__.__context__ = ki
    assert interrupt_of(outer) is ki
    assert interrupt_of(ValueError("plain")) is None


def test_an_interrupt_while_the_signal_handling_itself_is_imported_is_one_line(capsys,
                                                                               monkeypatch):
    # the default SIGINT handler raises a bare KeyboardInterrupt while numpy is imported
    # for invert.common.output, before any handler of ours is installed
    real = dispatcher.importlib.import_module

    def interrupted_output(name):
        if name == "invert.common.output":
            raise KeyboardInterrupt
        return real(name)
    monkeypatch.setattr(dispatcher.importlib, "import_module", interrupted_output)
    assert main(["invert", "x.csv"]) == 130
    assert capsys.readouterr().err == "granular-dos invert: interrupted by SIGINT\n"


def test_the_dispatcher_imports_only_the_standard_library_before_the_guard():
    code = ("import sys, invert.cli.dispatcher; "
            "print(sorted(m for m in ('numpy', 'scipy', 'pandas') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    assert out.strip() == "[]"
