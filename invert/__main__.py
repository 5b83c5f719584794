"""``python -m invert FILE ...``: the same as ``granular-dos invert FILE ...``."""

import sys

from invert.cli.invert import main

sys.exit(main())
