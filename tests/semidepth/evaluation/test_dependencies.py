"""Evaluation imports nothing from the trainer, and the models nothing from kittiprep (lazy imports included)."""

from __future__ import annotations

import re
from pathlib import Path

SEMIDEPTH = Path(__file__).resolve().parents[3] / "semidepth"


def _naming(folder: Path, package: str) -> list[str]:
    pattern = re.compile(rf"^\s*(from|import)\s+{re.escape(package)}\b", re.MULTILINE)
    return sorted(p.name for p in folder.rglob("*.py") if pattern.search(p.read_text()))


def test_evaluation_imports_nothing_from_semidepth_train():
    assert len(list((SEMIDEPTH / "evaluation").glob("*.py"))) >= 5
    assert _naming(SEMIDEPTH / "evaluation", "semidepth.train") == []


def test_models_import_nothing_from_kittiprep():
    assert _naming(SEMIDEPTH / "models", "kittiprep") == []
    assert _naming(SEMIDEPTH / "train", "semidepth.train") != []  # the pattern finds imports where there are some


def test_semidepth_imports_nothing_from_kittiprep_commands():
    assert _naming(SEMIDEPTH, "kittiprep.commands") == []
    assert _naming(SEMIDEPTH, "kittiprep.io") != []  # the pattern finds imports where there are some
