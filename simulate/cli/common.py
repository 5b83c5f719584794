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

import sys
from collections.abc import Callable
from typing import TypeVar

import numpy as np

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
