"""Scoring the way the field scores, on the real frames: the raw-LiDAR truth (monodepth2's eigen),
monodepth2's gt_depths.npz, another method's predictions with its scalings, and the protocol
written into the output."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from kittiprep.calibration import load_calibration
from kittiprep.geometry.lidar_truth import lidar_truth_map
from kittiprep.io.images import read_depth_png, read_rgb
from kittiprep.io.velodyne import read_scan
from semidepth.cli import main
from semidepth.evaluation.inference import load_inference_model, predict_with
from semidepth.evaluation.protocol import EvalSettings, evaluate_image

REAL = Path(__file__).resolve().parents[3].parent / "shared" / "kitti_real"
D1, D9 = "2011_09_26/2011_09_26_drive_0001_sync", "2011_09_26/2011_09_26_drive_0009_sync"
pytestmark = pytest.mark.skipif(
    not (REAL / "raw" / D1).is_dir(), reason=f"real KITTI frames not found at {REAL} (../shared)"
)
RAW, ANNOT = str(REAL / "raw"), str(REAL / "data_depth_annotated")


def _split(tmp_path: Path, lines: list[str]) -> Path:
    path = tmp_path / "split.txt"
    path.write_text("".join(line + "\n" for line in lines))
    return path


def _evaluate(*args: str) -> int:
    return main(["evaluate", "--quiet", "--device", "cpu", *args])


def test_lidar_truth_scores_every_frame_with_a_scan(tiny_model, tmp_path, capsys):
    split = _split(tmp_path, [f"{D1} 5 l", f"{D1} 25 r", f"{D1} 45 l", f"{D9} 3 l"])
    out = tmp_path / "lidar.json"
    assert (
        _evaluate(
            "--checkpoint",
            str(tiny_model),
            "--raw",
            RAW,
            "--split",
            str(split),
            "--protocol",
            "eigen",
            "--out",
            str(out),
        )
        == 0
    )
    printed = capsys.readouterr().out
    assert (
        "protocol: eigen (monodepth2's eigen): raw LiDAR (Velodyne x, monodepth2 export pixels), garg crop, truth within "
        "0.001-80 m, predictions clamped to 0.001-80 m, full resolution, no scaling"
    ) in printed
    assert "paper (Table 1" not in printed  # the paper's row stands beside its own protocol only
    report = json.loads(out.read_text())
    assert report["images"] == 4 and report["missing"] == {}  # drive 0009 has no annotated map, every frame a scan
    p = report["protocol"]
    assert (p["name"], p["ground_truth"], p["depth"], p["pixels"], p["crop"], p["truth_range"]) == (
        "eigen",
        "lidar",
        "velodyne_x",
        "monodepth2",
        "garg",
        "depth_range",
    )
    # The right image of frame 25 against camera 3's LiDAR truth as monodepth2 exports it, by hand.
    net = load_inference_model(tiny_model, device="cpu")
    drive = REAL / "raw" / D1
    rgb = read_rgb(drive / "image_03" / "data" / "0000000025.png")
    scan, calib = read_scan(drive / "velodyne_points" / "data" / "0000000025.bin"), load_calibration(drive.parent)
    pred = 1.0 / predict_with(net, rgb)
    want = evaluate_image(pred, lidar_truth_map(scan, calib, 3, pixels="monodepth2"), EvalSettings())
    row = report["per_image"][1]
    assert row["name"] == f"{D1} 25 r" and row["sparse"]["abs_rel"] == pytest.approx(want.abs_rel, rel=1e-6)
    # --ground-truth lidar alone: pixel centres, a protocol of its own.
    centres = tmp_path / "centres.json"
    assert (
        _evaluate(
            "--checkpoint",
            str(tiny_model),
            "--raw",
            RAW,
            "--split",
            str(split),
            "--ground-truth",
            "lidar",
            "--out",
            str(centres),
        )
        == 0
    )
    assert (
        "protocol: custom (choices of one's own, no published protocol): raw LiDAR (Velodyne x, pixel centres)"
        in capsys.readouterr().out
    )
    row = json.loads(centres.read_text())["per_image"][1]
    assert row["sparse"]["abs_rel"] == pytest.approx(
        evaluate_image(pred, lidar_truth_map(scan, calib, 3), EvalSettings()).abs_rel, rel=1e-6
    )
    # The annotated truth of the same split: only drive 0001's three images.
    assert (
        _evaluate(
            "--checkpoint",
            str(tiny_model),
            "--raw",
            RAW,
            "--annotated",
            ANNOT,
            "--split",
            str(split),
            "--out",
            str(tmp_path / "a.json"),
        )
        == 0
    )
    annotated = json.loads((tmp_path / "a.json").read_text())
    assert annotated["images"] == 3 and annotated["missing"] == {f"{D9} 3 l": "no annotated map"}
    assert annotated["protocol"]["ground_truth"] == "annotated" and annotated["protocol"]["name"] == "semidepth"
    assert "paper (Table 1, semi)" not in capsys.readouterr().out  # 3 images, not the paper's 652
    # monodepth2's eigen_benchmark: the same maps, every pixel with truth, no crop; only the prediction clamped.
    bench = tmp_path / "benchmark.json"
    assert (
        _evaluate(
            "--checkpoint",
            str(tiny_model),
            "--raw",
            RAW,
            "--annotated",
            ANNOT,
            "--split",
            str(split),
            "--protocol",
            "eigen_benchmark",
            "--out",
            str(bench),
        )
        == 0
    )
    rows = json.loads(bench.read_text())["per_image"]
    gt = read_depth_png(
        REAL
        / "data_depth_annotated"
        / "train"
        / D1.split("/")[1]
        / "proj_depth"
        / "groundtruth"
        / "image_03"
        / "0000000025.png"
    )
    scored = gt > 0
    p_clamped = np.clip(pred[scored], 1e-3, 80.0)
    assert rows[1]["name"] == f"{D1} 25 r"
    assert rows[1]["sparse"]["abs_rel"] == pytest.approx(
        float(np.mean(np.abs(p_clamped - gt[scored]) / gt[scored])), rel=1e-5
    )
    assert rows[1]["sparse"]["abs_rel"] != pytest.approx(annotated["per_image"][1]["sparse"]["abs_rel"], rel=1e-6)


def test_raw_source_cache_scores_against_lidar(tiny_model, tmp_path, capsys):
    from kittiprep.cli import main as kittiprep

    cache = tmp_path / "raw.h5"
    assert (
        kittiprep(
            [
                "cache",
                "--raw",
                RAW,
                "--drives",
                D9.split("/")[1],
                "--source",
                "raw",
                "--height",
                "64",
                "--width",
                "128",
                "--out",
                str(cache),
            ]
        )
        == 0
    )
    capsys.readouterr()
    assert _evaluate("--checkpoint", str(tiny_model), "--cache", str(cache)) == 2
    assert "give --annotated (the annotated maps), or score against --ground-truth lidar" in capsys.readouterr().err
    out = tmp_path / "m.json"
    assert (
        _evaluate("--checkpoint", str(tiny_model), "--cache", str(cache), "--ground-truth", "lidar", "--out", str(out))
        == 0
    )
    assert json.loads(out.read_text())["images"] == 25


def test_saved_predictions_and_gt_depths_round_trip(tiny_model, tmp_path, capsys):
    lines = [f"{D1} 5 l", f"{D1} 25 l", f"{D1} 25 r", f"{D9} 0 l"]
    split = _split(tmp_path, lines)
    net_json, saved = tmp_path / "net.json", tmp_path / "disps.npy"
    assert (
        _evaluate(
            "--checkpoint",
            str(tiny_model),
            "--raw",
            RAW,
            "--split",
            str(split),
            "--ground-truth",
            "lidar",
            "--save-predictions",
            str(saved),
            "--out",
            str(net_json),
        )
        == 0
    )
    net = json.loads(net_json.read_text())
    disps = np.load(saved)
    assert disps.shape == (4, 64, 128) and disps.dtype == np.float32 and (0 < disps).all() and (disps < 1).all()
    # The network's own predictions, scored as another method's: the same numbers.
    files_json = tmp_path / "files.json"
    assert (
        _evaluate(
            "--predictions",
            str(saved),
            "--scaling",
            "none",
            "--raw",
            RAW,
            "--split",
            str(split),
            "--ground-truth",
            "lidar",
            "--out",
            str(files_json),
        )
        == 0
    )
    files = json.loads(files_json.read_text())
    assert [r["name"] for r in files["per_image"]] == lines
    for a, b in zip(net["per_image"], files["per_image"]):
        assert a["sparse"]["abs_rel"] == pytest.approx(b["sparse"]["abs_rel"], rel=1e-5)
    # monodepth2's gt_depths.npz made from the same truth (maps of one camera per line, object array).
    maps = np.empty(len(lines), dtype=object)
    for i, line in enumerate(lines):
        drive, frame, side = line.split()
        d = REAL / "raw" / drive
        maps[i] = lidar_truth_map(
            read_scan(d / "velodyne_points" / "data" / f"{int(frame):010d}.bin"),
            load_calibration(d.parent),
            2 if side == "l" else 3,
        )
    gt_file = tmp_path / "gt_depths.npz"
    np.savez_compressed(gt_file, data=maps)
    pure = tmp_path / "pure.json"
    # A file whose contents do not say its protocol is refused in one line, not scored as "custom".
    assert (
        _evaluate(
            "--predictions",
            str(saved),
            "--scaling",
            "none",
            "--gt-depths",
            str(gt_file),
            "--split",
            str(split),
            "--out",
            str(pure),
        )
        == 2
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert (
        len(err) == 1
        and f"{gt_file}: a monodepth2 gt_depths file does not say whose truth it holds" in err[0]
        and "--protocol" in err[0]
    )
    assert not pure.exists()
    assert (
        _evaluate(
            "--predictions",
            str(saved),
            "--scaling",
            "none",
            "--gt-depths",
            str(gt_file),
            "--split",
            str(split),
            "--protocol",
            "semidepth",
            "--out",
            str(pure),
        )
        == 0
    )  # files only: no --raw
    assert json.loads(pure.read_text())["mean"]["sparse"]["abs_rel"] == pytest.approx(
        net["mean"]["sparse"]["abs_rel"], rel=1e-5
    )
    named = tmp_path / "named.json"
    assert (
        _evaluate(
            "--predictions",
            str(saved),
            "--scaling",
            "none",
            "--gt-depths",
            str(gt_file),
            "--split",
            str(split),
            "--protocol",
            "eigen",
            "--out",
            str(named),
        )
        == 0
    )
    assert (
        json.loads(named.read_text())["protocol"]["name"] == "eigen"
        and "protocol: eigen (monodepth2's eigen)" in capsys.readouterr().out
    )
    with_net = tmp_path / "with_net.json"
    assert (
        _evaluate(
            "--checkpoint",
            str(tiny_model),
            "--raw",
            RAW,
            "--split",
            str(split),
            "--gt-depths",
            str(gt_file),
            "--protocol",
            "eigen",
            "--out",
            str(with_net),
        )
        == 0
    )
    assert json.loads(with_net.read_text())["mean"]["sparse"]["abs_rel"] == pytest.approx(
        net["mean"]["sparse"]["abs_rel"], rel=1e-5
    )
    # A stereo method's disparities off by a fixed factor, and a monocular one off by an unknown scale.
    np.save(tmp_path / "x7.npy", disps * 7.0)
    fixed = tmp_path / "fixed.json"
    assert (
        _evaluate(
            "--predictions",
            str(tmp_path / "x7.npy"),
            "--scaling",
            "fixed",
            "--scale-factor",
            "7",
            "--gt-depths",
            str(gt_file),
            "--protocol",
            "eigen",
            "--split",
            str(split),
            "--out",
            str(fixed),
        )
        == 0
    )
    assert json.loads(fixed.read_text())["mean"]["sparse"]["abs_rel"] == pytest.approx(
        net["mean"]["sparse"]["abs_rel"], rel=1e-4
    )
    median = tmp_path / "median.json"
    assert (
        _evaluate(
            "--predictions",
            str(tmp_path / "x7.npy"),
            "--scaling",
            "median",
            "--gt-depths",
            str(gt_file),
            "--protocol",
            "eigen",
            "--split",
            str(split),
            "--out",
            str(median),
        )
        == 0
    )
    rows = json.loads(median.read_text())["per_image"]
    assert all(r["scale"] > 1 for r in rows) and json.loads(median.read_text())["protocol"]["scaling"] == "median"
    # The network scaled the same way: the same numbers (median scaling is blind to a fixed factor).
    net_median = tmp_path / "net_median.json"
    assert (
        _evaluate(
            "--checkpoint",
            str(tiny_model),
            "--raw",
            RAW,
            "--split",
            str(split),
            "--gt-depths",
            str(gt_file),
            "--protocol",
            "eigen",
            "--scaling",
            "median",
            "--out",
            str(net_median),
        )
        == 0
    )
    for a, b in zip(json.loads(net_median.read_text())["per_image"], rows):
        assert a["sparse"]["abs_rel"] == pytest.approx(b["sparse"]["abs_rel"], rel=1e-4) and b[
            "scale"
        ] == pytest.approx(7 * a["scale"], rel=1e-4)


def test_wrong_lengths_and_shapes_are_one_line(tiny_model, tmp_path, capsys):
    split = _split(tmp_path, [f"{D1} 5 l", f"{D1} 25 l", f"{D1} 45 l"])
    np.savez(tmp_path / "gt.npz", data=np.zeros((2, 375, 1242), dtype=np.float32))
    np.save(tmp_path / "p.npy", np.ones((5, 64, 128), dtype=np.float32))
    np.save(tmp_path / "flat.npy", np.ones((3, 64), dtype=np.float32))
    out = tmp_path / "never.json"
    cases = [
        (
            ["--predictions", str(tmp_path / "p.npy"), "--scaling", "none", "--raw", RAW, "--annotated", ANNOT],
            f"{tmp_path / 'p.npy'}: holds 5 predictions, the split file has 3 lines",
        ),
        (
            [
                "--checkpoint",
                str(tiny_model),
                "--raw",
                RAW,
                "--gt-depths",
                str(tmp_path / "gt.npz"),
                "--protocol",
                "eigen",
            ],
            f"{tmp_path / 'gt.npz'}: holds 2 maps, the split file has 3 lines",
        ),
        (
            ["--predictions", str(tmp_path / "flat.npy"), "--scaling", "none", "--raw", RAW, "--annotated", ANNOT],
            r"expected an (N, H, W) numeric array, got float32 (3, 64)",
        ),
        (
            ["--predictions", str(tmp_path / "p.npy"), "--raw", RAW, "--annotated", ANNOT],
            "--predictions: say how they are scaled",
        ),
    ]
    for args, message in cases:
        assert _evaluate(*args, "--split", str(split), "--out", str(out)) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and message in err[0] and err[0].startswith("semidepth evaluate: error: ")
        assert not out.exists()
