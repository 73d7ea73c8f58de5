"""The tree's shape: the import graph, every import counted (at module level, under
``if TYPE_CHECKING``, inside functions), has no circle and follows the layers; modules and
functions stay small; no function repeats another's statements.

    python -m tests.test_layout                  the report (layer edges, largest modules)
    python -m tests.test_layout --architecture   rewrite docs/architecture.md from the graph

Packages, each importing only those below it::

    studies, benchmarks, examples      experiments and measurements (benchmarks may use the
                                       studies' provenance helper; nothing else imports either)
    datagen                            the offline side's producer (training data)
    hil, export                        the simulated robot and bus; training and export
    rtctl                              the deploy side (numpy, onnxruntime, Pinocchio)

``rtctl`` never imports ``hil``, ``export``, ``datagen``, ``studies``, torch or pybullet; its
CLI loads the commands that need them inside functions (:data:`LAZY_LOADERS`). Inside ``hil``
the sub-packages have their own layers (:data:`HIL_LAYERS`), and the few imports of ``hil`` by
``hil`` inside a function are listed with their reason (:data:`HIL_LATE_IMPORTS`).
"""

from __future__ import annotations

import ast
import copy
import sys
from collections import defaultdict
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("rtctl", "export", "hil", "datagen", "studies", "benchmarks", "examples")
MAX_MODULE_LINES = 500
MAX_FUNCTION_LINES = 120
#: Functions that only declare command-line options (their length is the options' help text).
ARGPARSE_BUILDERS = ("build_parser", "_parser", "parser")
#: rtctl modules allowed to import the upper layers, inside functions only (the CLI's commands).
LAZY_LOADERS = ("rtctl/cli.py",)
FORBIDDEN_IN_RTCTL = ("hil", "export", "datagen", "studies", "benchmarks", "torch", "pybullet")
#: What each package may import of the project (module docstring).
PACKAGE_LAYERS = {
    "rtctl": set(),
    "export": {"rtctl"},
    "hil": {"rtctl"},
    "datagen": {"hil", "rtctl"},
    "studies": {"datagen", "hil", "export", "rtctl"},
    "benchmarks": {"studies", "datagen", "hil", "export", "rtctl"},
    "examples": {"hil", "rtctl"},
}
#: Inside hil: what each part may import of hil (each may import rtctl). The node processes
#: (``python -m hil.robot|driver|operator``) are the modules ``hil.robot``, ``hil.driver``,
#: ``hil.operator``; ``hil`` is the package's own ``__init__``.
HIL_LAYERS = {
    "hil": set(),
    "hil.bus": set(),
    "hil.world": set(),
    "hil.person": set(),
    "hil.nodes": {"hil.bus", "hil.person"},
    "hil.view": {"hil.bus"},
    "hil.human": {"hil.bus", "hil.person", "hil.nodes", "hil.view"},
    "hil.run": {"hil.bus", "hil.world", "hil.person", "hil.nodes", "hil.human", "hil.view"},
    "hil.robot": {"hil.bus", "hil.world", "hil.nodes", "hil.run"},
    "hil.driver": {"hil.bus", "hil.nodes", "hil.run"},
    "hil.operator": {"hil.bus", "hil.person", "hil.nodes"},
}
#: Third-party packages a part of hil must not import: the bus knows no physics, the world no
#: bus. (The person's allowance is :data:`PERSON_EXTERNAL`.)
HIL_FORBIDDEN_EXTERNAL = {"hil.bus": {"pybullet", "pinocchio"}, "hil.world": {"can", "cantools"}}
#: All the simulated person may import outside the standard library and rtctl.
PERSON_EXTERNAL = {"numpy"}
#: The imports of hil by hil inside a function, ``(importer, imported): reason`` (at most 15).
HIL_LATE_IMPORTS: dict[tuple[str, str], str] = {
    ("hil.human.runner", "hil.view"): "the live view is optional: without hil/view/, --view is "
    "one line of error, every other run unchanged",
}
#: Statements in a row that two functions may share before they count as one repeated
#: (names, strings and numbers aside; options and lines of output are not counted).
REPEAT_STATEMENTS = 6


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


def _type_checking_nodes(tree: ast.AST) -> set[int]:
    out: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            for sub in node.body:
                out.update(id(n) for n in ast.walk(sub))
    return out


def imports(path: Path, known: dict[str, Path]) -> list[tuple[str, int, str]]:
    """``(module, line, where)`` of every import in ``path``, resolved to the deepest project
    module or the top-level external name; ``where`` is ``"module"`` (the module's body, a
    ``try`` in it included), ``"type"`` (under ``if TYPE_CHECKING``) or ``"function"``."""
    tree = ast.parse(path.read_text())
    typing_only = _type_checking_nodes(tree)
    top = {id(n) for n in tree.body} | {
        id(s) for n in tree.body if isinstance(n, ast.Try) for s in n.body
    }
    found = []
    for node in ast.walk(tree):
        names: list[str] = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [f"{node.module}.{a.name}" for a in node.names] + [node.module]
        where = "type" if id(node) in typing_only else "module" if id(node) in top else "function"
        for name in names:
            parts = name.split(".")
            prefixes = (".".join(parts[:i]) for i in range(len(parts), 0, -1))
            target = next((p for p in prefixes if p in known), parts[0])
            found.append((target, node.lineno, where))
            if isinstance(node, ast.ImportFrom):
                break  # the deepest match of the first name says where the names come from
    return found


