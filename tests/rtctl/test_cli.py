import json
import subprocess
import sys

import pytest

from rtctl.cli import build_parser, main
from tests.conftest import REFERENCE


def test_help_lists_subcommands(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert "generate" in out and "data" in out


@pytest.mark.parametrize("bad", ["0", "-3", "1.5", "ten"])
def test_generate_rejects_bad_counts(bad, capsys):
    with pytest.raises(SystemExit) as exc:
        build_parser().parse_args(["generate", "--n", bad, "--out", "x"])
    assert exc.value.code == 2
    assert "positive integer" in capsys.readouterr().err


def test_generate_rejects_negative_seed(capsys):
    with pytest.raises(SystemExit):
        build_parser().parse_args(["generate", "--n", "3", "--out", "x", "--seed", "-1"])
    assert "integer >= 0" in capsys.readouterr().err


@pytest.mark.skipif(not REFERENCE.is_file(), reason="data/authors_generator_200.npz not placed")
def test_data_info_on_reference(capsys):
    assert main(["data", "info", str(REFERENCE)]) == 0
    out = capsys.readouterr().out
    assert "trajectories      200" in out and "median 94" in out
    assert main(["data", "info", str(REFERENCE), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["statistics"]["count"] == 200


def test_data_info_missing_path_is_one_clear_line(tmp_path, capsys):
    assert main(["data", "info", str(tmp_path / "none.npz")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "none.npz: no such file" in err[0]


def test_console_script_runs():
    r = subprocess.run(
        [sys.executable, "-m", "rtctl.cli", "--help"], capture_output=True, text=True, check=True
    )
    assert "generate" in r.stdout


@pytest.mark.parametrize(
    ("extra", "epochs"),
    [([], 10), (["--max-minutes", "2"], 1_000_000), (["--max-minutes", "2", "--epochs", "3"], 3)],
)
def test_max_minutes_alone_trains_until_the_cap_not_a_hidden_epoch_count(extra, epochs):
    """`rtctl train --max-minutes 2` used to stop after the default 10 epochs (70 s)."""
    from export.cli import _epochs

    args = build_parser().parse_args(["train", "--data", "d", "--out", "o", *extra])
    assert _epochs(args) == epochs


def test_train_help_shows_its_defaults(capsys):
    with pytest.raises(SystemExit):
        main(["train", "--help"])
    out = " ".join(capsys.readouterr().out.split())
    for text in ("default 10; with --max-minutes alone, until the time cap", "(default 256)"):
        assert text in out


def _options_without_their_default(parser) -> list[list[str]]:
    """The options of ``parser`` that have a default its ``--help`` does not give."""
    import argparse

    text = " ".join(parser.format_help().split())
    return [
        a.option_strings
        for a in parser._actions
        if a.option_strings
        and a.nargs != 0
        and not any(a.default is v for v in (None, False, argparse.SUPPRESS))
        and "default" not in " ".join((a.help or "").split())
        and f"(default: {a.default})" not in text
    ]


def test_every_option_with_a_default_shows_it_in_help():
    """``--help`` of every subcommand gives each option's default (0 included)."""
    import argparse

    from rtctl.cli import build_parser

    parser = build_parser()
    (sub,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    for name, child in sub.choices.items():
        assert _options_without_their_default(child) == [], name


@pytest.mark.parametrize("name", ["accuracy", "belief", "intent", "shared_autonomy"])
def test_every_studys_options_show_their_defaults_in_help(name):
    """``rtctl study NAME --help`` (each study's own parser) gives each option's default."""
    import importlib

    pytest.importorskip("torch")
    pytest.importorskip("pybullet")
    parser = importlib.import_module(f"studies.{name}.cli").build_parser()
    assert _options_without_their_default(parser) == []
