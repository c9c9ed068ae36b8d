"""Each training option is declared once, on its TrainConfig field: the command's flags, the
resume rule and its message, the presets' fields and the pipelines' override flags derive from it."""

import argparse
from dataclasses import fields
from pathlib import Path

import pytest

from kitbase.options import flag_name, flags, tagged
from semidepth.cli import build_parser
from semidepth.commands.train import COMMAND_FLAGS, config_from_args
from semidepth.train.config import (
    CONTINUES,
    DEMO,
    RESUMABLE,
    PresetOption,
    TrainConfig,
    check_resume_options,
)
from semidepth.train.session import write_config

# The fields a preset or a script sets, with no flag (a new one needs a decision either way).
NO_FLAG = {"lr_schedule_steps", "betas", "eps", "lr_milestones", "lr_gamma", "decoder_channels"}


def _train_parser() -> argparse.ArgumentParser:
    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    return sub.choices["train"]


def test_every_field_has_one_flag_and_every_flag_one_field_or_the_command():
    parser_flags = [s for a in _train_parser()._actions for s in a.option_strings if s not in ("-h", "--help")]
    assert len(parser_flags) == len(set(parser_flags))
    field_flags = {name: flag_name(TrainConfig, name) for name in flags(TrainConfig)}
    assert {f.name for f in fields(TrainConfig)} - set(field_flags) == NO_FLAG
    assert sorted(parser_flags) == sorted([*field_flags.values(), *COMMAND_FLAGS])
    assert (
        field_flags["progress"] == "--quiet" and field_flags["use_lr"] == "--no-lr" and "--no-amp" not in parser_flags
    )
    dests = {a.dest: a for a in _train_parser()._actions}
    assert set(field_flags) <= set(dests)  # each flag lands in its field's name


def test_the_resume_rule_and_its_message_come_from_the_declaration(tmp_path):
    assert RESUMABLE == tagged(TrainConfig, "resumable")
    assert set(RESUMABLE) == {
        "cache",
        "device",
        "progress",
        "val_cache",
        "val_every",
        "workers",
        "compile",
        "memory_format",
        "deterministic",
        "threads",
    }
    check_resume_options([*RESUMABLE, CONTINUES], tmp_path / "config.json")  # all accepted
    with pytest.raises(ValueError) as caught:
        check_resume_options(["lr", "threads", "use_lr"], tmp_path / "config.json", ["--preset"])
    message = str(caught.value)
    accepted = ", ".join(flag_name(TrainConfig, n) for n in RESUMABLE)
    assert f"it accepts only {accepted} and --max-steps (to continue it), not --lr, --no-lr, --preset" in message
    assert "--quiet, --val-cache, --val-every, --workers, --compile" in message
    write_config(TrainConfig(out=tmp_path, cache=Path("d.h5")))
    args = build_parser().parse_args(["train", "--resume", str(tmp_path), "--seed", "3", "--quiet"])
    with pytest.raises(ValueError, match=r"not --seed$"):
        config_from_args(args)


def test_presets_and_pipeline_flags_read_as_the_declaration_says():
    with pytest.raises(ValueError, match="not TrainConfig fields a preset sets"):
        DEMO.with_overrides(cache=Path("x.h5"))
    with pytest.raises(ValueError, match="'betas' is not a TrainConfig option"):
        PresetOption("--betas", "betas")
