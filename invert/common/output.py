"""Output folders of every command: the guard, all-or-nothing publication, the signals.

No paper equation lives here; this is the one implementation of the rules the
README states for every command that writes a folder (``granular-dos invert``,
``simulate packing``, ``simulate spectrum``, ``simulate effective-mass``,
``validate``):

* ``--out DIR`` is never a folder that is, or holds, an input, the current
  folder, or a parent of either — not even with ``--force``.
* A non-empty DIR is replaced without ``--force`` only when granular-dos wrote
  it for the same command (its marker file :data:`MARKER` names the command)
  and it holds nothing else; any other non-empty DIR needs ``--force``.
* The output is built in a temporary folder beside DIR (``.DIR.tmp-PID-HEX``)
  and renamed into place when complete (an existing DIR is exchanged
  atomically where the kernel allows it, else renamed aside and deleted), with
  SIGINT/SIGTERM held back during the swap. A failed or interrupted run leaves
  the previous DIR (or none) and no temporary folder; one killed by SIGKILL
  leaves a temporary folder that the next run into the same DIR removes, because
  its name carries the id of a process that is no longer alive.
* Files and folders are created with the user's umask (no 0600/0700 from
  :mod:`tempfile`).

:func:`interruptible` wraps a command's ``main`` so that SIGINT and SIGTERM end
it with one line on stderr and exit status 130 or 143.

This module imports nothing of the project outside :mod:`invert.common` (issue 13's shared
layer).
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import functools
import json
import os
import re
import secrets
import shutil
import signal
import sys
import threading
import warnings
from collections.abc import Callable, Iterator, Sequence
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, TypeVar

from invert.common.errors import OutputError, interrupt_of
from invert.common.files import PathLike, write_text
from invert.common.text import error_line

#: Name of the marker file in every folder granular-dos publishes.
MARKER = ".granular-dos"
#: Schema of the marker's JSON.
MARKER_SCHEMA = "granular-dos/output/1"
#: Largest marker file read (bytes); a bigger one is not a marker of ours.
MARKER_MAX_BYTES = 1 << 16

T = TypeVar("T")


# --------------------------------------------------------------------------- atomic writes


def _temp_dir(target: Path, kind: str) -> Path:
    """``.NAME.KIND-PID-HEX`` beside the folder ``target`` (found by stale_temporaries)."""
    return target.parent / f".{target.name}.{kind}-{os.getpid()}-{secrets.token_hex(4)}"


# --------------------------------------------------------------------------- the guard


def read_marker(folder: PathLike) -> dict[str, Any] | None:
    """The marker of a folder granular-dos published, or None.

    Parameters
    ----------
    folder : path-like
        A folder.

    Returns
    -------
    dict or None
        The marker's JSON (``schema``, ``command``, ``version``, ``files``) when
        ``folder/.granular-dos`` is a small regular file holding it, else None.
    """
    p = Path(folder) / MARKER
    try:
        if p.is_symlink() or not p.is_file() or p.stat().st_size > MARKER_MAX_BYTES:
            return None
        doc = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(doc, dict) or doc.get("schema") != MARKER_SCHEMA:
        return None
    if not isinstance(doc.get("command"), str) or not isinstance(doc.get("files"), list):
        return None
    return doc


def _real(p: PathLike) -> Path:
    return Path(os.path.realpath(os.fspath(p)))


def _describe(p: PathLike) -> str:
    return "the current folder" if _real(p) == _real(os.getcwd()) else os.fspath(p)


def check_out(out: PathLike, *, command: str, force: bool,
              protect: Sequence[PathLike] = ()) -> None:
    """Refuse an output folder the rules of this module do not allow to be (re)placed.

    Parameters
    ----------
    out : path-like
        The ``--out`` folder.
    command : str
        The command that will write it, e.g. ``"invert"``, ``"simulate packing"``.
    force : bool
        ``--force`` was given: a non-empty folder not written by ``command`` may
        be replaced (never a protected one).
    protect : sequence of path-like
        Inputs of the run; the current folder is always protected. ``out`` may
        not be, or be a parent of, any of them (symbolic links resolved).

    Raises
    ------
    OutputError
        With the one-line message for stderr (exit status 2).
    """
    out = Path(out)
    if out.is_symlink() and not out.exists():
        raise OutputError(f"--out: {out} is a symbolic link to a missing folder")
    if out.exists() and not out.is_dir():
        raise OutputError(f"--out: {out} exists and is not a folder")
    parent = Path(os.path.abspath(out)).parent
    while not parent.exists() and not parent.is_symlink():
        parent = parent.parent
    if not parent.is_dir():
        raise OutputError(f"--out: {out} cannot be made: {parent} is a file, not a folder")
    if not out.exists():
        return
    real = _real(out)
    for p in [*protect, os.getcwd()]:
        rp = _real(p)
        if rp == real:
            raise OutputError(f"--out: folder {out} is {_describe(p)}, which granular-dos "
                              "never replaces (even with --force); choose another --out")
        if rp.is_relative_to(real):
            raise OutputError(f"--out: folder {out} holds {_describe(p)}, which replacing it "
                              "would delete (granular-dos never does, even with --force); "
                              "choose another --out")
    try:
        entries = sorted(e.name for e in os.scandir(real))
    except OSError as exc:
        raise OutputError(f"--out: cannot list {out}: {exc.strerror or exc}") from None
    if not entries:
        return
    mark = read_marker(real)
    if mark is not None and mark["command"] == command:
        known = {str(f) for f in mark["files"]} | {MARKER}
        extra = [e for e in entries if e not in known]
        if not extra:
            return          # our own output of this command: replaced without --force
        if not force:
            shown = ", ".join(extra[:3]) + (", …" if len(extra) > 3 else "")
            raise OutputError(f"--out: folder {out} is not empty: beside the output of "
                              f"granular-dos {command} it holds {shown}, which granular-dos "
                              "did not write; use --force to replace it all, or choose "
                              "another --out")
    if force:
        return
    if mark is not None:
        raise OutputError(f"--out: folder {out} is not empty: it holds the output of "
                          f"granular-dos {mark['command']}, not of {command}; use --force "
                          "to replace it, or choose another --out")
    raise OutputError(f"--out: folder {out} is not empty and was not written by granular-dos "
                      f"{command}; use --force to replace it, or choose another --out")


# --------------------------------------------------------------------------- stale temporaries

_TEMP_RE = re.compile(r"^\.(?P<name>.+)\.(?:tmp|old)-(?P<pid>\d+)-[0-9a-f]{8}$")


def _pid_alive(pid: int) -> bool:
    if pid <= 0:
        return False
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OSError):
        return True
    return True


def stale_temporaries(target: PathLike) -> list[Path]:
    """Temporary folders of earlier runs into ``target`` that provably are no longer in use.

    A folder beside ``target`` named ``.NAME.tmp-PID-HEX`` or ``.NAME.old-PID-HEX``
    (NAME the name of ``target``) whose process PID is not alive, and that holds
    the :data:`MARKER` (every temporary folder gets it when created; an ``.old``
    one is a previous output, marked when it was published, or any folder the
    user replaced with ``--force``) or, a ``.tmp`` one, nothing but a half-written
    marker (a run killed between creating the folder and marking it).

    Parameters
    ----------
    target : path-like
        The output folder.

    Returns
    -------
    list of Path
    """
    target = Path(os.path.abspath(target))
    try:
        entries = list(os.scandir(target.parent))
    except OSError:
        return []
    out = []
    for e in entries:
        m = _TEMP_RE.match(e.name)
        if not m or m["name"] != target.name or not e.is_dir(follow_symlinks=False):
            continue
        if _pid_alive(int(m["pid"])):
            continue
        if ".tmp-" in e.name and not (Path(e.path) / MARKER).is_file() \
                and not _only_a_half_marker(Path(e.path)):
            continue
        out.append(Path(e.path))
    return sorted(out)


def _only_a_half_marker(folder: Path) -> bool:
    """True if ``folder`` holds nothing, or only a half-written :data:`MARKER`.

    A run killed between creating its temporary folder and renaming the marker into
    it leaves exactly that: such a folder holds no data and is removed as stale.
    """
    try:
        names = os.listdir(folder)
    except OSError:
        return False
    return all(n.startswith(f".{MARKER}.tmp-") for n in names)


def remove_stale_temporaries(target: PathLike) -> list[Path]:
    """Delete :func:`stale_temporaries` of ``target``; the removed paths."""
    gone = []
    for p in stale_temporaries(target):
        shutil.rmtree(p, ignore_errors=True)
        if not p.exists():
            gone.append(p)
    return gone


# --------------------------------------------------------------------------- publication

_RENAME_EXCHANGE = 2
_AT_FDCWD = -100


def _exchange(a: Path, b: Path) -> bool:
    """Swap two paths atomically (Linux renameat2 RENAME_EXCHANGE); False if unsupported."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or None, use_errno=True)
        fn = libc.renameat2
    except (OSError, AttributeError):
        return False
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    rc = fn(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE)
    if rc == 0:
        return True
    err = ctypes.get_errno()
    if err in (38, 22, 95):     # ENOSYS, EINVAL (file system without it), EOPNOTSUPP
        return False
    raise OSError(err, os.strerror(err), os.fspath(b))


