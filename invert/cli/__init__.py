"""The command-line layer of granular-dos: every command parses its arguments and makes one
library call.

:mod:`invert.cli.dispatcher` is the ``granular-dos`` console script (it imports a command's
module only when that command is asked for); :mod:`invert.cli.invert` is
``granular-dos invert`` (:func:`invert.analysis.analyze` and the reports);
:mod:`invert.cli.common` holds what every command shares — the standard options, threads,
the exit statuses and the one last line of defence (:func:`~invert.cli.common.guarded`)
that turns an error into one line on stderr and an exit status. ``granular-dos poles`` is
:mod:`invert.poles.cli`. Library modules never import this package.
"""
