"""Training presets: the named partial configs, their checks, and the command line built from one."""

from __future__ import annotations

import pickle
from pathlib import Path

import pytest

from semidepth.cli import build_parser
from semidepth.commands.train import config_from_args
from semidepth.train.config import ABLATION, DEMO, PAPER, PRESETS, REAL_SMALL, Preset, TrainConfig, preset


def parse(*argv: str):
    return build_parser().parse_args(["train", *argv])


def test_the_presets_hold_the_settings_they_name(tmp_path):
    assert list(PRESETS) == ["paper", "demo", "ablation", "real-small"] and preset("demo") is DEMO
    assert PAPER.options() == {} and PAPER.config(tmp_path) == TrainConfig(out=tmp_path)
    # The demo's figures (bench/results/demo.md) were trained with exactly these values.
    assert DEMO.options() == dict(
        encoder="resnet18",
        height=64,
        width=128,
        batch_size=4,
        max_steps=600,
        recipe="released",
        lidar_weight=5.0,
        lr=3e-4,
        val_every=100,
        checkpoint_every=150,
        log_every=10,
        image_every=300,
        progress=False,
    )
    assert ABLATION.options() == dict(encoder="resnet18", height=64, width=128, batch_size=4, max_steps=300, lr=3e-4)
    # the demo's recipe, LiDAR weight and learning rate at twice its resolution
    assert REAL_SMALL.options() == dict(
        encoder="resnet18",
        height=128,
        width=256,
        batch_size=4,
        max_steps=600,
        recipe="released",
        lidar_weight=5.0,
        lr=3e-4,
        target_resize="zbuffer",
        checkpoint_every=200,
        log_every=10,
        image_every=300,
    )
    assert all(
        REAL_SMALL[k] == DEMO[k] for k in ("recipe", "lidar_weight", "lr", "census", "smoothness", "supervision")
    )
    demo = DEMO.config(tmp_path / "run", cache=tmp_path / "train.h5")
    assert (demo.out, demo.cache, demo.census, demo.target_resize) == (
        tmp_path / "run",
        tmp_path / "train.h5",
        "unflow",
        "nearest",
    )
    assert demo.epochs is None and demo.total_steps(3) == 600  # max_steps alone: no 25-epoch cap (75 steps here)
    assert (demo.lr_milestones, demo.lr_gamma) == ((0.6, 0.8), 0.5)  # the trainer's schedule, over the 600 steps


def test_a_field_reads_as_a_run_of_the_preset_has_it():
    assert (DEMO["max_steps"], DEMO["epochs"], DEMO["lidar_weight"], DEMO["target_resize"]) == (
        600,
        None,
        5.0,
        "nearest",
    )
    assert (ABLATION["lidar_weight"], ABLATION["census"], PAPER["epochs"], PAPER["encoder"]) == (
        150.0,
        "mean",
        25,
        "resnet50",
    )
    with pytest.raises(KeyError, match="out"):
        DEMO["out"]


def test_overrides_make_a_checked_preset(tmp_path):
    short = DEMO.with_overrides(max_steps=10, batch_size=2)
    assert short.options() == DEMO.options() | {"max_steps": 10, "batch_size": 2} and DEMO["max_steps"] == 600
    assert short.config(tmp_path, lr=1e-3).lr == 1e-3
    assert pickle.loads(pickle.dumps(short)) == short and hash(short) == hash(pickle.loads(pickle.dumps(short)))
    with pytest.raises(ValueError, match=r"preset 'demo': TrainConfig.height: must be a multiple of 64, got 100"):
        DEMO.with_overrides(height=100)
    with pytest.raises(
        ValueError, match=r"preset 'demo': TrainConfig.census: expected one of \('mean', 'unflow'\), got 'sum'"
    ):
        DEMO.with_overrides(census="sum")
    with pytest.raises(ValueError, match=r"preset 'x': \['learning_rate'\] are not TrainConfig fields"):
        Preset("x", "a typo", {"learning_rate": 1.0})
    with pytest.raises(ValueError, match=r"\['out'\] are not TrainConfig fields a preset sets"):
        Preset("x", "a run folder", {"out": "runs/x"})
    with pytest.raises(ValueError, match=r"preset: expected one of \('paper', 'demo', 'ablation'.*\), got 'fast'"):
        preset("fast")


def test_the_command_line_builds_from_a_preset(tmp_path):
    out = tmp_path / "r"
    cfg, resume = config_from_args(parse("--out", str(out), "--cache", "d.h5", "--preset", "demo"))
    assert not resume and cfg == DEMO.config(out, cache=Path("d.h5"))
    # every option given overrides the preset's field; the cache's resolution does not (the preset sets one)
    cfg, _ = config_from_args(
        parse(
            "--out",
            str(out),
            "--cache",
            "d.h5",
            "--preset",
            "demo",
            "--max-steps",
            "50",
            "--lidar-weight",
            "15",
            "--height",
            "128",
        )
    )
    assert cfg == DEMO.config(out, cache=Path("d.h5"), max_steps=50, lidar_weight=15.0, height=128)
    assert config_from_args(parse("--out", str(out), "--cache", "d.h5"))[0] == PAPER.config(out, cache=Path("d.h5"))
    with pytest.raises(ValueError, match="preset: expected one of"):
        config_from_args(parse("--out", str(out), "--cache", "d.h5", "--preset", "fast"))
    with pytest.raises(ValueError, match="TrainConfig.census: expected one of"):
        config_from_args(parse("--out", str(out), "--cache", "d.h5", "--census", "sum"))


def test_a_resumed_run_refuses_a_preset(tmp_path):
    from semidepth.train.session import write_config

    run_dir = tmp_path / "r"
    run_dir.mkdir()
    write_config(TrainConfig(out=run_dir, cache=tmp_path / "d.h5", max_steps=20))
    with pytest.raises(ValueError, match="not --preset"):
        config_from_args(parse("--resume", str(run_dir), "--preset", "demo"))
