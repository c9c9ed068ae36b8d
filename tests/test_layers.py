"""The packages' layers, checked on the source (ast, nothing imported): kitbase -> kittiprep.io ->
kittiprep's stages -> semidepth -> pipelines; a module imports only from its own layer or below."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def imports(package: str) -> dict[str, set[str]]:
    """Every module of ``package`` (a folder under the root, e.g. ``kittiprep/audit``) and the
    absolute names it imports, at module level or inside functions."""
    found = {}
    for path in sorted((ROOT / package).rglob("*.py")):
        rel = path.relative_to(ROOT).with_suffix("")
        module_parts = list(rel.parts[:-1]) if rel.name == "__init__" else list(rel.parts)
        names = set()
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                names.update(alias.name for alias in node.names)
            elif isinstance(node, ast.ImportFrom):
                if node.level:  # relative: resolved against this module's package
                    package_parts = module_parts if rel.name == "__init__" else module_parts[:-1]
                    base = package_parts[: len(package_parts) - node.level + 1]
                    names.add(".".join(base + ([node.module] if node.module else [])))
                else:
                    names.add(node.module)
        found[str(path.relative_to(ROOT))] = names
    assert found, f"no modules under {package}"
    return found


def offenders(package: str, forbidden: tuple[str, ...]) -> list[str]:
    return sorted(
        f"{module} imports {name}"
        for module, names in imports(package).items()
        for name in names
        if any(name == f or name.startswith(f + ".") for f in forbidden)
    )


def test_imports_are_read_from_the_source():
    names = imports("kittiprep/audit")["kittiprep/audit/labels.py"]
    assert "kittiprep.io.layout" in names and "kittiprep.agreement" in names


def test_kitbase_imports_no_project_package():
    assert offenders("kitbase", ("kittiprep", "semidepth", "pipelines")) == []


def test_kittiprep_imports_neither_semidepth_nor_pipelines():
    assert offenders("kittiprep", ("semidepth", "pipelines")) == []


def test_audit_does_not_import_the_synthetic_world():
    assert offenders("kittiprep/audit", ("kittiprep.synth",)) == []


def test_only_kittiprep_s_command_line_imports_its_commands():
    found = [
        o
        for o in offenders("kittiprep", ("kittiprep.commands",))
        if not o.startswith(("kittiprep/commands/", "kittiprep/cli.py"))
    ]
    assert found == []


def test_kittiprep_io_imports_no_stage():
    stages = ("kittiprep.geometry", "kittiprep.project", "kittiprep.audit", "kittiprep.cache", "kittiprep.synth")
    assert offenders("kittiprep/io", stages + ("kittiprep.commands",)) == []


def test_semidepth_imports_no_pipeline():
    assert offenders("semidepth", ("pipelines",)) == []


def test_semidepth_imports_no_kittiprep_command():
    assert offenders("semidepth", ("kittiprep.commands",)) == []
