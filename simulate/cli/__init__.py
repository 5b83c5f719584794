"""``granular-dos simulate ...`` and ``granular-dos validate``: the command-line layer.

Each command parses its arguments and calls the library; nothing outside this package
imports argparse.
"""
