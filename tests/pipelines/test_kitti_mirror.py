"""The whole KITTI chain on a mini mirror of all five recording days (CI scale).

``kittiprep synth-mirror`` writes one drive per day under a real Eigen test drive's name (a
named frame each, two for 2011_09_26_drive_0002 so the scan between them can be removed;
single-scan maps, ``--map-window 0``, to keep CI fast: bench/results/mirror.md times KITTI's
11-scan maps), then adds a ``.jpg`` drive in a second run. ``python -m pipelines kitti`` runs
project -> audit -> cache -> train -> evaluate on it: the cache must hold samples of the five
image sizes with each day's intrinsics, and each test image must be scored at its own size.
"""

from __future__ import annotations

import json

import cv2
import h5py
import numpy as np
import pytest

from kittiprep.calibration import load_calibration
from kittiprep.cli import main as kittiprep_main
from kittiprep.io.images import read_depth_png, read_rgb
from kittiprep.io.layout import SynthRoot
from kittiprep.io.timestamps import read_timestamps
from pipelines.kitti import main as kitti_main

# Lines of monodepth2's splits/eigen/test_files.txt (one drive per day; 71 added beside 69).
LINES = [
    "2011_09_26/2011_09_26_drive_0002_sync 0000000069 l",
    "2011_09_26/2011_09_26_drive_0002_sync 0000000071 l",
    "2011_09_28/2011_09_28_drive_0002_sync 0000000024 l",
    "2011_09_29/2011_09_29_drive_0071_sync 0000000252 l",
    "2011_09_30/2011_09_30_drive_0016_sync 0000000132 l",
    "2011_10_03/2011_10_03_drive_0027_sync 0000002906 l",
]
JPG_LINE = "2011_09_26/2011_09_26_drive_0009_sync 0000000016 l"  # of eigen_zhou/val_files.txt
SIZES = {
    "2011_09_26": (1242, 375),
    "2011_09_28": (1224, 370),
    "2011_09_29": (1238, 374),
    "2011_09_30": (1226, 370),
    "2011_10_03": (1241, 376),
}
HEIGHT, WIDTH = 64, 128


