"""``python -m studies.intent``: the same as ``rtctl study intent``."""

import sys

from studies.intent.cli import main

sys.exit(main())
