"""``kittiprep synth-mirror``: which drives and frames a split file asks for, where they go.

Generated mirrors (with .jpg images, gaps, a second run, the refusal) and the whole chain on
one: tests/pipelines/test_kitti_mirror.py.
"""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import cv2
import numpy as np
import pytest

from kittiprep.io.images import png_to_jpeg, write_rgb
from kittiprep.io.layout import SynthRoot
from kittiprep.synth.mirror import MirrorConfig, _write_splits, plan_mirror

SPLITS = Path(__file__).resolve().parents[3].parent / "shared" / "splits"


def _split(tmp_path: Path, lines: list[str], name: str = "eigen/test_files.txt") -> Path:
    path = tmp_path / "in" / name
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + "\n")
    return path


def test_plan_takes_the_closest_named_frames(tmp_path):
    split = _split(
        tmp_path,
        [
            "2011_09_26/2011_09_26_drive_0002_sync 0000000069 l",
            "2011_09_26/2011_09_26_drive_0002_sync 30 l",
            "2011_09_26/2011_09_26_drive_0002_sync 0000000054 r",
            "2011_09_26/2011_09_26_drive_0002_sync 57 l",
            "2011_10_03/2011_10_03_drive_0027_sync 2 l",
            "2011_10_03/2011_10_03_drive_0027_sync 400 l",
        ],
    )
    a, b = plan_mirror(MirrorConfig(out=tmp_path, splits=(split,), frames_per_drive=2, map_window=5))
    assert (a.name, a.frames, a.first_frame, a.count, a.subset) == (
        "2011_09_26_drive_0002_sync",
        (54, 57),
        49,
        14,
        "val",
    )
    # Frame 2 cannot have an annotated map (KITTI's start 5 frames in): 400 is taken alone.
    assert (b.date, b.frames, b.first_frame, b.count, b.subset) == ("2011_10_03", (400,), 395, 11, "train")
    assert a.seed != b.seed and plan_mirror(MirrorConfig(out=tmp_path, splits=(split,)))[0].seed == a.seed
    gaps = plan_mirror(MirrorConfig(out=tmp_path, splits=(split,), drop_scans=3))
    assert [d.dropped for d in gaps] == [(55, 56), (399,)]  # interior, never a named frame, one drive at a time


def test_plan_of_the_real_eigen_test_split(tmp_path):
    split = SPLITS / "eigen" / "test_files.txt"
    if not split.is_file():
        pytest.skip(f"split files not found at {SPLITS}")
    drives = plan_mirror(MirrorConfig(out=tmp_path, splits=(split,), frames_per_drive=1, map_window=1))
    assert Counter(d.date for d in drives) == {
        "2011_09_26": 21,
        "2011_09_28": 1,
        "2011_09_29": 1,
        "2011_09_30": 3,
        "2011_10_03": 2,
    }
    assert all(d.count == 3 and d.first_frame == d.frames[0] - 1 for d in drives)
    five = plan_mirror(MirrorConfig(out=tmp_path, splits=(split,), drives_per_date=1))
    assert [d.date for d in five] == ["2011_09_26", "2011_09_28", "2011_09_29", "2011_09_30", "2011_10_03"]
    # The SemiDepth list names each frame's subset; the mirror files the maps there.
    withgt = SPLITS / "semidepth" / "eigen_test_files_withGT.txt"
    subsets = {d.name: d.subset for d in plan_mirror(MirrorConfig(out=tmp_path, splits=(withgt,)))}
    assert subsets["2011_09_26_drive_0009_sync"] == "train" and subsets["2011_10_03_drive_0047_sync"] == "val"


def test_split_files_cut_to_the_frames_held(tmp_path):
    lines = [
        "2011_09_26/2011_09_26_drive_0002_sync 0000000069 l",
        "2011_09_26/2011_09_26_drive_0002_sync 0000000069 r",
        "2011_09_26/2011_09_26_drive_0002_sync 0000000003 l",
        "2011_09_28/2011_09_28_drive_0002_sync 24 l",
    ]
    split = _split(tmp_path, lines, "eigen_zhou/train_files.txt")
    cfg = MirrorConfig(out=tmp_path / "m", splits=(split,), frames_per_drive=1)
    written = _write_splits(cfg, plan_mirror(cfg))
    target = SynthRoot(tmp_path / "m").splits / "eigen_zhou" / "train_files.txt"
    assert written == [{"source": str(split.resolve()), "written": str(target), "lines": 4, "kept": 3}]
    assert target.read_text().splitlines() == [
        lines[0],
        lines[1],
        lines[3],
    ]  # frame 3 cannot have a map: 69 is held, both sides


def test_jpeg_conversion_is_monodepth2s(tmp_path):
    rng = np.random.default_rng(0)
    rgb = cv2.GaussianBlur(rng.integers(0, 256, (375, 1242, 3), dtype=np.uint8), (7, 7), 2)
    png = tmp_path / "0000000000.png"
    write_rgb(png, rgb)
    jpg = png_to_jpeg(png)
    assert jpg == tmp_path / "0000000000.jpg" and not png.exists()
    back = cv2.cvtColor(cv2.imread(str(jpg)), cv2.COLOR_BGR2RGB)
    assert back.shape == rgb.shape
    psnr = 10 * np.log10(255**2 / np.mean((back.astype(float) - rgb) ** 2))
    assert 30 < psnr < 60  # lossy, at quality 92
