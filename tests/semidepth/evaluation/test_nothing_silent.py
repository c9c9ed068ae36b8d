"""evaluate says what it did not do: predictions of the wrong kind, lines skipped (--strict),
a missing root, and the counts on the first line."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from semidepth.cli import main

DRIVE = "2011_09_26/2011_09_26_drive_0001_sync"


def _files(tmp_path: Path, predictions: np.ndarray) -> list[str]:
    split = tmp_path / "split.txt"
    split.write_text(f"{DRIVE} 5 l\n{DRIVE} 6 l\n")
    truth = np.stack([np.full((6, 10), 10.0, np.float32), np.full((6, 10), 20.0, np.float32)])
    np.savez(tmp_path / "gt.npz", data=truth)
    np.save(tmp_path / "p.npy", predictions.astype(np.float32))
    return [
        "evaluate",
        "--quiet",
        "--split",
        str(split),
        "--gt-depths",
        str(tmp_path / "gt.npz"),
        "--predictions",
        str(tmp_path / "p.npy"),
        "--scaling",
        "none",
        "--protocol",
        "eigen_benchmark",
    ]


def test_depths_read_as_disparities_are_warned_of(tmp_path, capsys):
    depths = np.stack([np.full((3, 5), 11.0), np.full((3, 5), 19.0)])  # metres, near the truth
    args = _files(tmp_path, depths)
    assert main(args) == 0  # the default --prediction-kind disparity: depth = 1 / value, about 0.07 m
    captured = capsys.readouterr()
    warning = [line for line in captured.err.splitlines() if line.startswith("warning:")]
    assert len(warning) == 1 and "--prediction-kind disparity" in warning[0] and "are these depth values?" in warning[0]
    assert main([*args, "--prediction-kind", "depth"]) == 0
    assert "warning:" not in capsys.readouterr().err
    # Median scaling takes the scale from the truth: the kind cannot be told, and nothing is said.
    assert main([*args[:-4], "--scaling", "median", "--protocol", "eigen_benchmark"]) == 0
    assert "warning:" not in capsys.readouterr().err


def test_skipped_lines_are_counted_first_and_refused_with_strict(tmp_path, capsys):
    annotated = tmp_path / "annotated"
    maps = annotated / "train" / DRIVE.split("/")[1] / "proj_depth" / "groundtruth" / "image_02"
    maps.mkdir(parents=True)
    from kittiprep.io.images import write_depth_png

    write_depth_png(maps / "0000000005.png", np.full((6, 10), 10.0, np.float32))
    split = tmp_path / "split.txt"
    split.write_text(f"{DRIVE} 5 l\n{DRIVE} 7 l\n")  # frame 7: a typo, no map
    np.save(tmp_path / "p.npy", np.full((2, 3, 5), 10.0, np.float32))
    out = tmp_path / "m.json"
    args = [
        "evaluate",
        "--quiet",
        "--split",
        str(split),
        "--annotated",
        str(annotated),
        "--predictions",
        str(tmp_path / "p.npy"),
        "--prediction-kind",
        "depth",
        "--scaling",
        "none",
        "--out",
        str(out),
    ]
    assert main(args) == 0
    printed = capsys.readouterr().out.splitlines()
    assert printed[0] == "scored 1 images, skipped 1 (listed at the end; --strict refuses any skip)"
    assert printed[-2] == f"1 images not scored, no annotated map: {DRIVE} 7 l"
    assert json.loads(out.read_text())["counts"] == {"scored": 1, "skipped": 1}
    out.unlink()
    assert main([*args, "--strict"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [
        f"semidepth evaluate: error: {split}: 1 of its 2 images are not scored (the first: {DRIVE} 7 l, no annotated map); "
        "--strict refuses any skip"
    ]
    assert not out.exists()
    # A missing annotated root: one line naming it, not "no annotated map" per line.
    assert main([*args[:5], str(tmp_path / "nowhere"), *args[6:]]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"semidepth evaluate: error: {tmp_path / 'nowhere'}: annotated maps' root does not exist"]


def test_no_doubled_prefix_and_no_training_note_for_files(tmp_path, capsys):
    args = _files(tmp_path, np.stack([np.full((3, 5), 11.0), np.full((3, 5), 19.0)]))
    assert main([*args, "--prediction-kind", "depth"]) == 0
    assert "training's validation" not in capsys.readouterr().out  # no network, no training
    assert main(args[:-4] + ["--scaling", "median", "--scale-factor", "2", "--protocol", "eigen_benchmark"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("semidepth evaluate: error: --scale-factor goes with") and "error: evaluate:" not in err


@pytest.mark.parametrize("metrics, column", [("field", "silog"), ("kitti_completion", "rmse_mm")])
def test_metric_set_names_itself(tmp_path, capsys, metrics, column):
    args = _files(tmp_path, np.stack([np.full((3, 5), 11.0), np.full((3, 5), 19.0)]))
    out = tmp_path / "m.json"
    assert main([*args, "--prediction-kind", "depth", "--metrics", metrics, "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert f"metrics: {metrics} (" in printed and column in printed
    report = json.loads(out.read_text())
    assert report["metric_set"]["name"] == metrics and column in report["mean"]["sparse"]
    if column == "rmse_mm":
        assert report["mean"]["sparse"]["rmse_mm"] == pytest.approx(1000.0)  # 1 m off, both images