#: Critical sections in progress and a signal that arrived during one (see signals_held).
_HELD: dict[str, Any] = {"depth": 0, "pending": None}


@contextlib.contextmanager
def signals_held() -> Iterator[None]:
    """Hold SIGINT and SIGTERM back: :class:`Interrupted` is raised when the block ends.

    Python runs signal handlers in the main thread between bytecodes whichever
    thread the kernel delivered the signal to (tqdm and dask start threads), so a
    signal mask alone cannot protect a block of Python code: the handler of
    :func:`interrupt_handlers` records a signal that arrives inside the block and
    this raises it after the block.
    """
    _HELD["depth"] += 1
    try:
        yield
    finally:
        _HELD["depth"] -= 1
        signum = _HELD["pending"]
        if _HELD["depth"] == 0 and signum is not None:
            _HELD["pending"] = None
            _ignore_further_signals()
            raise Interrupted(signum)


def _write_marker(folder: Path, command: str, version: str, files: list[str],
                  state: str) -> None:
    doc = {"schema": MARKER_SCHEMA, "command": command, "version": version,
           "state": state, "pid": os.getpid(), "files": files,
           "created": datetime.now(timezone.utc).replace(microsecond=0).isoformat(),
           "meaning": "written by granular-dos: a later run of the same command may "
                      "replace this folder without --force"}
    write_text(folder / MARKER, json.dumps(doc, indent=1) + "\n")


