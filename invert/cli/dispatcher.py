"""The ``granular-dos`` console script: a thin dispatcher over subcommands.

Only the standard library is imported before the command is chosen (the
output handling, which pulls numpy, is imported behind an interrupt guard).

``granular-dos invert ...`` runs :mod:`invert.cli.invert`, ``granular-dos poles ...``
:mod:`invert.poles.cli`; ``granular-dos simulate ...``
and ``granular-dos validate ...`` import :mod:`simulate` only when asked for, so
that :mod:`invert` stays usable without the simulator.
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Sequence

from invert.common.errors import interrupt_of
from invert.common.versions import __version__

#: subcommand -> (module with ``main(argv)``, one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    "invert": ("invert.cli.invert", "measured complex frequencies -> xi, undamped DOS, deviation"),
    "poles": ("invert.poles.cli", "effective-mass spectrum M~(omega) -> poles with 1-sigma"),
    "simulate": ("simulate.cli.main", "Hertz packings, their spectra and effective mass"),
    "validate": ("simulate.cli.validate", "simulate -> invert -> compare with the truth"),
}

USAGE = "usage: granular-dos [-h] [--version] {" + ",".join(COMMANDS) + "} ...\n"


def _help() -> str:
    lines = [USAGE, "subcommands:"]
    lines += [f"  {name:<10} {text}" for name, (_, text) in COMMANDS.items()]
    lines += ["", "options:", "  -h, --help  show this help and exit",
              "  --version   print the version and exit",
              "", "Run `granular-dos COMMAND --help` for the options of one command.",
              "exit status: 0 success; 2 bad input or usage (one line on stderr); 1 any other "
              "failure; 130 interrupted."]
    return "\n".join(lines) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    """Dispatch ``granular-dos COMMAND ...`` to the command's ``main``.

    Parameters
    ----------
    argv : sequence of str, optional
        Arguments after the program name; ``sys.argv[1:]`` when None.

    Returns
    -------
    int
        The exit status: 0 success, 2 bad input or usage, 1 other failure.
    """
    args = list(sys.argv[1:] if argv is None else argv)
    if not args or args[0] in ("-h", "--help"):
        sys.stdout.write(_help())
        return 0 if args else 2
    if args[0] == "--version":
        sys.stdout.write(f"granular-dos {__version__}\n")
        return 0
    name = args[0]
    if name not in COMMANDS:
        sys.stderr.write(f"granular-dos: error: unknown command {name!r}\n{USAGE}")
        return 2
    prog = "granular-dos " + " ".join(args[:2] if name == "simulate" and len(args) > 1
                                      and not args[1].startswith("-") else args[:1])

    # the import runs behind the command's handlers too: a signal during the (slow)
    # imports ends the run as cleanly as one later
    def run() -> int:
        module = importlib.import_module(COMMANDS[name][0])
        return int(module.main(args[1:]) or 0)

    # the signal handling itself imports numpy (invert.common.files): an interrupt in
    # that import comes before any handler is installed, so it is caught here
    try:
        output = importlib.import_module("invert.common.output")
    except BaseException as exc:
        if interrupt_of(exc) is None:
            raise
        sys.stderr.write(f"{prog}: interrupted by SIGINT\n")
        return 130
    return output.interruptible(prog)(run)()


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
