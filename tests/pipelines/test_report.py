"""The demo report's learning evidence: held-out pictures side by side, and the curves."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from kittiprep.io.images import read_depth_png, read_rgb, write_depth_png, write_rgb
from pipelines.report import heldout_figure, learning_curves
from semidepth.evaluation.inference import depth_from_inverse, load_inference_model, predict_inverse_depth
from semidepth.evaluation.protocol import EvalSettings, evaluate_image
from semidepth.models import DepthNet, DepthNetConfig, ModelDescription, save_depth_net


def test_heldout_figure_scores_each_frame_against_its_dense_truth(tmp_path):
    torch.manual_seed(0)
    model = tmp_path / "depth_net.pt"
    save_depth_net(model, DepthNet(DepthNetConfig(encoder="resnet18")), ModelDescription(64, 128))
    rng = np.random.default_rng(0)
    frames = []
    for k in range(2):
        image, truth = tmp_path / f"{k}.png", tmp_path / f"{k}_truth.png"
        write_rgb(image, rng.integers(0, 255, (64, 128, 3), dtype=np.uint8))
        depth = np.linspace(3, 60, 64, dtype=np.float32)[:, None].repeat(128, axis=1)
        depth[:10] = 0  # sky: no truth
        write_depth_png(truth, depth)
        frames.append((f"2011_09_26/drive {k}", image, truth))
    out, errors = heldout_figure(model, frames, tmp_path / "heldout.png", 64, 128)
    assert out.is_file() and out.stat().st_size > 10_000
    net = load_inference_model(model, 64, 128)
    for (_, image, truth), err in zip(frames, errors):
        pred = depth_from_inverse(predict_inverse_depth(net.model, read_rgb(image), 64, 128))
        assert err == pytest.approx(evaluate_image(pred, read_depth_png(truth), EvalSettings(crop="none")).abs_rel)


def test_learning_curves_plot_training_and_validation_lines(tmp_path):
    metrics = tmp_path / "metrics.jsonl"
    lines = [{"step": 0, "val_abs_rel": 0.9}]
    lines += [{"step": s, "total": 10.0 / s, "lr": 1e-4} for s in range(1, 41)]
    lines += [{"step": 20, "val_abs_rel": 0.4}, {"step": 40, "val_abs_rel": 0.3}]
    metrics.write_text("".join(json.dumps(r) + "\n" for r in lines))
    out = learning_curves(metrics, tmp_path / "curves.png", final=0.25, baseline=0.2)
    assert out.is_file() and out.stat().st_size > 10_000
    metrics.write_text(json.dumps({"step": 0, "val_abs_rel": 0.9}) + "\n")
    with pytest.raises(ValueError, match="no training step"):
        learning_curves(metrics, tmp_path / "none.png")
