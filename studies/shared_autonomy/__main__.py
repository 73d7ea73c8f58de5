"""``python -m studies.shared_autonomy``: the same as ``rtctl study shared-autonomy``."""

import sys

from studies.shared_autonomy.cli import main

sys.exit(main())
