"""Monodepth's post-processing: the blend by hand, its wiring in prediction, evaluation and the CLIs."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
import torch

from kittiprep.io.images import read_depth_png, write_rgb
from semidepth.evaluation.inference import (
    load_inference_model,
    post_process_inverse_depth,
    predict_inverse_depth,
    predict_with,
)


def test_blend_by_hand():
    # Width 41: x = k / 40. The mirrored prediction's weight is 1 for x <= 0.05 (k = 0..2),
    # 0.5 at k = 3 (x = 0.075), 0 from k = 4 (x = 0.1); the plain one's is its mirror image.
    w = 41
    rho = torch.full((1, w), 0.2, dtype=torch.float64)
    as_predicted = torch.arange(w, dtype=torch.float64)[None]  # column k of the mirrored image
    out = post_process_inverse_depth(rho, as_predicted)[0]
    back = w - 1 - torch.arange(w, dtype=torch.float64)  # mirrored back: column k shows w-1-k
    assert torch.equal(out[:3], back[:3])  # 40, 39, 38
    assert out[3].item() == pytest.approx(0.5 * 37 + 0.5 * (0.2 + 37) / 2)  # = 0.75 * 37 + 0.25 * 0.2
    assert torch.allclose(out[4:37], (0.2 + back[4:37]) / 2)
    assert out[37].item() == pytest.approx(0.5 * 0.2 + 0.5 * (0.2 + 3) / 2)
    assert torch.allclose(out[38:], rho[0, 38:])


def test_blend_keeps_a_map_that_both_predictions_agree_on_and_checks_its_inputs():
    rho = torch.rand(2, 1, 8, 64)
    assert torch.allclose(post_process_inverse_depth(rho, rho.flip(-1)), rho)
    with pytest.raises(ValueError, match="one shape"):
        post_process_inverse_depth(rho, rho[..., :32])
    with pytest.raises(ValueError, match="border"):
        post_process_inverse_depth(rho, rho, border=0.5)


def test_prediction_blends_the_network_on_the_image_and_its_mirror(tiny_model):
    net = load_inference_model(tiny_model, 64, 128, device="cpu", post_process=True)
    assert net.describe() == {
        "height": 64,
        "width": 128,
        "post_process": True,
        "encoder": "resnet18",
        "model": {"trained_at": [64, 128], "depth_range": [0.001, 80.0], "recipe": None, "cache": None},
    }
    rgb = (np.random.default_rng(1).random((70, 150, 3)) * 255).astype(np.uint8)
    x = torch.from_numpy(cv2.resize(rgb, (128, 64), interpolation=cv2.INTER_AREA)).permute(2, 0, 1)[None].float() / 255
    with torch.no_grad():
        plain, mirrored = net.model(x)[0][0, 0], net.model(x.flip(-1))[0][0, 0]
    want = cv2.resize(post_process_inverse_depth(plain, mirrored).numpy(), (150, 70), interpolation=cv2.INTER_LINEAR)
    assert np.allclose(predict_with(net, rgb), want, atol=1e-6)
    without = predict_inverse_depth(net.model, rgb, 64, 128)
    assert np.allclose(without, cv2.resize(plain.numpy(), (150, 70), interpolation=cv2.INTER_LINEAR), atol=1e-6)
    assert not np.allclose(without, want, atol=1e-4)


def test_evaluate_and_predict_clis_record_and_apply_it(synth_drive, tiny_model, tmp_path, capsys):
    from semidepth.cli import main

    cfg, _ = synth_drive
    split = tmp_path / "split.txt"
    split.write_text(f"{cfg.date}/{cfg.drive_name} 5 l\n")
    common = [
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
        "--quiet",
    ]
    reports = {}
    for name, extra in (("plain", []), ("pp", ["--post-process"])):
        assert main([*common, *extra, "--out", str(tmp_path / f"{name}.json")]) == 0
        reports[name] = json.loads((tmp_path / f"{name}.json").read_text())
        assert ("post-processed" in capsys.readouterr().out) == (name == "pp")
    model = {"trained_at": [64, 128], "depth_range": [0.001, 80.0], "recipe": None, "cache": None}
    assert reports["plain"]["inference"] == {
        "height": 64,
        "width": 128,
        "post_process": False,
        "encoder": "resnet18",
        "model": model,
    }
    assert reports["pp"]["inference"] == {
        "height": 64,
        "width": 128,
        "post_process": True,
        "encoder": "resnet18",
        "model": model,
    }
    assert reports["pp"]["mean"]["dense"]["abs_rel"] != reports["plain"]["mean"]["dense"]["abs_rel"]

    image = tmp_path / "img.png"
    write_rgb(image, (np.random.default_rng(0).random((60, 200, 3)) * 255).astype(np.uint8))
    depth = {}
    for name, extra in (("plain", []), ("pp", ["--post-process"])):
        assert (
            main(
                [
                    "predict",
                    str(image),
                    "--checkpoint",
                    str(tiny_model),
                    "--out",
                    str(tmp_path / name),
                    "--height",
                    "64",
                    "--width",
                    "128",
                    "--device",
                    "cpu",
                    *extra,
                ]
            )
            == 0
        )
        depth[name] = read_depth_png(tmp_path / name / "img_depth.png")
    assert depth["pp"].shape == depth["plain"].shape == (60, 200) and not np.array_equal(depth["pp"], depth["plain"])