def _swap_into_place(tmp: Path, target: Path) -> None:
    """Rename the finished ``tmp`` to ``target``; an old ``target`` is deleted afterwards."""
    if not target.exists():
        os.rename(tmp, target)
        return
    with contextlib.suppress(OSError):
        target.rmdir()                          # empty: a plain rename will do
        os.rename(tmp, target)
        return
    if _exchange(tmp, target):                  # tmp now holds the old output
        shutil.rmtree(tmp, ignore_errors=True)
        return
    old = _temp_dir(target, "old")
    os.rename(target, old)
    try:
        os.rename(tmp, target)
    except BaseException:
        os.rename(old, target)
        raise
    shutil.rmtree(old, ignore_errors=True)


def publish(out: PathLike, build: Callable[[Path], T], *, command: str, version: str,
            force: bool, protect: Sequence[PathLike] = ()) -> T:
    """Build a command's output in a temporary folder beside ``out`` and move it into place.

    Parameters
    ----------
    out : path-like
        The ``--out`` folder (a symbolic link to a folder: the folder it points to
        is replaced, the link is kept).
    build : callable
        ``build(tmp)`` writes every file into the existing empty folder ``tmp``;
        its return value is returned.
    command : str
        The command (recorded in the marker; see :func:`check_out`).
    version : str
        granular-dos's version (recorded in the marker).
    force : bool
        ``--force``.
    protect : sequence of path-like
        The run's inputs (the current folder is always protected).

    Returns
    -------
    object
        What ``build`` returned.

    Raises
    ------
    OutputError
        ``out`` is refused (checked before and again after ``build``), or a
        folder cannot be created.

    Notes
    -----
    On any exception (KeyboardInterrupt included) the temporary folder and any
    parent folder made for ``out`` are removed and an existing ``out`` is as it
    was. Stale temporaries of killed runs into the same ``out`` are removed first.
    """
    check_out(out, command=command, force=force, protect=protect)
    p = Path(out)
    target = _real(p) if p.is_symlink() else Path(os.path.abspath(p))
    created: list[Path] = []
    parent = target.parent
    while not parent.exists():
        created.append(parent)
        parent = parent.parent
    tmp = _temp_dir(target, "tmp")
    try:
        try:
            for d in reversed(created):
                d.mkdir()
            remove_stale_temporaries(target)
            tmp.mkdir()
        except OSError as exc:
            raise OutputError(f"--out: cannot create a folder in "
                              f"{exc.filename or target.parent}: {exc.strerror or exc}"
                              ) from None
        _write_marker(tmp, command, version, [], "building")
        result = build(tmp)
        files = sorted(e.name for e in os.scandir(tmp) if e.name != MARKER)
        _write_marker(tmp, command, version, files, "complete")
        check_out(out, command=command, force=force, protect=protect)  # it may have changed
        with signals_held():
            _swap_into_place(tmp, target)
        return result
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        for d in created:
            with contextlib.suppress(OSError):
                d.rmdir()
        raise


