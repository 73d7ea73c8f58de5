"""``python -m studies.accuracy``: the same as ``rtctl study accuracy``."""

import sys

from studies.accuracy.cli import main

sys.exit(main())
