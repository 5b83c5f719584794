"""Helpers shared by every granular-dos command (no physics; imports nothing of the project).

:mod:`invert.common.output` — the output-folder guard, all-or-nothing
publication, atomic file writes and the SIGINT/SIGTERM handling of the
commands; :mod:`invert.common.text` — user text made harmless in Markdown,
HTML, CSV and figures.
"""
