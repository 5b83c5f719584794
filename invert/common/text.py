"""User text (dataset names, file names, mode ids, cells) made harmless where it is shown.

No paper equation here. One helper per place the project writes user text:

* :func:`clean` — control characters (ANSI escapes, newlines, NUL, ...) replaced,
  for the terminal and everything below;
* :func:`bounded` — at most ~80 characters and "…", for echoes in error lines;
* :func:`md_escape` — Markdown: backslash-escapes the punctuation that makes
  links, images, raw HTML, emphasis, code, tables or headings
  (CommonMark allows a backslash before any ASCII punctuation);
* :func:`html_escape` — HTML text and attribute values;
* :func:`csv_cell` — spreadsheet formula injection: a text cell starting with
  ``=``, ``+``, ``-``, ``@``, tab or carriage return gets a leading ``'``
  (OWASP's advice for CSV exports), numbers and the lone ``+``/``-`` of the
  branch column aside;
* :func:`plain_text` — matplotlib: ``$`` escaped so that no mathtext is parsed.

This module imports nothing of the project outside :mod:`invert.common` (issue 13's shared
layer).
"""

from __future__ import annotations

import html
import re
from typing import Any

#: Length beyond which echoed input is cut (characters), see :func:`bounded`.
ECHO_MAX = 80

_CONTROL = re.compile(r"[\x00-\x08\x0b-\x1f\x7f-\x9f\u2028\u2029\u200e\u200f\u202a-\u202e"
                      r"\u2066-\u2069]")
_MD_SPECIAL = re.compile(r"([\\`*_\[\]<>#|!&~$])")
_FORMULA_START = ("=", "+", "-", "@", "\t", "\r")
_NUMBER = re.compile(r"^[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$")


def clean(text: Any) -> str:
    """``str(text)`` with control and bidi-override characters replaced.

    Tabs and line breaks become a space, every other control character U+FFFD,
    so an ANSI escape or a newline in a name cannot act on a terminal or start
    a new line of a report.

    Parameters
    ----------
    text : object

    Returns
    -------
    str
    """
    s = str(text).replace("\r\n", " ").replace("\n", " ").replace("\r", " ").replace("\t", " ")
    return _CONTROL.sub("\ufffd", s)


def _cut(s: str, limit: int) -> str:
    """``s`` cut to ``limit`` characters with "…" when longer."""
    return s if len(s) <= limit else s[:limit] + "…"


def bounded(text: Any, limit: int = ECHO_MAX) -> str:
    """:func:`clean` text cut to ``limit`` characters with "…" when longer.

    Parameters
    ----------
    text : object
    limit : int
        Characters kept.

    Returns
    -------
    str
    """
    s = clean(text)
    return _cut(s, limit)


def bounded_repr(value: Any, limit: int = ECHO_MAX) -> str:
    """``repr`` of a value for an error line, cut like :func:`bounded`."""
    s = repr(value)
    return _cut(s, limit)


def md_escape(text: Any) -> str:
    """Text for a Markdown table cell, heading or list item: inert and on one line.

    Parameters
    ----------
    text : object

    Returns
    -------
    str
        :func:`clean` text with ``\\ ` * _ [ ] < > # | ! & ~ $`` backslash-escaped.
    """
    return _MD_SPECIAL.sub(r"\\\1", clean(text))


def html_escape(text: Any) -> str:
    """Text for HTML (content or a quoted attribute): :func:`clean`, then ``html.escape``."""
    return html.escape(clean(text), quote=True)


def csv_cell(value: Any) -> Any:
    """A text cell made safe to open in a spreadsheet (formula injection, OWASP).

    Parameters
    ----------
    value : object
        A cell; non-strings are returned as they are.

    Returns
    -------
    object
        ``"'" + value`` when a string starts with ``= + - @``, tab or CR and is
        neither a number nor a lone ``+``/``-``; else ``value``.
    """
    if not isinstance(value, str) or not value.startswith(_FORMULA_START):
        return value
    if value in ("+", "-") or _NUMBER.match(value):
        return value
    return "'" + value


def plain_text(text: Any) -> str:
    """Text for a matplotlib label: :func:`clean`, ``$`` escaped (no mathtext).

    Parameters
    ----------
    text : object

    Returns
    -------
    str
    """
    return clean(text).replace("$", r"\$")


#: Longest error line a command prints (characters), see :func:`error_line`.
LINE_MAX = 400
_LONG_QUOTED = re.compile(r"""(['"])([^'"]{""" + str(ECHO_MAX) + r"""})[^'"]+\1""")


def error_line(message: Any, limit: int = LINE_MAX) -> str:
    """One bounded line for stderr from an error message that may echo input.

    Control characters are replaced, whitespace runs collapsed, every quoted
    echo longer than :data:`ECHO_MAX` characters cut with "…", and the whole line
    cut at ``limit`` characters (the location — file, row, column, option —
    comes first in every message, so it survives).

    Parameters
    ----------
    message : object
    limit : int

    Returns
    -------
    str
        Without a trailing newline.
    """
    s = " ".join(clean(message).split())
    s = _LONG_QUOTED.sub(lambda m: f"{m[1]}{m[2]}…{m[1]}", s)
    return _cut(s, limit)
