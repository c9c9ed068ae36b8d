"""The repository's layout rules: tests reach bench/ only by running its scripts, the README
stays a guide, and the results index names every results file."""

from __future__ import annotations

import ast
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def _imported_modules(path: Path) -> set[str]:
    out = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.add(node.module)
    return out


def test_no_test_imports_bench():
    tests = sorted((REPO / "tests").rglob("*.py"))
    assert len(tests) > 50  # the whole suite is read, not an empty folder
    offenders = {
        str(p.relative_to(REPO)): sorted(m for m in _imported_modules(p) if m.split(".")[0] == "bench") for p in tests
    }
    assert {p: m for p, m in offenders.items() if m} == {}


def test_the_readme_is_a_short_guide_with_both_quick_starts():
    readme = (REPO / "README.md").read_text()
    assert len(readme.encode()) <= 10_000, len(readme.encode())
    assert "bash scripts/demo.sh" in readme and "bash scripts/test.sh" in readme
    assert (REPO / "scripts" / "demo.sh").is_file() and (REPO / "scripts" / "test.sh").is_file()


def test_the_results_index_links_every_results_file():
    results = REPO / "bench" / "results"
    index = (results / "README.md").read_text()
    files = sorted(p.name for p in results.iterdir() if p.is_file() and p.name != "README.md")
    assert len(files) >= 10
    assert [f for f in files if f"]({f})" not in index] == []
