"""The errors and warnings every granular-dos command and library call raises.

Each maps to one exit status in the commands (the one handler of
:mod:`invert.cli.common`, :func:`~invert.cli.common.guarded`): :class:`InputError`,
:class:`UsageError` (and its :class:`ParameterError`) and :class:`OutputError` are exit
status 2 with one line on stderr; anything else (a plain ``ValueError`` from deep inside
numpy included) is 1. No paper equation lives here; this module imports nothing of the project.
"""

from __future__ import annotations

import os

__all__ = ["InputError", "InputWarning", "MirroredModeWarning", "OutputError", "ParameterError",
           "UsageError", "interrupt_of"]


class InputError(ValueError):
    """Bad input: a message naming the file, the data row and the column.

    Attributes
    ----------
    file : str or None
        Path of the input (or ``"<DataFrame>"``/``"<array>"``).
    row : int or None
        1-based data row (the first line after the column names is row 1).
    column : str or None
        Column name as written in the input.
    line : int or None
        1-based line of the file, for header problems.
    parameter : str or None
        Name of the function argument at fault, for parameter problems.
    dataset : str or None
        The dataset at fault, for problems of one dataset (the reason names it;
        it is not repeated in the location).
    reason : str
        The message without the location.
    """

    def __init__(
        self,
        reason: str,
        *,
        file: str | os.PathLike | None = None,
        row: int | None = None,
        column: str | None = None,
        line: int | None = None,
        parameter: str | None = None,
        dataset: str | None = None,
    ) -> None:
        self.file = None if file is None else str(file)
        self.row = None if row is None else int(row)
        self.column = None if column is None else str(column)
        self.line = None if line is None else int(line)
        self.parameter = parameter
        self.dataset = None if dataset is None else str(dataset)
        self.reason = reason
        where = []
        if self.file is not None:
            where.append(self.file)
        if self.line is not None:
            where.append(f"line {self.line}")
        if self.row is not None:
            where.append(f"row {self.row}")
        if self.column is not None:
            where.append(f"column {self.column!r}")
        if self.parameter is not None:
            where.append(f"parameter {self.parameter!r}")
        super().__init__(", ".join(where) + ": " + reason if where else reason)


class MirroredModeWarning(UserWarning):
    """3rd-quadrant entries were recognised as mirrors −ω* of listed 4th-quadrant entries."""


class InputWarning(UserWarning):
    """Something of the input was not used or was assumed: an unused column, a unit taken
    by default, σ cells left empty. The message names the file and says what was done."""


class UsageError(Exception):
    """A bad flag value or a request the command cannot honour: exit status 2."""


class OutputError(ValueError):
    """A refused output folder (exit status 2); the message names ``--out``."""


class ParameterError(UsageError, ValueError):
    """A parameter out of range or of the wrong kind (exit status 2); the message names it.

    Raised by the parameters dataclasses and checks of the library (the simulator's above
    all). It is a :class:`UsageError` for the commands and a ``ValueError`` for library
    callers that catch those.

    Parameters
    ----------
    message : str
        The whole message, starting with the option or parameter (``"--xi: ..."``).
    option : str, optional
        The command-line option or parameter the message names; by default the first word
        of ``message`` up to a colon.

    Attributes
    ----------
    option : str
    """

    def __init__(self, message: str, option: str | None = None) -> None:
        super().__init__(message)
        head = str(message).split(":", 1)[0].split()
        self.option = option if option is not None else (head[0] if head else "")


def interrupt_of(exc: BaseException) -> KeyboardInterrupt | None:
    """The interrupt behind an exception, if any.

    A signal that arrives while a C extension initialises (numpy, scipy during a
    command's imports) surfaces as ``ImportError: initialization failed`` whose
    cause or context is the interrupt (:class:`KeyboardInterrupt`, or
    :class:`invert.common.output.Interrupted`); that run was interrupted all the same.

    Parameters
    ----------
    exc : BaseException
        The exception caught.

    Returns
    -------
    KeyboardInterrupt or None
        ``exc`` itself when it is one, else the first one in its ``__cause__`` /
        ``__context__`` chain (a context suppressed by ``raise ... from None`` is
        not followed); None when there is none.
    """
    seen: set[int] = set()
    cur: BaseException | None = exc
    while cur is not None and id(cur) not in seen:
        if isinstance(cur, KeyboardInterrupt):
            return cur
        seen.add(id(cur))
        cur = (cur.__cause__ if cur.__cause__ is not None
               else None if cur.__suppress_context__ else cur.__context__)
    return None
