"""The studies package stays in small pieces: no module over ~500 lines, no function over
~120 lines (argparse builders aside), studies never imported from rtctl, and nothing
repeated that has one home (file hashes, argparse int types, the statistics)."""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
STUDIES = sorted((ROOT / "studies").rglob("*.py"))
MAX_MODULE_LINES = 500
MAX_FUNCTION_LINES = 120


def _functions(tree: ast.AST):
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            yield node


@pytest.mark.parametrize("path", STUDIES, ids=lambda p: str(p.relative_to(ROOT)))
def test_module_is_small(path):
    assert len(path.read_text().splitlines()) <= MAX_MODULE_LINES


@pytest.mark.parametrize("path", STUDIES, ids=lambda p: str(p.relative_to(ROOT)))
def test_functions_are_short_outside_argparse_builders(path):
    long = [
        f"{f.name} ({f.end_lineno - f.lineno + 1} lines)"
        for f in _functions(ast.parse(path.read_text()))
        if f.name != "build_parser" and f.end_lineno - f.lineno + 1 > MAX_FUNCTION_LINES
    ]
    assert not long


def test_rtctl_never_imports_studies_except_the_cli_loader():
    for path in sorted((ROOT / "rtctl").rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module:
                names = [node.module]
            assert not any(n == "studies" or n.startswith("studies.") for n in names), path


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
