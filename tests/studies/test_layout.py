"""Each study is a package with a command line and a ``__main__``. Repeated code, module and
function sizes and the import layers are checked for the whole tree in tests/test_layout.py."""

from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def studies() -> list[Path]:
    """Every folder of studies/ that holds Python code."""
    return sorted(d for d in (ROOT / "studies").iterdir() if d.is_dir() and any(d.glob("*.py")))


def test_every_study_is_a_package_with_a_cli_and_a_main():
    found = studies()
    assert {d.name for d in found} >= {"accuracy", "belief", "intent", "shared_autonomy", "styles"}
    for d in found:
        assert (d / "__init__.py").is_file() and (d / "cli.py").is_file(), d
        assert (d / "__main__.py").is_file(), d