def graph() -> dict[str, set[str]]:
    """Module -> the project modules it imports, every import counted."""
    known = modules()
    g: dict[str, set[str]] = defaultdict(set)
    for name, path in known.items():
        for target, _, _ in imports(path, known):
            if target in known and target != name:
                g[name].add(target)
    return g


def part(module: str) -> str:
    """The layer a module belongs to: ``hil.<sub-package>`` inside hil, else its package."""
    p = module.split(".")
    return ".".join(p[:2]) if p[0] == "hil" and len(p) > 1 else p[0]


def cycles(g: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one node (Tarjan)."""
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


def part_graph(g: dict[str, set[str]]) -> dict[str, set[str]]:
    """The import graph between layers (:func:`part`), self-edges dropped."""
    out: dict[str, set[str]] = defaultdict(set)
    for a, targets in g.items():
        for b in targets:
            if part(a) != part(b):
                out[part(a)].add(part(b))
    return out


def _edges(package: str | None = None):
    """``(path, line, importer, imported, where)`` of every import of a project module or an
    external package, in ``package`` (all when ``None``)."""
    known = modules()
    for name, path in known.items():
        if package is not None and name.split(".")[0] != package:
            continue
        for target, line, where in imports(path, known):
            yield path.relative_to(ROOT), line, name, target, where


def test_the_import_graph_has_no_circle():
    """Modules, and the layers of :data:`HIL_LAYERS` and :data:`PACKAGE_LAYERS`, every import
    counted."""
    g = graph()
    assert cycles(g) == []
    assert cycles(part_graph(g)) == []


def test_packages_import_only_the_layers_below():
    known = modules()
    bad = [
        f"{path}:{line} ({a}) imports {b}"
        for path, line, a, b, _ in _edges()
        if b in known and b.split(".")[0] != a.split(".")[0]
        if b.split(".")[0] not in PACKAGE_LAYERS[a.split(".")[0]] and str(path) not in LAZY_LOADERS
    ]
    assert bad == []


def test_benchmarks_take_only_the_provenance_helper_from_studies():
    used = {b for _, _, _, b, _ in _edges("benchmarks") if b.startswith("studies")}
    assert used <= {"studies._report"}


def test_rtctl_imports_no_upper_layer():
    bad = []
    for path, line, _, target, where in _edges("rtctl"):
        lazy = str(path) in LAZY_LOADERS and where == "function"
        if target.split(".")[0] in FORBIDDEN_IN_RTCTL and not lazy:
            bad.append(f"{path}:{line} imports {target}")
    assert bad == []


def test_hil_parts_import_only_their_layers():
    known = modules()
    assert {part(m) for m in known if m.startswith("hil")} == set(HIL_LAYERS)
    bad = []
    for path, line, a, b, _ in _edges("hil"):
        pa = part(a)
        if b in known and b.startswith("hil") and part(b) != pa:
            if part(b) not in HIL_LAYERS[pa]:
                bad.append(f"{path}:{line} ({pa}) imports {b}")
        elif b not in known and b in HIL_FORBIDDEN_EXTERNAL.get(pa, ()):
            bad.append(f"{path}:{line} ({pa}) imports {b}")
    assert bad == []


def test_the_person_is_numpy_and_rtctl_facts_only():
    allowed = PERSON_EXTERNAL | set(sys.stdlib_module_names) | {"rtctl"}
    bad = [
        f"{path}:{line} imports {b}"
        for path, line, a, b, _ in _edges("hil")
        if part(a) == "hil.person" and part(b) != "hil.person" and b.split(".")[0] not in allowed
    ]
    assert bad == []


def test_hil_imports_hil_inside_a_function_only_where_listed():
    late = {
        (a, b): f"{path}:{line}"
        for path, line, a, b, where in _edges("hil")
        if where != "module" and b.startswith("hil") and b != a
    }
    assert len(HIL_LATE_IMPORTS) <= 15
    unlisted = {k: v for k, v in late.items() if k not in HIL_LATE_IMPORTS}
    stale = set(HIL_LATE_IMPORTS) - set(late)
    assert unlisted == {} and stale == set()


@pytest.mark.parametrize("name", sorted(modules()))
def test_modules_are_small(name):
    path = modules()[name]
    assert len(path.read_text().splitlines()) <= MAX_MODULE_LINES


def long_functions(path: Path) -> list[tuple[str, int]]:
    tree = ast.parse(path.read_text())
    return [
        (f.name, (f.end_lineno or f.lineno) - f.lineno + 1)
        for f in ast.walk(tree)
        if isinstance(f, (ast.FunctionDef, ast.AsyncFunctionDef))
        and f.name not in ARGPARSE_BUILDERS
        and (f.end_lineno or f.lineno) - f.lineno + 1 > MAX_FUNCTION_LINES
    ]


@pytest.mark.parametrize("name", sorted(modules()))
def test_functions_are_short_outside_argparse_builders(name):
    assert long_functions(modules()[name]) == []


# -- repeated code ---------------------------------------------------------------------------------
class _Shape(ast.NodeTransformer):
    """A statement's shape: local names, arguments, strings and numbers blanked; attribute and
    keyword names kept (they say what is called)."""

    def visit_Name(self, n: ast.Name) -> ast.AST:
        return ast.copy_location(ast.Name(id="_", ctx=n.ctx), n)

    def visit_arg(self, n: ast.arg) -> ast.AST:
        return ast.copy_location(ast.arg(arg="_"), n)

    def visit_Constant(self, n: ast.Constant) -> ast.AST:
        return ast.copy_location(ast.Constant(value=0), n)

    def visit_JoinedStr(self, n: ast.JoinedStr) -> ast.AST:
        return ast.copy_location(ast.Constant(value=0), n)


_BLOCKS = ("body", "orelse", "finalbody", "handlers")


def _is_docstring(s: ast.stmt) -> bool:
    return isinstance(s, ast.Expr) and isinstance(s.value, ast.Constant)


#: Calls that are a line of output or an option, however many come in a row.
_LISTING = {"add_argument", "print", "write"}


def _is_listing(s: ast.stmt) -> bool:
    v = s.value if isinstance(s, ast.Expr) else None
    f = v.func if isinstance(v, ast.Call) else None
    return getattr(f, "attr", None) in _LISTING or getattr(f, "id", None) in _LISTING


def _statements(stmts: list, out: list[str]) -> list[str]:
    """The shapes of ``stmts`` in reading order, a compound statement's header before its
    blocks (nested functions and classes are functions of their own)."""
    for s in stmts:
        if _is_docstring(s) or _is_listing(s) or isinstance(s, (ast.FunctionDef, ast.ClassDef)):
            continue
        head = _Shape().visit(copy.deepcopy(s))
        for b in _BLOCKS:
            if getattr(head, b, None):
                setattr(head, b, [])
        out.append(ast.dump(head))
        for b in _BLOCKS:
            _statements(getattr(s, b, None) or [], out)
    return out


def repeated_code(k: int = REPEAT_STATEMENTS) -> list[tuple[str, ...]]:
    """Functions that share ``k`` statements in a row with another function, by shape
    (:class:`_Shape`): ``[(file:function, file:function, ...), ...]``."""
    seen: dict[tuple[str, ...], set[str]] = defaultdict(set)
    for path in modules().values():
        rel = path.relative_to(ROOT)
        for f in ast.walk(ast.parse(path.read_text())):
            if isinstance(f, (ast.FunctionDef, ast.AsyncFunctionDef)):
                shapes = _statements(f.body, [])
                for i in range(len(shapes) - k + 1):
                    seen[tuple(shapes[i : i + k])].add(f"{rel}:{f.name}")
    return sorted({tuple(sorted(v)) for v in seen.values() if len(v) > 1})


@pytest.mark.slow  # ~5 s: every function of the tree compared
def test_no_function_repeats_another():
    """Six statements in a row alike in two functions (names and values aside) are one helper
    with two callers waiting to be written."""
    assert repeated_code() == []


def test_the_repeat_check_catches_a_copy(tmp_path, monkeypatch):
    """The check above is not vacuous: a copy of a real function, renamed, is caught."""
    src = (ROOT / "studies" / "jobs.py").read_text().replace("def run_jobs(", "def fan_out(")
    (tmp_path / "studies").mkdir()
    (tmp_path / "studies" / "a.py").write_text(src)
    (tmp_path / "studies" / "b.py").write_text(src.replace("bar", "progress"))
    monkeypatch.setattr(sys.modules[__name__], "ROOT", tmp_path)
    monkeypatch.setattr(sys.modules[__name__], "PACKAGES", ("studies",))
    assert repeated_code() == [("studies/a.py:fan_out", "studies/b.py:fan_out")]


# -- the report and the architecture page ----------------------------------------------------------
def test_the_architecture_page_is_current():
    """docs/architecture.md is what ``python -m tests.test_layout --architecture`` writes."""
    from tests.architecture import page

    assert (ROOT / "docs" / "architecture.md").read_text() == page()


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
    layers = part_graph(g)
    lines = [
        f"{len(known)} modules, {sum(len(v) for v in g.values())} import edges, "
        f"cycles: {cycles(g) or 'none'}",
        "layer edges: "
        + "; ".join(f"{a} -> {', '.join(sorted(b))}" for a, b in sorted(layers.items())),
        "largest modules: " + ", ".join(f"{n} {s}" for s, n in sizes[:6]),
        "longest functions: " + ", ".join(f"{n} {s}" for s, n in funcs[:6]),
    ]  # fmt: skip
    return "\n".join(lines)


if __name__ == "__main__":
    if "--architecture" in sys.argv[1:]:
        from tests.architecture import page

        out = ROOT / "docs" / "architecture.md"
        out.parent.mkdir(exist_ok=True)
        out.write_text(page())
        print(f"wrote {out.relative_to(ROOT)}")
    else:
        print(report())
