"""What the simulator's commands share: the last line of defence around their work.

No paper equation here. Every ``simulate`` command prints one line on stderr and
exits 2 for bad input (a ``ValueError`` or ``OSError`` naming the option, file,
row or column), 1 for a failure of the computation, and never a traceback unless
``--verbose`` asks for one.

The inversion's commands have the same rule in :func:`invert.cli.common.guarded`
(one class per kind of error); the simulator's library still raises plain
``ValueError`` for bad input, hence this handler, which also catches those.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from collections.abc import Callable, Sequence
from typing import Any, TypeVar

import numpy as np

from invert.cli.common import limit_threads
from invert.common.text import error_line

T = TypeVar("T")

#: Exceptions that mean bad input or usage (exit 2, ``PROG: error: MESSAGE``).
USAGE_ERRORS: tuple[type[BaseException], ...] = (ValueError, OSError)
#: Failures of the computation reported without the ``--verbose`` hint (exit 1).
FAILURES: tuple[type[BaseException], ...] = (MemoryError, ArithmeticError, RuntimeError,
                                             np.linalg.LinAlgError)


class CommandFailed(Exception):
    """The work ended with a message already on stderr; ``status`` is the exit status."""

    def __init__(self, status: int) -> None:
        super().__init__(status)
        self.status = status


def guarded(prog: str, work: Callable[[], T], *, verbose: bool = False,
            usage: tuple[type[BaseException], ...] = USAGE_ERRORS, suffix: str = "",
            last_resort: bool = True) -> T:
    """Run a command's work; any error becomes one line on stderr and :class:`CommandFailed`.

    Parameters
    ----------
    prog : str
        The command (``"granular-dos simulate spectrum"``), first word of every line.
    work : callable
        The work; its return value is returned.
    verbose : bool
        ``--verbose``: an unexpected exception is re-raised (a traceback).
    usage : tuple of exception types
        What counts as bad input (exit 2, ``PROG: error: MESSAGE``).
    suffix : str
        Appended to the failure lines (e.g. ``"; nothing written"``).
    last_resort : bool
        Also catch any other ``Exception`` (exit 1, ``... (run with --verbose for
        details)``); False lets it propagate.

    Returns
    -------
    object
        What ``work`` returned.

    Raises
    ------
    CommandFailed
        After the line was written; ``status`` is 2 (usage) or 1 (failure).
    """
    try:
        return work()
    except usage as exc:
        sys.stderr.write(f"{prog}: error: {error_line(exc)}\n")
        raise CommandFailed(2) from None
    except FAILURES as exc:
        sys.stderr.write(f"{prog}: failed: {type(exc).__name__}: {error_line(exc)}{suffix}\n")
        raise CommandFailed(1) from None
    except Exception as exc:
        if verbose or not last_resort:
            raise
        sys.stderr.write(f"{prog}: failed: {type(exc).__name__}: {error_line(exc)} (run with "
                         "--verbose for details)\n")
        raise CommandFailed(1) from None


def run_command(prog: str, parser: argparse.ArgumentParser, argv: Sequence[str] | None,
                run: Callable[[argparse.Namespace], Any],
                report: Callable[[argparse.Namespace, Any], int], *,
                usage: tuple[type[BaseException], ...] = USAGE_ERRORS) -> int:
    """A command's ``main``: parse, ``run(args)`` behind :func:`guarded`, ``report``.

    Parameters
    ----------
    prog : str
        The command, first word of every line on stderr.
    parser : argparse.ArgumentParser
        The command's parser (with ``--threads`` and ``--verbose``).
    argv : sequence of str or None
        The arguments (None: the process's).
    run : callable
        ``run(args)``: the one library call, inside ``--threads`` BLAS threads.
    report : callable
        ``report(args, result)``: what is printed on success; returns the status.
    usage : tuple of exception types
        What counts as bad input (see :func:`guarded`).

    Returns
    -------
    int
        The exit status: argparse's (0 for ``--help``, 2 for bad usage), 2 after bad
        input, 1 after a failure, else ``report``'s.
    """
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:
        return int(exc.code or 0)

    def work() -> Any:
        with limit_threads(args.threads):
            return run(args)

    try:
        result = guarded(prog, work, verbose=args.verbose, usage=usage)
    except CommandFailed as exc:
        return exc.status
    return report(args, result)


def add_matrix_options(p: argparse.ArgumentParser, *, damping_help: str,
                       mean_over_help: str) -> None:
    """Add ``--damping``, ``--mean-over`` and ``--full-hessian`` (K of Eq. 21, B of Eq. 22)."""
    p.add_argument("--damping", choices=("eq22", "proportional"), default="eq22",
                   help=damping_help)
    p.add_argument("--mean-over", choices=("all", "pairs"), default="all", help=mean_over_help)
    p.add_argument("--full-hessian", action="store_true",
                   help="add the pre-stress term -(F/r)(I - n n) to K")


def add_out_options(p: argparse.ArgumentParser, *, reads_packing: bool = True) -> None:
    """Add ``--out`` and ``--force`` (the output-folder rules of :mod:`invert.common.output`).

    Parameters
    ----------
    p : argparse.ArgumentParser
    reads_packing : bool
        The command reads PACKING_DIR, which ``--out`` may never be.
    """
    never = ("never PACKING_DIR, the current folder or a parent of either" if reads_packing
             else "never the current folder or a parent of it")
    p.add_argument("--out", required=True,
                   help="output folder: new, empty, or an earlier output of this command "
                        f"(replaced); {never}")
    p.add_argument("--force", action="store_true",
                   help="replace a non-empty folder granular-dos did not write for this "
                        "command (only once the new output is complete)")


P = TypeVar("P")


def params_of(cls: type[P], args: argparse.Namespace) -> P:
    """The parameters dataclass ``cls`` of parsed arguments (one field per option, same name).

    Raises
    ------
    ValueError
        From the dataclass's checks, naming the option.
    """
    return cls(**{f.name: getattr(args, f.name) for f in dataclasses.fields(cls)})
