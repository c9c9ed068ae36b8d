"""TrainConfig / AugmentConfig: defaults of the paper, validation, JSON round trip."""

from __future__ import annotations

import json
from dataclasses import FrozenInstanceError, replace
from pathlib import Path

import pytest

from semidepth.train.config import AugmentConfig, TrainConfig


def test_defaults_are_the_papers(tmp_path):
    cfg = TrainConfig(out=tmp_path)
    assert (cfg.lr, cfg.betas, cfg.eps) == (1e-4, (0.9, 0.999), 1e-8)
    assert (cfg.batch_size, cfg.height, cfg.width, cfg.epochs) == (8, 256, 512, 25)
    assert (cfg.lr_milestones, cfg.lr_gamma) == ((0.6, 0.8), 0.5)
    assert (cfg.mode, cfg.use_lr, cfg.lidar_weight, cfg.encoder) == ("semi", True, 150.0, "resnet50")
    assert cfg.augment == AugmentConfig()
    assert (cfg.augment.gamma, cfg.augment.brightness, cfg.augment.colour) == ((0.8, 1.2), (0.5, 2.0), (0.8, 1.2))


def test_frozen(tmp_path):
    cfg = TrainConfig(out=tmp_path)
    with pytest.raises(FrozenInstanceError):
        cfg.lr = 1.0  # type: ignore[misc]


@pytest.mark.parametrize(
    "change, message",
    [
        ({"height": 100}, "multiple of 64"),
        ({"batch_size": 0}, "batch_size"),
        ({"epochs": 2.5}, "epochs"),
        ({"max_steps": 0}, "max_steps"),
        ({"lr": float("nan")}, "lr"),
        ({"betas": (0.9, 1.0)}, "betas"),
        ({"lr_milestones": (0.8, 0.6)}, "lr_milestones"),
        ({"mode": "stereo"}, "mode"),
        ({"encoder": "vgg"}, "encoder"),
        ({"device": "tpu"}, "device"),
        ({"lidar_weight": -1.0}, "lidar_weight"),
        ({"census": "sum"}, "TrainConfig.census"),
        ({"recipe": "mine"}, "TrainConfig.recipe"),
        ({"target_resize": "bilinear"}, "TrainConfig.target_resize"),
        ({"use_lr": 1}, "use_lr"),
        ({"workers": -1}, "workers"),
        ({"mode": "supervised", "lidar_weight": 0.0}, "supervised"),
    ],
)
def test_validation_names_the_field(tmp_path, change, message):
    with pytest.raises(ValueError, match=message):
        TrainConfig(out=tmp_path, **change)


@pytest.mark.parametrize(
    "change",
    [
        {"flip_probability": 1.5},
        {"gamma": (1.2, 0.8)},
        {"brightness": (0.0, 2.0)},
        {"colour": (1.0,)},
        {"enabled": "y"},
    ],
)
def test_augment_validation(change):
    with pytest.raises(ValueError, match="AugmentConfig"):
        AugmentConfig(**change)


def test_total_steps(tmp_path):
    cfg = TrainConfig(out=tmp_path, epochs=25)
    assert cfg.total_steps(100) == 2500
    assert replace(cfg, max_steps=40).total_steps(100) == 40
    assert replace(cfg, max_steps=10_000).total_steps(100) == 2500  # both given: whichever comes first


def test_max_steps_alone_is_the_runs_length(tmp_path):
    alone = TrainConfig(out=tmp_path, max_steps=200)
    assert alone.epochs is None and alone.total_steps(3) == 200  # not capped at 25 epochs x 3 batches = 75
    assert TrainConfig(out=tmp_path).epochs == 25 and TrainConfig(out=tmp_path).total_steps(3) == 75
    assert TrainConfig(out=tmp_path, epochs=2).total_steps(3) == 6
    assert TrainConfig.from_dict(alone.to_dict()) == alone and alone.to_dict()["epochs"] is None
    with pytest.raises(ValueError, match="TrainConfig.epochs"):
        TrainConfig(out=tmp_path, epochs=0)


def test_json_round_trip(tmp_path):
    cfg = TrainConfig(
        out=tmp_path / "run",
        cache=tmp_path / "data.h5",
        mode="unsupervised",
        use_lr=False,
        max_steps=7,
        betas=(0.5, 0.999),
        augment=AugmentConfig(enabled=False, gamma=(0.9, 1.1)),
    )
    data = json.loads(json.dumps(cfg.to_dict()))
    assert data["out"] == str(tmp_path / "run") and data["betas"] == [0.5, 0.999]
    back = TrainConfig.from_dict(data)
    assert back == cfg
    assert isinstance(back.cache, Path) and back.augment.gamma == (0.9, 1.1)


def test_from_dict_rejects_unknown_keys(tmp_path):
    data = TrainConfig(out=tmp_path).to_dict()
    data["learning_rate"] = 1.0
    with pytest.raises(ValueError, match="learning_rate"):
        TrainConfig.from_dict(data)
