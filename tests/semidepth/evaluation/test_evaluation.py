"""semidepth evaluate / predict: hand-computed metrics, the real frame, the CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from kittiprep.io.images import read_depth_png, write_rgb
from semidepth.evaluation.inference import depth_from_inverse, load_inference_model
from semidepth.evaluation.protocol import EvalSettings, beyond_lidar_region, crop_mask, evaluate_image


def test_garg_crop_on_kitti_size():
    mask = crop_mask(375, 1242, "garg")
    rows, cols = np.nonzero(mask)
    assert (rows.min(), rows.max() + 1) == (int(0.40810811 * 375), int(0.99189189 * 375)) == (153, 371)
    assert (cols.min(), cols.max() + 1) == (44, 1197)
    assert crop_mask(4, 5, "none").all()
    with pytest.raises(ValueError, match="crop"):
        crop_mask(4, 5, "middle")


def test_evaluate_image_by_hand():
    gt = np.zeros((10, 10), np.float32)
    gt[8, 5], gt[5, 5], gt[0, 5], gt[9, 5] = 10.0, 20.0, 5.0, 7.0  # rows 0 and 9 lie outside the Garg crop (rows 4-8)
    pred = np.full((10, 10), 100.0, np.float32)
    pred[8, 5], pred[5, 5] = 12.0, 20.0
    m = evaluate_image(pred, gt, EvalSettings(crop="garg", max_depth=80.0))
    assert m.abs_rel == pytest.approx(0.1) and m.rmse == pytest.approx(np.sqrt(2.0))
    # Predictions are clamped to the cap: 100 m counts as 80 m.
    gt2 = np.zeros((10, 10), np.float32)
    gt2[9, 5] = 40.0
    assert evaluate_image(pred, gt2, EvalSettings(crop="none")).abs_rel == pytest.approx(1.0)
    assert np.isnan(evaluate_image(pred, np.zeros((10, 10)), EvalSettings()).abs_rel)


def test_depth_from_inverse_clamps():
    np.testing.assert_allclose(depth_from_inverse(np.array([0.5, 1e-9, 2000.0])), [2.0, 80.0, 1e-3])


def test_beyond_lidar_region():
    sparse = np.zeros((6, 30), np.float32)
    sparse[3:, :] = 1.0
    sparse[1, 29] = 1.0  # a higher target at the right edge lifts the coverage near it
    region = beyond_lidar_region(sparse, halfwidth=2)
    assert region[:3, :26].all() and not region[3:].any()
    assert not region[1:, 27:].any() and region[0, 29]


def test_real_frame_annotated_against_itself_and_a_shifted_map(kitti_sample):
    gt = read_depth_png(
        kitti_sample
        / "data_depth_annotated/train/2011_09_26_drive_0001_sync/proj_depth/groundtruth/image_02/0000000005.png"
    )
    perfect = evaluate_image(np.where(gt > 0, gt, 50.0), gt, EvalSettings())
    assert perfect.abs_rel == 0 and perfect.rmse == 0 and perfect.a1 == 1
    scaled = evaluate_image(np.where(gt > 0, gt * 1.1, 50.0), gt, EvalSettings())
    valid = (gt > 1e-3) & (gt < 80) & crop_mask(375, 1242, "garg")
    expected_rmse = np.sqrt(np.mean((np.clip(gt[valid] * 1.1, 1e-3, 80) - gt[valid]) ** 2))
    assert scaled.abs_rel == pytest.approx(
        np.mean(np.abs(np.clip(gt[valid] * 1.1, 1e-3, 80) - gt[valid]) / gt[valid]), rel=1e-6
    )
    assert scaled.rmse == pytest.approx(expected_rmse, rel=1e-6)
    assert scaled.a1 == 1.0


def test_predict_any_size_and_cli(tiny_model, tmp_path):
    from semidepth.cli import main

    image = tmp_path / "img.png"
    write_rgb(image, (np.random.default_rng(0).random((100, 333, 3)) * 255).astype(np.uint8))
    out = tmp_path / "pred"
    assert (
        main(
            [
                "predict",
                str(image),
                "--checkpoint",
                str(tiny_model),
                "--out",
                str(out),
                "--height",
                "64",
                "--width",
                "128",
            ]
        )
        == 0
    )
    depth = read_depth_png(out / "img_depth.png")
    assert depth.shape == (100, 333) and depth.min() >= 1.0  # rho < 1: depth > 1 m
    assert (out / "img_color.png").is_file()
    net = load_inference_model(tiny_model)
    assert (net.height, net.width) == (64, 128)  # the size its model file says it was trained at


def test_evaluate_cli_on_the_synthetic_drive(synth_drive, tiny_model, tmp_path, capsys):
    from semidepth.cli import main

    cfg, _ = synth_drive
    split = tmp_path / "split.txt"
    split.write_text("".join(f"{cfg.date}/{cfg.drive_name} {f} l\n" for f in (4, 5, 6)))
    out = tmp_path / "metrics.json"
    assert (
        main(
            [
                "evaluate",
                "--checkpoint",
                str(tiny_model),
                "--raw",
                str(cfg.out / "raw"),
                "--annotated",
                str(cfg.out / "data_depth_annotated"),
                "--split",
                str(split),
                "--truth",
                str(cfg.out / "truth"),
                "--height",
                "64",
                "--width",
                "128",
                "--device",
                "cpu",
                "--out",
                str(out),
                "--quiet",
            ]
        )
        == 0
    )
    printed = capsys.readouterr().out
    assert printed.splitlines()[0] == "scored 2 images, skipped 1 (listed at the end; --strict refuses any skip)"
    # Two of the paper's 652 frames: its Table 1 row is not comparable, and not printed.
    assert "abs_rel" in printed and "paper (Table 1, semi)" not in printed
    assert "per image, worst Abs Rel first (2 of 2; all in the JSON):" in printed
    assert f"1 images not scored, no annotated map: {cfg.date}/{cfg.drive_name} 4 l" in printed
    report = json.loads(out.read_text())
    assert report["images"] == 2 and report["missing_ground_truth"] == [f"{cfg.date}/{cfg.drive_name} 4 l"]
    assert report["missing"] == {f"{cfg.date}/{cfg.drive_name} 4 l": "no annotated map"}
    assert [row["name"] for row in report["per_image"]] == [f"{cfg.date}/{cfg.drive_name} {f} l" for f in (5, 6)]
    assert set(report["mean"]) == {"sparse", "dense", "beyond_lidar"}
    assert 0 < report["mean"]["sparse"]["abs_rel"] < 10
    assert report["counts"] == {"scored": 2, "skipped": 1} and report["metric_set"]["name"] == "paper"


def test_inference_device_choice(tiny_model):
    """The network sits on the device asked for; "cuda" without a GPU is refused, not silently run on the CPU."""
    net = load_inference_model(tiny_model, 64, 128, device="cpu")
    assert net.device == torch.device("cpu") and next(net.model.parameters()).device == torch.device("cpu")
    auto = load_inference_model(tiny_model, 64, 128)
    assert auto.device.type == ("cuda" if torch.cuda.is_available() else "cpu")
    if not torch.cuda.is_available():
        with pytest.raises(ValueError, match="use --device cpu"):  # a one-line error, exit status 2
            load_inference_model(tiny_model, 64, 128, device="cuda")
