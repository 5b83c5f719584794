"""Writing files atomically: text, bytes, ``.npz``, CSV tables, and their SHA-256.

Every file a command writes goes through here: a temporary file beside the
destination (``.NAME.tmp-PID-HEX.SUFFIX``) renamed over it with ``os.replace``
when complete, so a reader never sees half a file and a failed write leaves the
previous file (or none). Files are created with the user's umask. Figures are
written by :mod:`invert.common.figure_files` (kept apart so that this module does
not import matplotlib, 0.4 s, for every command). No paper equation lives here;
this module imports nothing of the project.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import os
import secrets
import zipfile
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["PathLike", "atomic_path", "file_sha256", "write_bytes", "write_csv", "write_npz",
           "write_text"]

PathLike = str | os.PathLike


def _temp_sibling(path: Path, kind: str = "tmp") -> Path:
    """A fresh name beside ``path``: ``.NAME.KIND-PID-HEX`` (suffix of ``path`` kept)."""
    return path.with_name(f".{path.stem}.{kind}-{os.getpid()}-{secrets.token_hex(4)}"
                          f"{path.suffix}")


@contextlib.contextmanager
def atomic_path(path: PathLike) -> Iterator[Path]:
    """A temporary path beside ``path`` that replaces ``path`` when the block succeeds.

    For writers that want a file name (``numpy.savez``, ``scipy.sparse.save_npz``,
    ``Figure.savefig``): the temporary name keeps ``path``'s suffix. The file is
    created by the writer, so its mode follows the umask. On any exception the
    temporary file is removed and ``path`` is untouched.

    Parameters
    ----------
    path : path-like
        The destination.

    Yields
    ------
    Path
        The temporary path to write.
    """
    path = Path(path)
    tmp = _temp_sibling(path)
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()


def write_bytes(path: PathLike, data: bytes) -> Path:
    """Write bytes atomically (a temporary file beside ``path``, then ``os.replace``).

    Parameters
    ----------
    path : path-like
        Destination; its folder must exist.
    data : bytes
        Content.

    Returns
    -------
    Path
        ``path``. The file's mode follows the umask (0644 under umask 022).
    """
    with atomic_path(path) as tmp, open(tmp, "xb") as fh:
        fh.write(data)
    return Path(path)


def write_text(path: PathLike, text: str) -> Path:
    """Write UTF-8 text atomically (see :func:`write_bytes`).

    Parameters
    ----------
    path : path-like
        Destination.
    text : str
        Content (written as given: ``\\n`` line ends stay ``\\n``).

    Returns
    -------
    Path
    """
    return write_bytes(path, text.encode("utf-8"))


def write_csv(path: PathLike, frame: pd.DataFrame, *,
              header_lines: Sequence[str] = ()) -> Path:
    """Write a table as CSV atomically: ``header_lines`` first, then the frame.

    Parameters
    ----------
    path : path-like
        Destination.
    frame : pandas.DataFrame
        The table; written without its index, ``\n`` line ends.
    header_lines : sequence of str
        Lines written before the column names (without line ends), e.g. ``# unit: kHz``.

    Returns
    -------
    Path
    """
    text = "".join(f"{line}\n" for line in header_lines)
    return write_text(path, text + frame.to_csv(index=False, lineterminator="\n"))


def write_npz(path: PathLike, arrays: Mapping[str, np.ndarray]) -> Path:
    """Write an uncompressed ``.npz`` with fixed zip metadata (reproducible bytes), atomically.

    Parameters
    ----------
    path : path-like
        Destination.
    arrays : mapping of str to ndarray
        Name -> array (stored as ``NAME.npy``, no pickles), in order.

    Returns
    -------
    Path
    """
    with atomic_path(path) as tmp, zipfile.ZipFile(tmp, "x",
                                                   compression=zipfile.ZIP_STORED) as zf:
        for key, value in arrays.items():
            buf = io.BytesIO()
            np.lib.format.write_array(buf, np.ascontiguousarray(value), allow_pickle=False)
            info = zipfile.ZipInfo(f"{key}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.external_attr = 0o644 << 16
            zf.writestr(info, buf.getvalue())
    return Path(path)


def file_sha256(path: PathLike) -> str:
    """Hex SHA-256 of a file's bytes (read in 1 MiB chunks).

    Parameters
    ----------
    path : path-like
        The file.

    Returns
    -------
    str
        64 hex digits.
    """
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()