# --------------------------------------------------------------------------- interruption


class Interrupted(KeyboardInterrupt):
    """SIGINT or SIGTERM arrived; ``signum`` says which."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = int(signum)


def _ignore_further_signals() -> None:
    # once: a second signal while the first one's cleanup runs is ignored
    for s in (signal.SIGINT, signal.SIGTERM):
        with contextlib.suppress(ValueError, OSError):   # not the main thread
            signal.signal(s, signal.SIG_IGN)


def _raise_interrupted(signum: int, frame: Any) -> None:
    if _HELD["depth"]:                  # inside signals_held: raised when it ends
        _HELD["pending"] = signum
        return
    _ignore_further_signals()
    raise Interrupted(signum)


@contextlib.contextmanager
def interrupt_handlers() -> Iterator[None]:
    """SIGINT and SIGTERM raise :class:`Interrupted` inside the block (main thread only)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    sigs = (signal.SIGINT, signal.SIGTERM)
    old = {s: signal.getsignal(s) for s in sigs}
    for s in sigs:
        signal.signal(s, _raise_interrupted)
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h if h is not None else signal.SIG_DFL)


def interrupted_status(prog: str, exc: BaseException) -> int:
    """Write the one line for an interrupted run and return its exit status (128 + signal).

    Parameters
    ----------
    prog : str
        The command, e.g. ``"granular-dos invert"``.
    exc : BaseException
        The :class:`KeyboardInterrupt` (or :class:`Interrupted`).

    Returns
    -------
    int
        130 for SIGINT, 143 for SIGTERM.
    """
    signum = getattr(exc, "signum", int(signal.SIGINT))
    name = signal.Signals(signum).name
    sys.stderr.write(f"{prog}: interrupted by {name}\n")
    return 128 + signum


@contextlib.contextmanager
def one_line_warnings(prog: str) -> Iterator[None]:
    """Python warnings shown as ``PROG: warning: MESSAGE`` (one bounded line, once each).

    Without this a warning prints its source path and line (``.../figure.py:3385:
    UserWarning: ...`` and the source line) to stderr.
    """
    seen: set[str] = set()

    def fmt(message: Any, category: Any, filename: str, lineno: int, line: Any = None) -> str:
        text = error_line(message)
        if text in seen:
            return ""
        seen.add(text)
        return f"{prog}: warning: {text}\n"

    # formatwarning, not showwarning: warnings recorded (catch_warnings(record=True),
    # pytest.warns) are left alone, only printed ones take this form
    old = warnings.formatwarning
    warnings.formatwarning = fmt
    try:
        yield
    finally:
        warnings.formatwarning = old


def one_line_usage_errors(parser: Any) -> Any:
    """Make an ``argparse`` parser report a usage error as one line (exit status 2).

    argparse prints the whole usage text before its message; a command of this
    project prints ``PROG: error: MESSAGE (see --help)`` instead. The parser is
    changed in place (its ``error`` method) and returned.

    Parameters
    ----------
    parser : argparse.ArgumentParser

    Returns
    -------
    argparse.ArgumentParser
    """
    def error(message: str) -> None:
        sys.stderr.write(f"{parser.prog}: error: {error_line(message)} (see --help)\n")
        raise SystemExit(2)

    parser.error = error
    return parser


def interruptible(prog: str) -> Callable[[Callable[..., int]], Callable[..., int]]:
    """Decorate a command's ``main``: SIGINT/SIGTERM end it with one line, exit 130/143.

    Python warnings are shown as one line each (:func:`one_line_warnings`).

    Parameters
    ----------
    prog : str
        The command's name for the message.

    Returns
    -------
    callable
        The decorator.
    """
    def deco(main: Callable[..., int]) -> Callable[..., int]:
        @functools.wraps(main)
        def wrapper(*args: Any, **kwargs: Any) -> int:
            try:
                with interrupt_handlers(), one_line_warnings(prog):
                    return main(*args, **kwargs)
            except KeyboardInterrupt as exc:
                return interrupted_status(prog, exc)
            except ImportError as exc:      # a signal inside an extension's initialisation
                cause = interrupt_of(exc)
                if cause is None:
                    raise
                return interrupted_status(prog, cause)
        return wrapper
    return deco
