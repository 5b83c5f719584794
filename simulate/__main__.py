"""``python -m simulate ...``: the same as ``granular-dos simulate ...``."""

import sys

from simulate.cli.main import main

sys.exit(main())
