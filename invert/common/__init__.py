"""The shared layer of granular-dos: no physics, and imports nothing else of the project.

:mod:`invert.common.errors` — the errors and warnings (one each) and their exit statuses;
:mod:`invert.common.units` — every unit table and factor once (frequency units, ``KHZ``,
display units, ξ units); :mod:`invert.common.files` — atomic writes of text, bytes,
``.npz`` and CSV, and SHA-256; :mod:`invert.common.figure_files` — the one
``save_figure``; :mod:`invert.common.jsonio` — the one JSON encoder;
:mod:`invert.common.versions` — the one ``__version__`` and the software versions;
:mod:`invert.common.render` — tables, style sheet and number formatting of every report;
:mod:`invert.common.output` — the output-folder guard, all-or-nothing publication and the
SIGINT/SIGTERM handling of the commands; :mod:`invert.common.text` — user text made
harmless in Markdown, HTML, CSV and figures.
"""
