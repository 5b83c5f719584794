"""The version of granular-dos (one place; ``pyproject.toml`` reads it) and of its software.

:func:`software_versions` reads the installed distributions' metadata
(:mod:`importlib.metadata`), so that asking for them imports none of the
libraries (lmfit and matplotlib take a second to import). No paper equation
lives here; this module imports nothing of the project.
"""

from __future__ import annotations

import importlib.metadata
import platform

__all__ = ["__version__", "distribution_version", "software_versions"]

#: The version of the ``granular-dos`` distribution (packages ``invert`` and ``simulate``).
__version__ = "0.1.0"


def distribution_version(name: str) -> str:
    """The installed version of the distribution ``name`` (``"unknown"`` if not installed).

    Parameters
    ----------
    name : str
        A distribution name, e.g. ``"numpy"``.

    Returns
    -------
    str
    """
    try:
        return importlib.metadata.version(name)
    except importlib.metadata.PackageNotFoundError:
        return "unknown"


def software_versions() -> dict[str, str]:
    """Name and versions of the software that made a report (``report.json`` "software").

    Returns
    -------
    dict of str to str
        ``name``, ``version`` (granular-dos), ``python``, ``numpy``, ``scipy``,
        ``pandas``, ``lmfit``, ``matplotlib``.
    """
    return {"name": "granular-dos", "version": __version__,
            "python": platform.python_version(),
            **{lib: distribution_version(lib)
               for lib in ("numpy", "scipy", "pandas", "lmfit", "matplotlib")}}
