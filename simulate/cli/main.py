"""``granular-dos simulate SUBCOMMAND``: a thin dispatcher over the simulator's commands.

Each subcommand lives in its own module with ``get_parser()`` and
``main(argv=None)`` (Euphonic's layout), imported only when asked for.
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Sequence

from invert.common.output import interrupt_handlers, interrupted_status, one_line_warnings

#: subcommand -> (module with ``main(argv)``, one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    "packing": ("simulate.cli.packing", "settle frictionless Hertz spheres under gravity"),
    "spectrum": ("simulate.cli.spectrum", "K, B, undamped and damped spectra, truth, CSVs"),
    "effective-mass": ("simulate.cli.effective_mass", "effective mass of the grains in the cup"),
}

USAGE = "usage: granular-dos simulate {" + ",".join(COMMANDS) + "} [-h] ...\n"


def main(argv: Sequence[str] | None = None) -> int:
    """Dispatch ``granular-dos simulate COMMAND ...``.

    Parameters
    ----------
    argv : sequence of str, optional
        Arguments after ``simulate``; ``sys.argv[1:]`` when None.

    Returns
    -------
    int
        Exit status: 0 success, 2 bad input or usage, 1 other failure.
    """
    args = list(sys.argv[1:] if argv is None else argv)
    if not args or args[0] in ("-h", "--help"):
        lines = [USAGE, "subcommands:"]
        lines += [f"  {name:<15} {text}" for name, (_, text) in COMMANDS.items()]
        lines.append("\nRun `granular-dos simulate COMMAND --help` for the options of one command"
                     " (each has -q, -v, --version, --threads and --xi-unit where it takes xi).")
        sys.stdout.write("\n".join(lines) + "\n")
        return 0 if args else 2
    if args[0] not in COMMANDS:
        sys.stderr.write(f"granular-dos simulate: error: unknown command {args[0]!r}\n{USAGE}")
        return 2

    prog = f"granular-dos simulate {args[0]}"
    try:        # a signal during the (slow) imports ends the run as cleanly as one later
        with interrupt_handlers(), one_line_warnings(prog):
            module = importlib.import_module(COMMANDS[args[0]][0])
            return int(module.main(args[1:]) or 0)
    except KeyboardInterrupt as exc:
        return interrupted_status(prog, exc)
