"""Reports of an inversion: report.json, modes.csv, dos.csv, report.md, report.html, summary.

Machine-readable files (``report.json``, ``modes.csv``, ``dos.csv``) are in SI
units and the e^{-iωt} convention (docs/outputs.md, docs/conventions.md);
human-readable ones (Markdown, HTML, the terminal summary) are in the input's
units: with cyclic frequency f in kHz, ξ is quoted as 2πξ in ms, so that the
circle of Eq. 11 of Johnson, Hu & Makse, PRE 91, 062208 (2015) reads
|f + i/(2πξ)| = 1/(2πξ).

Everything here works on plain data: the report dict (what ``report.json``
holds) and the per-mode and DOS tables; no fitting happens in this package.
By role: :mod:`invert.report.files` (report.json, the CSV text, reading modes.csv
back), :mod:`invert.report.summary` (numbers and sentences for people, the
terminal summary), :mod:`invert.report.tables` (the tables of the pages) and
:mod:`invert.report.pages` (report.md, report.html). Tables, style sheet and number
formatting are :mod:`invert.common.render`; units :mod:`invert.common.units`.
"""

from invert.report.files import SCHEMA, build_report, read_modes_table, table_csv
from invert.report.pages import REPORT_MAX_ROWS, render_html, render_markdown
from invert.report.summary import format_summary, localise_reason, xi_text
from invert.report.tables import FIGURE_CAPTIONS

__all__ = [
    "FIGURE_CAPTIONS",
    "REPORT_MAX_ROWS",
    "SCHEMA",
    "build_report",
    "format_summary",
    "localise_reason",
    "read_modes_table",
    "render_html",
    "render_markdown",
    "table_csv",
    "xi_text",
]
