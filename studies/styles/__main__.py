"""``python -m studies.styles``: the style study (see the package doc)."""

import sys

from studies.styles.cli import main

sys.exit(main())
