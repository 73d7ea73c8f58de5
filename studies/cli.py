"""``rtctl study NAME``: the studies' command, registered with ``rtctl`` by this package (the
``rtctl.commands`` entry point); each study's own options are its ``cli`` module's."""

from __future__ import annotations

import argparse

from rtctl.cli_support import extra

STUDIES = ("accuracy", "shared-autonomy", "intent", "belief")


def _cmd_study(args: argparse.Namespace) -> int:
    module = extra(f"studies.{args.study.replace('-', '_')}.cli", "all", "study")
    return int(module.main(args.args))


def register(sub) -> None:
    """Add ``rtctl study`` to the ``rtctl`` subcommands ``sub``."""
    s = sub.add_parser(
        "study",
        help="reproduce one of the paper's experiments (accuracy, shared-autonomy, intent)",
        description=(
            "Run one of the paper's studies end to end and write "
            "results/studies/study_NAME.{json,md} and its figures, the paper's numbers beside "
            "ours. `rtctl study NAME --help` lists a study's options; --quick is a small "
            "version for tests."
        ),
    )
    s.add_argument("study", choices=STUDIES, help="which study")
    s.add_argument("args", nargs=argparse.REMAINDER, help="the study's own options")
    s.set_defaults(func=_cmd_study)
