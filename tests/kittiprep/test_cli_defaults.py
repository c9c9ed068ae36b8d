"""The subcommands take their flags and defaults from their configurations, and show the defaults in --help."""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import pytest

from kitbase.options import flag_name, flags, given
from kittiprep.audit.config import AuditConfig
from kittiprep.cache.config import CacheConfig
from kittiprep.cli import build_parser
from kittiprep.commands.stages import AuditCommand, CacheCommand, ProjectCommand
from kittiprep.commands.synth import MirrorCommand, SynthCommand
from kittiprep.lidar_maps import ProjectionSpec
from kittiprep.project.config import ProjectConfig
from kittiprep.synth.config import SynthConfig
from kittiprep.synth.mirror import MirrorConfig

# command: (its configuration, the flags of no field of it, the configuration's fields without a flag)
DECLARED = {
    "cache": (CacheConfig, CacheCommand, {"projection"}),
    "project": (ProjectConfig, ProjectCommand, {"projection", "kind"}),
    "audit-occlusions": (AuditConfig, AuditCommand, {"projection", "min_depth"}),
}
UNPROJECTED = {"synth": (SynthConfig, SynthCommand), "synth-mirror": (MirrorConfig, MirrorCommand)}
PROJECTION_FLAGS = ["--deskew", "--no-deskew", "--velocity-model"]  # ProjectionSpec's, in every command above


def _subparser(command: str) -> argparse.ArgumentParser:
    (sub,) = [a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction)]
    return sub.choices[command]


@pytest.mark.parametrize("command", DECLARED)
def test_every_flag_is_one_declared_field_and_every_field_one_flag(command):
    config, command_flags, unflagged = DECLARED[command]
    shown = [s for a in _subparser(command)._actions for s in a.option_strings if s not in ("-h", "--help")]
    declared = [flag_name(cls, f) for cls in (config, ProjectionSpec, command_flags) for f in flags(cls)]
    assert sorted(shown) == sorted(declared + ["--no-deskew"])  # --no-deskew: ProjectionSpec.deskew's other flag
    assert len(set(shown)) == len(shown)
    assert {f.name for f in dataclasses.fields(config)} - set(flags(config)) == unflagged
    assert [flag_name(ProjectionSpec, f) for f in flags(ProjectionSpec)] == ["--deskew", "--velocity-model"]


@pytest.mark.parametrize("command", UNPROJECTED)
def test_every_synth_flag_is_one_declared_field_and_every_field_one_flag(command):
    config, command_flags = UNPROJECTED[command]
    shown = [s for a in _subparser(command)._actions for s in a.option_strings if s not in ("-h", "--help")]
    declared = [flag_name(cls, f) for cls in (config, command_flags) for f in flags(cls)]
    assert shown == declared  # one flag per field, in the order of declaration (as --help lists them)
    assert set(flags(config)) == {f.name for f in dataclasses.fields(config)}


def test_synth_flags_give_their_fields():
    args = build_parser().parse_args(["synth", "--out", "o", "--frames", "3", "--no-gray-cameras", "--quiet"])
    assert SynthConfig(**given(args, SynthConfig)) == SynthConfig(out=Path("o"), frames=3, gray_cameras=False)
    assert SynthCommand(**given(args, SynthCommand)).quiet
    argv = ["synth-mirror", "--out", "m", "--split", "a.txt", "--split", "b.txt", "--no-moving-vehicles"]
    args = build_parser().parse_args(argv)
    cfg = MirrorConfig(**given(args, MirrorConfig))
    assert cfg.splits == (Path("a.txt"), Path("b.txt")) and not cfg.moving_vehicles and cfg.frames_per_drive == 2
    assert MirrorCommand(**given(args, MirrorCommand)) == MirrorCommand()


def test_a_command_line_of_required_flags_builds_the_default_configuration():
    args = build_parser().parse_args(["cache", "--raw", "r", "--out", "o.h5"])
    assert given(args, CacheConfig) == {"raw": Path("r"), "out": Path("o.h5")}
    assert given(args, ProjectionSpec) == {} and CacheCommand(**given(args, CacheCommand)) == CacheCommand()
    args = build_parser().parse_args(["project", "--drive", "d", "--out", "o", "--cams", "2", "--no-deskew"])
    assert given(args, ProjectConfig) == {"drive": Path("d"), "out": Path("o"), "cams": (2,)}
    assert given(args, ProjectionSpec) == {"deskew": False}
    args = build_parser().parse_args(["project", "--drive", "d", "--out", "o", "--filter-occlusions", "--deskew"])
    assert given(args, ProjectCommand) == {"occlusion_method": "scan"} and given(args, ProjectionSpec) == {
        "deskew": True
    }


@pytest.mark.parametrize(
    "argv, message",
    [
        (["cache", "--out", "o.h5"], "the following arguments are required: --raw"),
        (
            ["cache", "--raw", "r", "--out", "o", "--split", "s", "--drives", "d"],
            "argument --drives: not allowed with argument --split",
        ),
        (
            ["project", "--drive", "d", "--out", "o", "--deskew", "--no-deskew"],
            "argument --no-deskew: not allowed with argument --deskew",
        ),
        (["audit-occlusions", "--drive", "d", "--out", "o"], "the following arguments are required: --annotated"),
        (["cache", "--raw", "r", "--out", "o", "--height", "0"], "expected a positive integer, got 0"),
    ],
)
def test_required_and_exclusive_flags(argv, message, capsys):
    with pytest.raises(SystemExit):
        build_parser().parse_args(argv)
    assert message in capsys.readouterr().err


def test_help_shows_the_defaults(capsys):
    with pytest.raises(SystemExit):
        build_parser().parse_args(["cache", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert (
        "(default 256)" in text
        and "(default 512)" in text
        and "default: annotated" in text
        and "default: zbuffer" in text
        and "all cores; default 0)" in text
        and "[--split SPLIT | --drives DRIVE [DRIVE ...]]" in text
        and "[--deskew | --no-deskew]" in text
    )
    with pytest.raises(SystemExit):
        build_parser().parse_args(["audit-occlusions", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "(default 2 3)" in text and "(default 0.05)" in text and "(default 80.0)" in text and "(default 3)" in text
    with pytest.raises(SystemExit):
        build_parser().parse_args(["synth", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "(default 50)" in text and "(default 9001)" in text and "--subset {train,val}" in text
