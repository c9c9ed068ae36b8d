"""The subcommands take their defaults from their configurations, and show them in --help."""

from __future__ import annotations

import pytest

from kittiprep.audit.config import AuditConfig
from kittiprep.cache.config import CacheConfig
from kittiprep.cli import build_parser
from kittiprep.project.config import ProjectConfig
from kittiprep.synth.config import SynthConfig

CASES = [
    (["cache", "--raw", "r", "--out", "o.h5"], CacheConfig, ("source", "height", "width", "target_resize", "jobs")),
    (["project", "--drive", "d", "--out", "o"], ProjectConfig, ("cams", "jobs", "format")),
    (
        ["audit-occlusions", "--drive", "d", "--annotated", "a", "--out", "o"],
        AuditConfig,
        ("cams", "threshold", "max_depth", "figures", "jobs"),
    ),
    (
        ["synth", "--out", "o"],
        SynthConfig,
        ("frames", "seed", "date", "drive", "first_frame", "subset", "map_window", "jobs"),
    ),
]


@pytest.mark.parametrize("argv, config, names", CASES, ids=[c[0][0] for c in CASES])
def test_parser_defaults_are_the_configurations(argv, config, names):
    args = vars(build_parser().parse_args(argv))
    for name in names:
        value = args[name]
        assert (tuple(value) if isinstance(value, list) else value) == getattr(config, name), name


def test_help_shows_the_defaults(capsys):
    with pytest.raises(SystemExit):
        build_parser().parse_args(["cache", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert (
        "(default 256)" in text
        and "(default 512)" in text
        and "default: annotated" in text
        and "default: zbuffer" in text
    )
    with pytest.raises(SystemExit):
        build_parser().parse_args(["synth", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "(default 50)" in text and "(default 9001)" in text and "--subset {train,val}" in text
