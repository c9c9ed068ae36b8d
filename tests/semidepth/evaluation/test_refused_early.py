"""Inputs refused before anything is written: an image (or truth) smaller than the KB window,
named; --strict's refusal of skipped images before the predictions file."""

from __future__ import annotations

import numpy as np
import pytest

from kitbase.errors import KittiFormatError
from semidepth.cli import main


def test_an_input_smaller_than_the_kb_window_is_named(tiny_model, tmp_path, capsys, colour_pngs):
    from kittiprep.io.images import write_depth_png as write_truth
    from semidepth.evaluation.files import PredictionFile
    from semidepth.evaluation.frames import EvalItem, Frames
    from semidepth.evaluation.protocol import EvalSettings
    from semidepth.evaluation.report import Evaluation, Running
    from semidepth.evaluation.run import evaluate_checkpoint, evaluate_prediction_file

    image = colour_pngs(tmp_path)[0]
    assert (
        main(
            [
                "predict",
                str(image),
                "--checkpoint",
                str(tiny_model),
                "--device",
                "cpu",
                "--kb-crop",
                "--out",
                str(tmp_path / "out"),
            ]
        )
        == 2
    )
    assert f"{image}: KB crop: expected an image of at least 1216x352, got 16x8" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()
    truth = tmp_path / "truth.png"
    write_truth(truth, np.full((8, 16), 10.0, np.float32))
    items = [EvalItem("d 0 l", image, truth, index=0)]
    with pytest.raises(KittiFormatError, match=rf"{image}: KB crop: expected an image of at least"):
        kb = Evaluation(pixels=EvalSettings(kb_crop=True), running=Running(device="cpu", progress=False))
        evaluate_checkpoint(tiny_model, Frames(items), kb)
    np.save(tmp_path / "p.npy", np.ones((1, 8, 16), np.float32))
    with pytest.raises(KittiFormatError, match=rf"{truth}: KB crop: expected an image of at least"):
        evaluate_prediction_file(PredictionFile(tmp_path / "p.npy", "depth"), Frames(items, {}, 1), kb)


def test_a_refusal_of_skipped_images_comes_before_the_predictions_file(tiny_model, tmp_path, colour_pngs):
    from kittiprep.io.images import write_depth_png as write_truth
    from semidepth.evaluation.frames import EvalItem, Frames
    from semidepth.evaluation.report import Evaluation, Running
    from semidepth.evaluation.run import NO_SCORED_PIXEL, evaluate_checkpoint

    image, truth = colour_pngs(tmp_path)[0], tmp_path / "truth.png"
    write_truth(truth, np.zeros((8, 16), np.float32))  # no scored pixel
    seen = []

    def refuse(not_scored):
        seen.append(dict(not_scored))
        raise ValueError("refused")

    saved = tmp_path / "pred.npy"
    with pytest.raises(ValueError, match="refused"):
        evaluate_checkpoint(
            tiny_model,
            Frames([EvalItem("d 0 l", image, truth)]),
            Evaluation(running=Running(device="cpu", progress=False)),
            save_predictions=saved,
            before_writing=refuse,
        )
    assert seen == [{"d 0 l": NO_SCORED_PIXEL}] and not saved.exists()
