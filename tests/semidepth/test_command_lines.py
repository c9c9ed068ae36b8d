"""What a new user meets at the command line: --device cuda without a GPU, and the help texts."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
import torch

from semidepth.cli import main

no_gpu = pytest.mark.skipif(torch.cuda.is_available(), reason="this machine has a GPU: --device cuda is served")


@no_gpu
def test_device_cuda_without_a_gpu_is_one_line(raw_cache, tiny_model, tmp_path, capsys):
    import cv2

    image = tmp_path / "image.png"
    cv2.imwrite(str(image), np.zeros((40, 80, 3), np.uint8))
    commands = {
        "train": [
            "train",
            "--cache",
            str(raw_cache),
            "--out",
            str(tmp_path / "run"),
            "--max-steps",
            "1",
            "--device",
            "cuda",
        ],
        "evaluate": [
            "evaluate",
            "--checkpoint",
            str(tiny_model),
            "--cache",
            str(raw_cache),
            "--ground-truth",
            "lidar",
            "--device",
            "cuda",
            "--quiet",
        ],
        "predict": [
            "predict",
            str(image),
            "--checkpoint",
            str(tiny_model),
            "--out",
            str(tmp_path / "pred"),
            "--device",
            "cuda",
        ],
    }
    for name, args in commands.items():
        assert main(args) == 2, name
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith(f"semidepth {name}: error: ") and "cuda" in err[0].lower(), (
            name,
            err,
        )
    assert not (tmp_path / "run").exists() and not (tmp_path / "pred").exists()


def test_evaluate_help_names_files_a_run_writes():
    out = subprocess.run(
        [sys.executable, "-m", "semidepth.cli", "evaluate", "--help"], capture_output=True, text=True, timeout=120
    )
    assert out.returncode == 0
    text = " ".join(out.stdout.split())
    assert "RUN_DIR/depth_net.pt" in text and "RUN_DIR/checkpoint.pt" in text and "checkpoints/" not in text
    for flag in ("--ground-truth", "--gt-depths", "--predictions", "--scaling", "--save-predictions"):
        assert flag in text
