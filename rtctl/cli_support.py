"""What every ``rtctl`` subcommand shares: an output path refused before any work, and an
optional extra imported when the subcommand runs (so ``rtctl --help`` and the deploy-side
commands never import torch)."""

from __future__ import annotations

import argparse
import importlib
import tempfile
from pathlib import Path
from types import ModuleType

from rtctl.errors import ConfigError, RtctlError


def extra(module: str, extra: str, command: str) -> ModuleType:
    """Import ``module`` for ``rtctl command``, or say which extra installs it."""
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise RtctlError(
            f"`rtctl {command}` needs the {extra} extra (pip install 'rtctl[{extra}]'): {exc}"
        ) from exc


def check_output(path: str | Path, option: str, directory: bool = False) -> Path:
    """Refuse, before any work, an output path the command could not write: an existing
    directory where a file is expected (or a file where a directory is), a path under a
    regular file, or a place that takes no new files (``/proc``, a read-only mount). Nothing
    is created or changed.

    Raises:
        ConfigError: one line naming the path and the option.
    """
    p = Path(path)
    expects = f"{option} expects a {'directory' if directory else 'file'}"
    if p.exists():
        if directory and not p.is_dir():
            raise ConfigError(f"{p}: exists and is not a directory; {expects}")
        if not directory and p.is_dir():
            raise ConfigError(f"{p}: is a directory; {expects}")
        if not directory:
            try:
                open(p, "ab").close()  # opening to append changes nothing
            except OSError as exc:
                raise ConfigError(f"{p}: cannot be written ({exc.strerror}); {expects}") from None
            return p
    anchor = p if p.is_dir() else p.parent
    while not anchor.exists() and anchor != anchor.parent:
        anchor = anchor.parent
    if not anchor.is_dir():
        raise ConfigError(f"{p}: {anchor} is a file, not a directory; {expects}")
    try:
        tempfile.TemporaryFile(dir=anchor).close()
    except OSError as exc:
        raise ConfigError(
            f"{p}: {anchor} takes no new files ({exc.strerror}); {expects} where you can write"
        ) from None
    return p


class DefaultsFormatter(argparse.HelpFormatter):
    """``--help`` with every option's default: appended as "(default: X)" where the help
    does not already say it, and where there is one (not None, not a flag's False)."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        if (
            "default" not in text
            and not any(action.default is v for v in (None, False, argparse.SUPPRESS))
            and action.option_strings
            and action.nargs != 0
        ):
            text += " (default: %(default)s)"
        return text


def with_defaults(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """``parser`` and every subcommand's parser under it, formatted by
    :class:`DefaultsFormatter`."""
    parser.formatter_class = DefaultsFormatter
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for child in action.choices.values():
                with_defaults(child)
    return parser


class Interrupted(Exception):
    """A run stopped by Ctrl-C or SIGTERM; the message says what was kept and how to go on."""


#: Image formats ``--figure`` can write (matplotlib's, by file suffix; none means PNG).
FIGURE_SUFFIXES: tuple[str, ...] = ("", ".png", ".pdf", ".svg", ".svgz", ".jpg", ".jpeg")
FIGURE_SUFFIXES += (".eps", ".ps", ".tif", ".tiff", ".webp")
