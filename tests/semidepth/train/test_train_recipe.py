"""Recipes in the training config and command, and validation during training."""

from __future__ import annotations

import json
import math
from pathlib import Path
from types import SimpleNamespace

import pytest
import torch
from torch import nn

from kitbase.errors import KittiFormatError
from kittiprep.cache.file import create_file
from kittiprep.cache.schema import SCHEMA_VERSION
from semidepth.cli import build_parser, main
from semidepth.commands.train import config_from_args
from semidepth.losses import PAPER, RELEASED
from semidepth.train.config import TrainConfig, check_target_resize
from semidepth.train.loop import read_metrics
from semidepth.train.session import cache_facts, loss_formulas, loss_weights, write_config
from semidepth.train.validate import score


def parse(*argv: str):
    return build_parser().parse_args(["train", *argv])


def test_the_config_resolves_every_ingredient_from_its_recipe(tmp_path):
    paper = TrainConfig(out=tmp_path)
    released = TrainConfig(out=tmp_path, recipe="released")
    for cfg, recipe in ((paper, PAPER), (released, RELEASED)):
        assert {k: getattr(cfg, k) for k in recipe.ingredients()} == recipe.ingredients()
        assert loss_formulas(cfg) == recipe.formulas and loss_weights(cfg).supervised == recipe.lidar_weight
        saved = cfg.to_dict()
        assert saved["recipe"] == recipe.name and {k: saved[k] for k in recipe.ingredients()} == recipe.ingredients()
        assert TrainConfig.from_dict(saved) == cfg
    mixed = TrainConfig(out=tmp_path, recipe="released", lidar_weight=150.0, smoothness="paper")
    assert (mixed.lidar_weight, mixed.census, mixed.smoothness, mixed.supervision) == (
        150.0,
        "unflow",
        "paper",
        "downsample-target",
    )
    old = paper.to_dict()  # a config.json written before recipes: the paper's values
    for key in ("recipe", *PAPER.ingredients(), "val_cache", "val_every"):
        old.pop(key)
    assert TrainConfig.from_dict(old) == paper
    for bad in (
        dict(recipe="monodepth"),
        dict(census="sum"),
        dict(smoothness="sobel"),
        dict(supervision="both"),
        dict(target_resize="bilinear"),
        dict(val_every=0),
    ):
        with pytest.raises(ValueError, match=next(iter(bad))):
            TrainConfig(out=tmp_path, **bad)


def test_recipe_flags_reach_config_json_and_resume_accepts_validation_flags(tmp_path):
    cfg, _ = config_from_args(
        parse(
            "--out",
            str(tmp_path / "r"),
            "--cache",
            "d.h5",
            "--recipe",
            "released",
            "--census",
            "mean",
            "--val-cache",
            "v.h5",
            "--val-every",
            "7",
        )
    )
    assert cfg == TrainConfig(
        out=tmp_path / "r", cache=Path("d.h5"), recipe="released", census="mean", val_cache=Path("v.h5"), val_every=7
    )
    (tmp_path / "r").mkdir()
    write_config(cfg)
    written = json.loads((tmp_path / "r" / "config.json").read_text())
    assert {k: written[k] for k in RELEASED.ingredients()} == {**RELEASED.ingredients(), "census": "mean"}
    resumed, _ = config_from_args(parse("--resume", str(tmp_path / "r"), "--val-every", "3"))
    assert resumed.val_every == 3 and resumed.census == "mean"
    with pytest.raises(ValueError, match="--smoothness"):
        config_from_args(parse("--resume", str(tmp_path / "r"), "--smoothness", "paper"))


def test_the_cache_target_resize_must_match_the_recipe(tmp_path):
    cache = tmp_path / "c.h5"
    with create_file(cache) as f:
        f.attrs.update(schema_version=SCHEMA_VERSION, target_resize="nearest")
    rule = cache_facts(cache, None, identity=False).target_resize
    assert rule == "nearest"
    check_target_resize(TrainConfig(out=tmp_path, cache=cache, recipe="released"), rule)
    with pytest.raises(ValueError, match="--target-resize nearest"):
        check_target_resize(TrainConfig(out=tmp_path, cache=cache), rule)
    # the reader of the cache answers for it (the file is not opened again)
    reader = SimpleNamespace(path=cache, target_resize="zbuffer")
    assert cache_facts(cache, reader, identity=False).target_resize == "zbuffer"
    check_target_resize(TrainConfig(out=tmp_path, cache=cache), "zbuffer")
    check_target_resize(TrainConfig(out=tmp_path, cache=cache, recipe="released"), None)  # no cache file read
    with create_file(cache) as f:
        f.attrs["schema_version"] = SCHEMA_VERSION  # no rule recorded: refused, not guessed
    with pytest.raises(KittiFormatError, match="c.h5: root attribute 'target_resize' is missing"):
        cache_facts(cache, None, identity=False)


