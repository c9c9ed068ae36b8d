"""A run trained at a non-default size: ``depth_net.pt`` and ``checkpoint.pt`` run at that size
with default flags and give identical predictions and metrics; a model file of another version is refused in one line."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from kittiprep.io.images import read_depth_png
from semidepth.cli import main
from semidepth.models import DepthNet, DepthNetConfig


@pytest.fixture(scope="module")
def run_64x128(raw_cache, tmp_path_factory):
    """A one-step resnet18 run on the 64 x 128 raw cache (not the trainer's default 256 x 512)."""
    run_dir = tmp_path_factory.mktemp("run") / "run"
    assert (
        main(
            [
                "train",
                "--out",
                str(run_dir),
                "--cache",
                str(raw_cache),
                "--max-steps",
                "1",
                "--batch-size",
                "2",
                "--height",
                "64",
                "--width",
                "128",
                "--encoder",
                "resnet18",
                "--device",
                "cpu",
                "--workers",
                "0",
                "--threads",
                "1",
                "--quiet",
            ]
        )
        == 0
    )
    return run_dir


def _evaluate(model, cache, synth, out) -> dict:
    assert (
        main(
            [
                "evaluate",
                "--checkpoint",
                str(model),
                "--cache",
                str(cache),
                "--raw",
                str(synth.out / "raw"),
                "--annotated",
                str(synth.out / "data_depth_annotated"),
                "--device",
                "cpu",
                "--out",
                str(out),
                "--quiet",
            ]
        )
        == 0
    )
    return json.loads(out.read_text())


def test_depth_net_and_checkpoint_give_the_same_metrics_and_predictions(run_64x128, raw_cache, synth_drive, tmp_path):
    synth, _ = synth_drive
    by_model = _evaluate(run_64x128 / "depth_net.pt", raw_cache, synth, tmp_path / "model.json")
    by_checkpoint = _evaluate(run_64x128 / "checkpoint.pt", raw_cache, synth, tmp_path / "checkpoint.json")
    assert (by_model["inference"]["height"], by_model["inference"]["width"]) == (64, 128)
    assert by_model["inference"]["model"]["trained_at"] == [64, 128]
    assert by_model["inference"]["model"]["cache"]["path"] == str(raw_cache.resolve())
    assert by_model["inference"]["model"]["recipe"]["name"] == "paper"
    assert by_model["images"] == 2 and by_model["mean"] == by_checkpoint["mean"]
    assert by_model["per_image"] == by_checkpoint["per_image"]
    assert 0 < by_model["mean"]["sparse"]["abs_rel"] < 10

    image = next((synth.out / "raw").rglob("image_02/data/0000000005.png"))
    depth = {}
    for name in ("depth_net.pt", "checkpoint.pt"):
        out = tmp_path / name
        assert (
            main(["predict", str(image), "--checkpoint", str(run_64x128 / name), "--out", str(out), "--device", "cpu"])
            == 0
        )
        depth[name] = read_depth_png(out / "0000000005_depth.png")
    assert np.array_equal(depth["depth_net.pt"], depth["checkpoint.pt"])
    # Not vacuous: the network run at the trainer's default size predicts something else.
    other = tmp_path / "at_256x512"
    assert (
        main(
            [
                "predict",
                str(image),
                "--checkpoint",
                str(run_64x128 / "depth_net.pt"),
                "--out",
                str(other),
                "--height",
                "256",
                "--width",
                "512",
                "--device",
                "cpu",
            ]
        )
        == 0
    )
    assert not np.array_equal(read_depth_png(other / "0000000005_depth.png"), depth["depth_net.pt"])


def test_a_model_file_of_another_version_is_refused_in_one_line(synth_drive, tmp_path, capsys):
    synth, _ = synth_drive
    torch.manual_seed(0)
    net = DepthNet(DepthNetConfig(encoder="resnet18", decoder_base_channels=2))
    old = tmp_path / "old.pt"
    torch.save(
        {"format": "semidepth.DepthNet", "version": 1, "config": net.config.to_dict(), "state_dict": net.state_dict()},
        old,
    )
    image = next((synth.out / "raw").rglob("image_02/data/0000000005.png"))
    out = tmp_path / "pred"
    args = ["predict", str(image), "--checkpoint", str(old), "--out", str(out), "--device", "cpu"]
    assert main(args + ["--height", "64", "--width", "128"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert err.startswith("semidepth predict: error: ") and f"{old} (semidepth.DepthNet version 1, expected 2)" in err
    assert not out.exists() or not list(out.glob("*.png"))
