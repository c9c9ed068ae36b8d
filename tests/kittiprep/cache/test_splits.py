"""Split files (monodepth2 and SemiDepth formats, the real ones in ../shared/splits) and drive discovery."""

from __future__ import annotations

from pathlib import Path

import pytest

from kitbase.errors import KittiFormatError
from kittiprep.io.splits import FrameRef, discover_frames, parse_drive_name, parse_split_text, read_split, split_line

SPLITS = Path(__file__).resolve().parents[3].parent / "shared" / "splits"


def _split(rel: str) -> Path:
    path = SPLITS / rel
    if not path.is_file():
        pytest.skip(f"split file not found at {path} (it lives outside the repository, in ../shared/splits)")
    return path


def test_split_line_is_read_back():
    ref = FrameRef("2011_09_26", "2011_09_26_drive_0002_sync", 69)
    lines = [split_line(ref), split_line(ref, 3)]
    assert lines == ["2011_09_26/2011_09_26_drive_0002_sync 69 l", "2011_09_26/2011_09_26_drive_0002_sync 69 r"]
    split = parse_split_text("\n".join(lines))
    assert (
        split.frames == (ref,) and split.frames[0].cams == (2, 3) and [r.cams for r in split.line_refs] == [(2,), (3,)]
    )


def test_monodepth2_lines_padded_or_not_and_sides_merged():
    text = (
        "2011_09_26/2011_09_26_drive_0002_sync 0000000069 l\n"
        "\n"
        "2011_09_29/2011_09_29_drive_0026_sync 1 r\n"
        "2011_09_26/2011_09_26_drive_0002_sync 69 r\n"
        "2011_09_26/2011_09_26_drive_0002_sync 54\n"
    )
    split = parse_split_text(text, "s.txt")
    assert split.format == "monodepth2" and split.lines == 4 and split.duplicates == 1
    assert split.frames == (
        FrameRef("2011_09_26", "2011_09_26_drive_0002_sync", 69),
        FrameRef("2011_09_29", "2011_09_29_drive_0026_sync", 1),
        FrameRef("2011_09_26", "2011_09_26_drive_0002_sync", 54),
    )
    assert [f.line for f in split.frames] == [1, 3, 5]
    assert split.frames[0].key == "2011_09_26/2011_09_26_drive_0002_sync 69"


def test_semidepth_four_column_lines():
    line = (
        "KITTI/KITTI_Raw/2011_09_26/2011_09_26_drive_0002_sync/image_02/data/0000000069.png "
        "KITTI/KITTI_Raw/2011_09_26/2011_09_26_drive_0002_sync/image_03/data/0000000069.png "
        "KITTI/KITTI_Depth/data_depth_annotated/val/2011_09_26_drive_0002_sync/proj_depth/groundtruth/image_02/0000000069.png "
        "KITTI/KITTI_Depth/data_depth_annotated/val/2011_09_26_drive_0002_sync/proj_depth/groundtruth/image_03/0000000069.png"
    )
    split = parse_split_text(line + "\n")
    assert split.format == "semidepth"
    (ref,) = split.frames
    assert (ref.date, ref.drive, ref.frame, ref.subset) == ("2011_09_26", "2011_09_26_drive_0002_sync", 69, "val")


GOOD4 = (
    "R/2011_09_26/2011_09_26_drive_0002_sync/image_02/data/0000000069.png R/2011_09_26/2011_09_26_drive_0002_sync/image_03/data/0000000069.png "
    "D/val/2011_09_26_drive_0002_sync/proj_depth/groundtruth/image_02/0000000069.png D/val/2011_09_26_drive_0002_sync/proj_depth/groundtruth/image_03/0000000069.png"
)


