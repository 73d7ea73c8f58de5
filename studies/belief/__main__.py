"""``python -m studies.belief``: the goal-belief replay study (see the package doc)."""

import sys

from studies.belief.cli import main

sys.exit(main())
