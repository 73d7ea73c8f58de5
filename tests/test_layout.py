"""The tree's shape: the import graph has no circle and follows the layers, modules and functions
stay small. Run as ``python -m tests.test_layout`` for the report (largest modules and
functions, the layer edges).

Layers, each importing only those below it (DESIGN.md, README "Architecture")::

    studies, benchmarks, examples      experiments and measurements
    hil, export                        the simulated robot and bus; training and export
    rtctl                              the deploy side (numpy, onnxruntime, Pinocchio)

``rtctl`` never imports ``hil``, ``export``, ``studies``, torch or pybullet; its CLI loads the
commands that need them lazily, inside functions (:data:`LAZY_LOADERS`).
"""

from __future__ import annotations

import ast
from collections import defaultdict
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("rtctl", "export", "hil", "studies", "benchmarks", "examples")
MAX_MODULE_LINES = 500
MAX_FUNCTION_LINES = 120
#: Functions that only declare command-line options (their length is the options' help text).
ARGPARSE_BUILDERS = ("build_parser", "_parser", "parser")
#: rtctl modules allowed to import the upper layers, inside functions only (the CLI's commands).
LAZY_LOADERS = ("rtctl/cli.py",)
FORBIDDEN_IN_RTCTL = ("hil", "export", "studies", "benchmarks", "torch", "pybullet")


def modules() -> dict[str, Path]:
    """Dotted module name -> file, for every project module."""
    out = {}
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            rel = path.relative_to(ROOT).with_suffix("")
            parts = list(rel.parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join(parts)] = path
    return out


def _type_checking_lines(tree: ast.AST) -> set[int]:
    lines: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            for sub in node.body:
                lines.update(range(sub.lineno, (sub.end_lineno or sub.lineno) + 1))
    return lines


def imports(path: Path, known: dict[str, Path]) -> list[tuple[str, int, bool]]:
    """``(module, line, at_top_level)`` of each import in ``path`` (``if TYPE_CHECKING`` ones
    excluded), resolved to the deepest project module or the top-level external name."""
    tree = ast.parse(path.read_text())
    skip = _type_checking_lines(tree)
    top = {id(n) for n in tree.body} | {
        id(s) for n in tree.body if isinstance(n, ast.Try) for s in n.body
    }
    found = []
    for node in ast.walk(tree):
        if node.lineno in skip if hasattr(node, "lineno") else False:
            continue
        names: list[str] = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [f"{node.module}.{a.name}" for a in node.names] + [node.module]
        for name in names:
            parts = name.split(".")
            prefixes = (".".join(parts[:i]) for i in range(len(parts), 0, -1))
            target = next((p for p in prefixes if p in known), parts[0])
            found.append((target, node.lineno, id(node) in top))
            if isinstance(node, ast.ImportFrom):
                break  # the deepest match of the first name says where the names come from
    return found


def graph() -> dict[str, set[str]]:
    known = modules()
    g: dict[str, set[str]] = defaultdict(set)
    for name, path in known.items():
        for target, _, _ in imports(path, known):
            if target in known and target != name:
                g[name].add(target)
    return g


def cycles(g: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(g.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(g):
        if v not in index:
            visit(v)
    return out


def long_functions(path: Path) -> list[tuple[str, int]]:
    tree = ast.parse(path.read_text())
    return [
        (f.name, (f.end_lineno or f.lineno) - f.lineno + 1)
        for f in ast.walk(tree)
        if isinstance(f, (ast.FunctionDef, ast.AsyncFunctionDef))
        and f.name not in ARGPARSE_BUILDERS
        and (f.end_lineno or f.lineno) - f.lineno + 1 > MAX_FUNCTION_LINES
    ]


def test_the_import_graph_has_no_circle():
    assert cycles(graph()) == []


def test_rtctl_imports_no_upper_layer():
    known = modules()
    bad = []
    for name, path in known.items():
        if name.split(".")[0] != "rtctl":
            continue
        lazy = str(path.relative_to(ROOT)) in LAZY_LOADERS
        for target, line, at_top in imports(path, known):
            if target.split(".")[0] in FORBIDDEN_IN_RTCTL and not (lazy and not at_top):
                bad.append(f"{path.relative_to(ROOT)}:{line} imports {target}")
    assert bad == []


def test_lower_layers_never_import_experiments():
    known = modules()
    bad = [
        f"{path.relative_to(ROOT)}:{line} imports {target}"
        for name, path in known.items()
        if name.split(".")[0] in ("hil", "export")
        for target, line, _ in imports(path, known)
        if target.split(".")[0] in ("studies", "benchmarks", "examples")
    ]
    assert bad == []


@pytest.mark.parametrize("name", sorted(modules()))
def test_modules_are_small(name):
    path = modules()[name]
    assert len(path.read_text().splitlines()) <= MAX_MODULE_LINES


@pytest.mark.parametrize("name", sorted(modules()))
def test_functions_are_short_outside_argparse_builders(name):
    assert long_functions(modules()[name]) == []


def report() -> str:
    known = modules()
    sizes = sorted(((len(p.read_text().splitlines()), n) for n, p in known.items()), reverse=True)
    funcs = sorted(
        (
            ((f.end_lineno or f.lineno) - f.lineno + 1, f"{n}.{f.name}")
            for n, p in known.items()
            for f in ast.walk(ast.parse(p.read_text()))
            if isinstance(f, (ast.FunctionDef, ast.AsyncFunctionDef))
            and f.name not in ARGPARSE_BUILDERS
        ),
        reverse=True,
    )
    g = graph()
    layer = defaultdict(set)
    for a, targets in g.items():
        for b in targets:
            if a.split(".")[0] != b.split(".")[0]:
                layer[a.split(".")[0]].add(b.split(".")[0])
    lines = [
        f"{len(known)} modules, {sum(len(v) for v in g.values())} import edges, "
        f"cycles: {cycles(g) or 'none'}",
        "layer edges: "
        + "; ".join(f"{a} -> {', '.join(sorted(b))}" for a, b in sorted(layer.items())),
        "largest modules: " + ", ".join(f"{n} {s}" for s, n in sizes[:6]),
        "longest functions: " + ", ".join(f"{n} {s}" for s, n in funcs[:6]),
    ]  # fmt: skip
    return "\n".join(lines)


if __name__ == "__main__":
    print(report())
