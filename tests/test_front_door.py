"""The README is the front door: short, every command in it works as written, every number in it
comes from a results file, and nothing in it or in the docs points outside the repository."""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

from benchmarks import results_index

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
DOCS = sorted((ROOT / "docs").glob("*.md"))
#: Where a bash block in the README is not run here, the line above it says why.
NOT_RUN = "<!-- not run by the tests:"
#: Facts of the design (not measurements) the README may state with a decimal point.
FACTS = {"1.2": "the prediction horizon [s]", "3.10": "the oldest Python"}
#: Paths of notes that live beside a developer's checkout, never in a clone.
OUTSIDE = re.compile(r"\.\./shared|\bspecs/[a-z-]+\.md|\bDESIGN\.md|\bSTYLE\.md")


def _blocks(text: str, lang: str) -> list[tuple[str, str]]:
    """``(the line before, body)`` of every fenced block in ``lang``."""
    out, lines = [], text.splitlines()
    i = 0
    while i < len(lines):
        if lines[i].strip() == f"```{lang}":
            j = lines.index("```", i + 1)
            out.append((lines[i - 1] if i else "", "\n".join(lines[i + 1 : j])))
            i = j
        i += 1
    return out


def _prose(text: str) -> str:
    """The README without its fenced blocks, HTML comments and the generated table."""
    text = re.sub(r"```.*?```", "", text, flags=re.S)
    start, end = text.find(results_index.BEGIN), text.find(results_index.END)
    text = text[:start] + text[end:]
    return re.sub(r"<!--.*?-->", "", text, flags=re.S)


def test_the_readme_is_short():
    n = len(README.read_text().splitlines())
    assert n <= 300, f"README.md has {n} lines; the rest belongs in docs/"


def test_nothing_points_outside_the_repository():
    tracked = subprocess.run(
        ["git", "ls-files", "*.py", "*.md", "Makefile", "*.toml"],
        capture_output=True,
        text=True,
        cwd=ROOT,
        check=True,
    ).stdout.split()
    texts = {Path(f): (ROOT / f).read_text() for f in tracked if (ROOT / f).is_file()}
    texts.update({p.relative_to(ROOT): p.read_text() for p in [README, *DOCS]})
    hits = [
        f"{f}:{n}: {line.strip()}"
        for f, text in texts.items()
        if f.parts[0] not in ("results", "recordings") and f.name != "CHANGELOG.md"
        for n, line in enumerate(text.splitlines(), 1)
        if OUTSIDE.search(line) and f != Path(__file__).relative_to(ROOT)
    ]
    assert not hits, "\n".join(hits)


@pytest.mark.parametrize(
    "doc", [README, *DOCS, ROOT / "results" / "README.md"], ids=lambda p: p.name
)
def test_every_relative_link_resolves(doc):
    links = re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", doc.read_text())
    missing = [link for link in links if "://" not in link and not (doc.parent / link).exists()]
    assert not missing, f"{doc.relative_to(ROOT)} links to what is not there: {missing}"


def test_the_results_index_and_the_readme_table_are_up_to_date():
    assert results_index.main(["--check"]) == 0


def test_every_results_file_is_indexed():
    index = (ROOT / "results" / "README.md").read_text()
    missing = [
        str(p.relative_to(ROOT / "results"))
        for p in results_index.files()
        if f"({p.parent.name}/{p.name}" not in index
    ]
    assert not missing, missing


def test_every_number_in_the_readme_is_in_the_index():
    index = (ROOT / "results" / "README.md").read_text()
    numbers = re.findall(r"(?<![\w.])(\d+\.\d+|\d+(?= ?%))", _prose(README.read_text()))
    stray = sorted({x for x in numbers if x not in FACTS and x not in index})
    assert not stray, f"README numbers no results file gives (through the index): {stray}"


def test_the_demo_changes_nothing_on_the_system_and_the_tests_say_what_they_install():
    demo = subprocess.run(
        ["make", "-n", "demo"], capture_output=True, text=True, cwd=ROOT, check=True
    ).stdout
    assert "apt-get" not in demo and "chromium" not in demo.lower()
    test = subprocess.run(
        ["make", "-n", "test"], capture_output=True, text=True, cwd=ROOT, check=True
    ).stdout
    assert "apt-get" in test and "installing Debian's chromium" in test


def test_every_bash_block_is_run_or_says_why_not():
    for before, body in _blocks(README.read_text(), "bash"):
        if before.startswith(NOT_RUN):
            assert before.rstrip().endswith("-->") and len(before) > len(NOT_RUN) + 8
        else:
            assert all(line.startswith(".venv/bin/") for line in body.splitlines() if line), body


def _run_line(line: str, cwd: Path) -> subprocess.CompletedProcess:
    argv = shlex.split(line, comments=True)
    bin_dir = Path(sys.executable).parent
    argv[0] = str(bin_dir / argv[0].removeprefix(".venv/bin/"))
    env = dict(os.environ, PATH=f"{bin_dir}{os.pathsep}{os.environ.get('PATH', '')}")
    return subprocess.run(argv, capture_output=True, text=True, cwd=cwd, env=env, timeout=300)


@pytest.mark.slow  # the README's runnable blocks: a generation, an evaluation, two HIL rounds
def test_the_readmes_commands_run_as_written(tmp_path):
    ran = 0
    for before, body in _blocks(README.read_text(), "bash"):
        if before.startswith(NOT_RUN):
            continue
        for line in filter(None, body.splitlines()):
            r = _run_line(line, tmp_path)
            assert r.returncode == 0, f"{line}\n{r.stdout[-2000:]}\n{r.stderr[-2000:]}"
            ran += 1
    assert ran >= 4  # the fault-injected HIL round, generate, data info, evaluate
    r = _run_line(".venv/bin/rtctl --help", tmp_path)
    assert r.returncode == 0 and "generate" in r.stdout and "evaluate" in r.stdout


def test_the_embedding_example_runs_as_written_from_another_directory(tmp_path):
    (before, code), *_ = [b for b in _blocks(README.read_text(), "python")]
    script = tmp_path / "embed.py"
    script.write_text(code)
    r = subprocess.run(
        [sys.executable, str(script)], capture_output=True, text=True, cwd=tmp_path, timeout=300
    )
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith("OK goal belief") and "predicted 1.2 s ahead" in r.stdout
    assert "fault" not in r.stdout


def test_every_benchmark_module_is_in_the_benchmarks_doc():
    doc = (ROOT / "docs" / "benchmarks.md").read_text()
    names = [p.stem for p in (ROOT / "benchmarks").glob("*.py") if not p.stem.startswith("_")]
    assert names and not [n for n in names if f"`{n}`" not in doc]