def _split(folder, name: str, lines: list[str]):
    path = folder / "in" / name
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.fixture(scope="module")
def mirror(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("mirror")
    root = SynthRoot(tmp / "kitti")
    common = ["--out", str(root.root), "--map-window", "0", "--jobs", "2", "--quiet"]
    assert (
        kittiprep_main(
            [
                "synth-mirror",
                "--split",
                str(_split(tmp, "eigen/test_files.txt", LINES)),
                "--frames-per-drive",
                "2",
                "--drop-scans",
                "1",
                *common,
            ]
        )
        == 0
    )
    assert (
        kittiprep_main(
            ["synth-mirror", "--split", str(_split(tmp, "eigen_zhou/val_files.txt", [JPG_LINE])), "--jpg", *common]
        )
        == 0
    )
    return root


def test_refuses_to_overwrite_a_drive(mirror, capsys):
    split = mirror.root.parent / "in" / "eigen" / "test_files.txt"
    assert kittiprep_main(["synth-mirror", "--out", str(mirror.root), "--split", str(split), "--map-window", "0"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "2011_09_26_drive_0002_sync: drive already exists (use --overwrite" in err[0]


def test_jpg_drive_added_by_a_second_run(mirror):
    manifest = json.loads(mirror.manifest.read_text())
    assert [(d["name"], d["image_ext"]) for d in manifest["drives"]][:2] == [
        ("2011_09_26_drive_0002_sync", "png"),
        ("2011_09_26_drive_0009_sync", "jpg"),
    ]
    assert len(manifest["drives"]) == 6 and len(manifest["splits"]) == 2
    paths = mirror.drive("2011_09_26", "2011_09_26_drive_0009_sync")
    for cam in range(4):
        assert sorted(p.name for p in paths.image_dir(cam).iterdir()) == ["0000000016.jpg"]
    assert cv2.imread(str(paths.image_dir(2) / "0000000016.jpg")).shape == (375, 1242, 3)
    assert mirror.annotated_maps(paths.name, "train").path(2, 16).is_file()


def test_mirror_is_kitti_of_five_days(mirror):
    manifest = json.loads(mirror.manifest.read_text())
    assert manifest["dropped_scans"] == ["2011_09_26/2011_09_26_drive_0002_sync 70"]
    assert {d["name"]: (d["frames"], d["subset"]) for d in manifest["drives"] if d["image_ext"] == "png"} == {
        "2011_09_26_drive_0002_sync": ([69, 71], "val"),
        "2011_09_28_drive_0002_sync": ([24], "train"),
        "2011_09_29_drive_0071_sync": ([252], "train"),
        "2011_09_30_drive_0016_sync": ([132], "val"),
        "2011_10_03_drive_0027_sync": ([2906], "train"),
    }
    for d in (d for d in manifest["drives"] if d["image_ext"] == "png"):
        paths = mirror.drive(d["date"], d["name"])
        assert load_calibration(paths.date_dir).image_size == SIZES[d["date"]]
        assert (
            len(read_timestamps(paths.timestamps("velodyne_points"))) == max(d["frames"]) + 1
        )  # a line per index from 0
        for frame in d["frames"]:
            assert read_rgb(paths.image(3, frame)).shape == (SIZES[d["date"]][1], SIZES[d["date"]][0], 3)
            for cam in (2, 3):
                depth = read_depth_png(mirror.annotated_maps(d["name"], d["subset"]).path(cam, frame), SIZES[d["date"]])
                assert np.count_nonzero(depth) > 0.01 * depth.size  # one scan's points the stereo check keeps
    gap = mirror.drive("2011_09_26", "2011_09_26_drive_0002_sync")
    assert gap.frames() == [69, 71] and gap.image(2, 70).is_file()  # the scan is gone, the images stay
    assert not mirror.annotated_maps(gap.name, "val").path(2, 70).exists()  # and so are its maps, made from the scans
    assert mirror.split_file("x/eigen/test_files.txt").read_text().splitlines() == LINES


def test_pipeline_runs_on_the_mirror(mirror, tmp_path):
    split = mirror.split_file("eigen/test_files.txt")
    train = tmp_path / "train_files.txt"  # the five days' drives and the .jpg drive
    train.write_text(split.read_text() + mirror.split_file("eigen_zhou/val_files.txt").read_text())
    work = tmp_path / "run"
    assert (
        kitti_main(
            [
                "--raw",
                str(mirror.raw),
                "--annotated",
                str(mirror.annotated),
                "--train-split",
                str(train),
                "--test-split",
                str(split),
                "--truth",
                str(mirror.truth),
                "--out",
                str(work),
                "--encoder",
                "resnet18",
                "--steps",
                "1",
                "--batch-size",
                "2",
                "--height",
                str(HEIGHT),
                "--width",
                str(WIDTH),
                "--workers",
                "0",
                "--jobs",
                "1",
            ]
        )
        == 0
    )
    for stage in ("project", "audit", "cache", "train", "evaluate", "report"):
        assert (work / ".stages" / f"{stage}.json").is_file()
    # The gap's frame is not projected; the named frames are.
    projected = work / "projected" / "2011_09_26_drive_0002_sync" / "proj_depth" / "velodyne_raw" / "image_02"
    assert sorted(p.name for p in projected.iterdir()) == [f"00000000{k}.png" for k in (69, 71)]
    with h5py.File(work / "cache" / "train.h5", "r") as f:
        dates = [d.decode() for d in f["frame_id/date"][()]]
        sizes = {date: tuple(int(v) for v in size[::-1]) for date, size in zip(dates, f["original_size"][()])}
        K_left, bf = f["K_left"][()], f["bf"][()]
        assert f.attrs["n_samples"] == 7 and f["left"].shape[2:] == (HEIGHT, WIDTH)
        exts = json.loads(f.attrs["image_ext"])
    assert sizes == SIZES  # five original sizes in one cache
    assert exts["2011_09_26_drive_0009_sync"] == "jpg" and sum(e == "png" for e in exts.values()) == 5
    for date, K, b in zip(dates, K_left, bf):
        calib = load_calibration(mirror.date_dir(date))
        width = calib.image_size[0]
        # Each sample's intrinsics are its own day's, scaled to the cache's width.
        assert K[0, 0] == pytest.approx(calib.focal_length * WIDTH / width, rel=1e-9)
        assert b == pytest.approx(calib.baseline * calib.focal_length * WIDTH / width, rel=1e-6)
    metrics = json.loads((work / "metrics.json").read_text())
    assert metrics["images"] == 6 and metrics["missing_ground_truth"] == []
    scored = {row["name"].split("/")[0]: tuple(row["size"]) for row in metrics["per_image"]}
    assert scored == SIZES  # each prediction resized to its own image's size
    assert all(np.isfinite(row["sparse"]["abs_rel"]) and "dense" in row for row in metrics["per_image"])


def test_inspect_reports_the_mirror_s_gaps(mirror, capsys):
    split = mirror.split_file("eigen/test_files.txt")
    assert (
        kittiprep_main(
            ["inspect", str(mirror.raw), "--annotated", str(mirror.annotated), "--split", str(split), "--json"]
        )
        == 0
    )
    report = json.loads(capsys.readouterr().out)
    assert {date: tuple(d["image_size"]) for date, d in report["dates"].items()} == SIZES
    assert all(not d["calib_missing"] for d in report["dates"].values())
    drives = {d["drive"]: d for d in report["drives"]}
    assert len(drives) == 6 and drives["2011_09_26_drive_0009_sync"]["image_ext"] == "jpg"
    assert sum(d["image_ext"] == "png" for d in drives.values()) == 5
    # The planted gap: the scan of 2011_09_26_drive_0002 frame 70 was removed, its images stay.
    gap = drives["2011_09_26_drive_0002_sync"]
    assert (gap["frames"], gap["scans"]) == (3, 2)
    assert gap["missing"] == {"70": "no scan"}, gap
    assert all(not d["missing"] for name, d in drives.items() if name != gap["drive"]), drives
    # Every line of the split names a frame with a scan, images and an annotated map.
    assert report["split"]["frames"] == len(LINES) and all(not u["not_usable"] for u in report["stages"].values()), (
        report["stages"]
    )