class ConstantNet(nn.Module):
    """Predicts rho = 0.1 1/m (10 m) everywhere, at one scale."""

    def __init__(self) -> None:
        super().__init__()
        self.bias = nn.Parameter(torch.zeros(()))

    def forward(self, x):
        return [torch.full((x.shape[0], 1, *x.shape[-2:]), 0.1) + self.bias]


def test_validation_scores_by_hand():
    h, w = 64, 128
    rho = torch.zeros(1, h, w)
    rho[0, 40, 60], rho[0, 50, 70] = 1 / 5, 1 / 20  # inside the Garg crop
    rho[0, 2, 2] = 1 / 8  # above the crop: not scored
    sample = {"left": torch.zeros(3, h, w), "rho_left": rho, "mask_left": rho > 0}
    net = ConstantNet().train()
    metrics, images = score(net, [sample], torch.device("cpu"))
    assert images == 1 and net.training  # put back in train mode
    # 10 m against 5 m and 20 m: |10 - 5| / 5 = 1, |10 - 20| / 20 = 0.5; ratios 2 and 2.
    assert metrics.abs_rel == pytest.approx(0.75)
    assert metrics.rmse == pytest.approx(math.sqrt((25 + 100) / 2))
    assert metrics.sq_rel == pytest.approx((25 / 5 + 100 / 20) / 2)
    assert metrics.a1 == 0.0 and metrics.a3 == 0.0  # 2 > 1.25^3 = 1.95
    # The 8-bit form of the contract (no mask: rho > 0 is the target) scores the same.
    uint8 = {"left": torch.zeros(3, h, w, dtype=torch.uint8), "rho_left": rho}
    assert score(net, [uint8], torch.device("cpu"))[0] == metrics


def test_train_with_a_val_cache_logs_held_out_metrics(synth_drive, tmp_path):
    from kittiprep.cache.build import build_cache
    from kittiprep.cache.config import CacheConfig

    synth, _ = synth_drive
    cache = tmp_path / "val.h5"
    build_cache(
        CacheConfig(
            raw=synth.out / "raw",
            out=cache,
            annotated=synth.out / "data_depth_annotated",
            height=64,
            width=128,
            target_resize="nearest",
            jobs=1,
        ),
        progress=False,
    )
    run_dir = tmp_path / "run"
    base = [
        "train",
        "--cache",
        str(cache),
        "--max-steps",
        "3",
        "--epochs",
        "10",
        "--batch-size",
        "2",
        "--height",
        "64",
        "--width",
        "128",
        "--encoder",
        "resnet18",
        "--checkpoint-every",
        "10",
        "--quiet",
        "--device",
        "cpu",
    ]
    assert main([*base, "--out", str(tmp_path / "refused")]) == 2  # the paper recipe expects a z-buffer cache
    assert (
        main([*base, "--out", str(run_dir), "--recipe", "released", "--val-cache", str(cache), "--val-every", "2"]) == 0
    )
    config = json.loads((run_dir / "config.json").read_text())
    assert config["recipe"] == "released" and config["target_resize"] == "nearest" and config["val_every"] == 2
    records = read_metrics(run_dir / "metrics.jsonl")
    val = [r for r in records if "val_abs_rel" in r]
    assert [r["step"] for r in val] == [0, 2, 3] and [r["step"] for r in records if "total" in r] == [1, 2, 3]
    assert all(r["val_images"] == 2 and 0 < r["val_abs_rel"] < 10 and 0 <= r["val_a1"] <= 1 for r in val)
    # Each validation says what it measures, so that nobody compares it with semidepth evaluate's figures.
    h, w = config["height"], config["width"]
    assert {r["val_protocol"] for r in val} == {
        f"validation: {cache.name}'s targets at the training size {h}x{w}, garg crop, "
        f"0.001-80 m; not semidepth evaluate's protocol (full resolution, annotated maps or raw LiDAR)"
    }
    # The last line scores the final weights: recompute it from depth_net.pt.
    from semidepth.data.dataset import CacheDataset
    from semidepth.models import load_depth_net

    final, images = score(load_depth_net(run_dir / "depth_net.pt"), CacheDataset(cache), torch.device("cpu"))
    assert images == 2 and final.abs_rel == pytest.approx(val[-1]["val_abs_rel"], rel=1e-5)
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    events = EventAccumulator(str(run_dir / "tensorboard")).Reload()
    assert {"val/abs_rel", "val/rmse", "val/a1"} <= set(events.Tags()["scalars"])
    assert [e.step for e in events.Scalars("val/abs_rel")] == [0, 2, 3]
