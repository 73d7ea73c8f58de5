"""``python -m hil.run``: :func:`hil.run.cli.main`."""

from hil.run.cli import main

raise SystemExit(main())
