"""Nothing in the studies repeats what has one home (file hashes, argparse int types, the
statistics), and each study is a package. Module and function sizes and the import layers are
checked for the whole tree in tests/test_layout.py."""

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
STUDIES = sorted((ROOT / "studies").rglob("*.py"))


def _functions(tree: ast.AST):
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            yield node


def test_one_home_for_shared_helpers():
    """File hashes come from rtctl.data, argparse int types from rtctl.argtypes, the
    statistics from studies.stats: no study defines its own."""
    homes = {"sha256": "rtctl.data.sha256_file", "_positive": "rtctl.argtypes"}
    stats = {"sign_flip_test", "paired_t", "mean_sd", "sample_sd", "bootstrap_ratio_ci"}
    for path in STUDIES:
        defined = {f.name for f in _functions(ast.parse(path.read_text()))}
        for name, home in homes.items():
            clash = {d for d in defined if d.startswith(name)}
            assert not clash, f"{path}: {clash} (use {home})"
        if path.name != "stats.py":
            assert not defined & stats, f"{path}: {defined & stats} (use studies.stats)"
        assert "_bootstrap" not in defined, path


def test_every_study_is_a_package_with_a_cli_and_a_main():
    for name in ("accuracy", "intent", "shared_autonomy"):
        d = ROOT / "studies" / name
        assert (d / "__init__.py").is_file() and (d / "cli.py").is_file()
        assert (d / "__main__.py").is_file()
