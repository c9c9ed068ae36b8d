"""Each option of evaluate, predict and export-gt is one field of one option dataclass, and each
such field is one flag: the flags argparse offers and the fields declared are the same sets."""

from __future__ import annotations

import argparse
import dataclasses
import importlib
from pathlib import Path

import pytest

from kitbase.options import flag_name, flags
from semidepth.cli import build_parser

COMMANDS = {
    "evaluate": "semidepth.commands.evaluate",
    "predict": "semidepth.commands.predict",
    "export-gt": "semidepth.commands.export_gt",
}


def _subparser(name: str) -> argparse.ArgumentParser:
    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    return sub.choices[name]


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_each_flag_is_one_field_and_each_field_one_flag(command):
    order = importlib.import_module(COMMANDS[command]).HELP_ORDER
    listed = [(cls, name) for cls, names in order for name in names]
    assert len(listed) == len(set(listed)), "a field listed twice"
    classes = {cls for cls, _ in listed}
    declared = {(cls, name) for cls in classes for name in flags(cls)}
    # Every option field of the command's classes is listed, but for those another command owns.
    fields_by_flag = {flag_name(cls, name): (cls, name) for cls, name in listed}
    assert len(fields_by_flag) == len(listed), "two fields share a flag"
    offered = {
        s for a in _subparser(command)._actions for s in a.option_strings if s.startswith("--") and s != "--help"
    }
    assert offered == set(fields_by_flag)
    unlisted = declared - set(listed)
    assert all(cls.__name__ in ("Running",) for cls, _ in unlisted), unlisted


def test_every_field_of_evaluates_classes_is_a_flag():
    from semidepth.commands.evaluate import HELP_ORDER, OPTION_CLASSES

    listed = {(cls, name) for cls, names in HELP_ORDER for name in names}
    for cls in OPTION_CLASSES:
        assert {(cls, f.name) for f in dataclasses.fields(cls)} == {(cls, n) for n in flags(cls)} <= listed


def test_flags_not_given_take_the_fields_defaults():
    from semidepth.commands.evaluate import Given
    from semidepth.evaluation.frames import Roots
    from semidepth.evaluation.protocol import Choices
    from semidepth.evaluation.report import Running

    args = build_parser().parse_args(["evaluate", "--checkpoint", "m.pt", "--split", "s.txt"])
    g = Given.read(args)
    assert (g.choices, g.roots, g.running) == (Choices(), Roots(), Running())
    assert g.options.checkpoint == Path("m.pt") and g.options.metrics == "paper" and not g.options.strict
    args = build_parser().parse_args(
        [
            "evaluate",
            "--predictions",
            "p.npy",
            "--split",
            "s.txt",
            "--kb-crop",
            "--quiet",
            "--truth",
            "t",
            "--min-depth",
            "0.5",
        ]
    )
    g = Given.read(args)
    assert g.choices.kb_crop is True and g.choices.min_depth == 0.5 and g.running.progress is False
    assert g.roots.dense == Path("t") and g.options.prediction_kind == "disparity"


def test_required_flags_are_refused_missing(capsys):
    with pytest.raises(SystemExit):
        build_parser().parse_args(["export-gt", "--protocol", "eigen", "--split", "s.txt"])
    assert "the following arguments are required: --out" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        build_parser().parse_args(["predict", "a.png", "--out", "o"])
    assert "the following arguments are required: --checkpoint" in capsys.readouterr().err