@pytest.mark.parametrize(
    "text, fragment",
    [
        ("", "names no frame"),
        ("# only a comment\n", "names no frame"),
        ("2011_09_26/2011_09_26_drive_0002_sync 69 l extra more\n", "got 5 fields"),
        ("2011_09_26/2011_09_26_drive_0002_sync 69 x\n", "side must be 'l' or 'r'"),
        ("2011_09_26/2011_09_26_drive_0002_sync six l\n", "frame index is not a number"),
        ("2011_09_26_drive_0002_sync 69 l\n", "expected '<date>/<date>_drive_<NNNN>_sync'"),
        ("2011_09_29/2011_09_26_drive_0002_sync 69 l\n", "expected '<date>/<date>_drive_<NNNN>_sync'"),
        (
            "2011_09_26/2011_09_26_drive_0002_sync 69 l\n" + GOOD4 + "\n",
            "line 2: a semidepth line in a monodepth2 split",
        ),
        (GOOD4.replace("image_03/data/0000000069", "image_03/data/0000000070") + "\n", "do not name one frame"),
        (GOOD4.replace("image_03/data", "image_02/data") + "\n", "is not a camera-3 image path"),
        (
            GOOD4.replace(
                "D/val/2011_09_26_drive_0002_sync/proj_depth/groundtruth/image_03",
                "D/train/2011_09_26_drive_0002_sync/proj_depth/groundtruth/image_03",
            )
            + "\n",
            "different subsets",
        ),
        (
            GOOD4.replace("proj_depth/groundtruth/image_02", "proj_depth/velodyne_raw/image_02") + "\n",
            "is not a camera-2 annotated map path",
        ),
    ],
)
def test_malformed_split_lines(text, fragment):
    with pytest.raises(KittiFormatError) as err:
        parse_split_text(text, "bad_split.txt")
    assert fragment in str(err.value) and "bad_split.txt" in str(err.value)


def test_missing_split_file(tmp_path):
    with pytest.raises(KittiFormatError, match="split file does not exist"):
        read_split(tmp_path / "none.txt")


def test_real_eigen_splits():
    eigen = read_split(_split("eigen/test_files.txt"))
    assert eigen.format == "monodepth2" and eigen.lines == 697 and len(eigen.frames) == 697 and eigen.duplicates == 0
    assert eigen.frames[0] == FrameRef("2011_09_26", "2011_09_26_drive_0002_sync", 69)
    benchmark = read_split(_split("eigen_benchmark/test_files.txt"))
    with_gt = read_split(_split("semidepth/eigen_test_files_withGT.txt"))
    assert with_gt.format == "semidepth" and with_gt.lines == 652 and len(with_gt.frames) == 652
    # The SemiDepth authors' annotated list is the Eigen benchmark subset of the Eigen test split.
    assert set(with_gt.frames) == set(benchmark.frames) < set(eigen.frames)
    assert sum(f.subset == "val" for f in with_gt.frames) == 161 and {f.subset for f in with_gt.frames} == {
        "train",
        "val",
    }
    assert len(set(eigen.frames) - set(with_gt.frames)) == 45


def test_real_eigen_zhou_split_names_each_stereo_frame_once():
    zhou = read_split(_split("eigen_zhou/train_files.txt"))
    assert zhou.lines == 39_810 and len(zhou.frames) == 21_880 and zhou.duplicates == 39_810 - 21_880
    assert len({f.drive for f in zhou.frames}) == 32


def test_drive_names():
    assert parse_drive_name("2011_09_26_drive_0001_sync") == ("2011_09_26", "2011_09_26_drive_0001_sync")
    assert parse_drive_name("2011_09_26/2011_09_26_drive_0001_sync/") == ("2011_09_26", "2011_09_26_drive_0001_sync")
    for bad in ("drive_0001", "2011_09_29/2011_09_26_drive_0001_sync", "2011_09_26_drive_1_sync"):
        with pytest.raises(ValueError, match="not a KITTI drive name"):
            parse_drive_name(bad)


def test_discover_frames(linked, tmp_path):
    raw, _, name = linked(3)
    linked(2, drive="9002")
    frames = discover_frames(raw)
    assert [(f.drive[-9:-5], f.frame) for f in frames] == [
        ("9001", 0),
        ("9001", 1),
        ("9001", 2),
        ("9002", 0),
        ("9002", 1),
    ]
    assert [f.frame for f in discover_frames(raw, (name,))] == [0, 1, 2]
    with pytest.raises(KittiFormatError, match="drive folder does not exist"):
        discover_frames(raw, ("2011_09_26_drive_0042_sync",))
    with pytest.raises(KittiFormatError, match="raw data root does not exist"):
        discover_frames(tmp_path / "nowhere")
    (tmp_path / "empty").mkdir()
    with pytest.raises(KittiFormatError, match="no drive folders"):
        discover_frames(tmp_path / "empty")
