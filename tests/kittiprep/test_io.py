import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from kitbase.errors import KittiFormatError
from kittiprep.io.images import encode_depth, read_depth_png, read_rgb, write_depth_png, write_rgb
from kittiprep.io.layout import ANNOTATED_MAP_RE, RAW_IMAGE_RE, DrivePaths
from kittiprep.io.oxts import FIELD_NAMES, OxtsPacket, format_oxts, parse_oxts_line, read_oxts
from kittiprep.io.timestamps import format_timestamp, parse_timestamp, read_timestamps
from kittiprep.io.velodyne import read_scan, write_scan


def test_scan_round_trip(tmp_path):
    scan = np.random.default_rng(0).normal(size=(1000, 4)).astype(np.float32)
    write_scan(tmp_path / "a.bin", scan)
    np.testing.assert_array_equal(read_scan(tmp_path / "a.bin"), scan)


@pytest.mark.parametrize("nbytes", [15, 17, 33])
def test_scan_odd_size(tmp_path, nbytes):
    (tmp_path / "a.bin").write_bytes(b"\0" * nbytes)
    with pytest.raises(KittiFormatError, match=r"a\.bin: size .* not a multiple of 16"):
        read_scan(tmp_path / "a.bin")


def test_scan_nan_and_empty(tmp_path):
    scan = np.zeros((3, 4), np.float32)
    scan[1, 2] = np.nan
    scan.tofile(tmp_path / "n.bin")
    with pytest.raises(KittiFormatError, match="1 points have NaN or inf"):
        read_scan(tmp_path / "n.bin")
    (tmp_path / "e.bin").write_bytes(b"")
    with pytest.raises(KittiFormatError, match="scan is empty"):
        read_scan(tmp_path / "e.bin")
    assert read_scan(tmp_path / "e.bin", allow_empty=True).shape == (0, 4)
    with pytest.raises(KittiFormatError, match="missing"):
        read_scan(tmp_path / "none.bin")


def test_real_scan(kitti_sample):
    scan = read_scan(kitti_sample / "raw/2011_09_26/2011_09_26_drive_0001_sync/velodyne_points/data/0000000005.bin")
    assert scan.shape == (121948, 4)
    assert 0.0 <= scan[:, 3].min() and scan[:, 3].max() <= 1.0


@given(st.floats(min_value=1.0e9, max_value=2.0e9))
def test_timestamp_round_trip(seconds):
    text = format_timestamp(seconds)
    assert len(text) == 29 and text[19] == "."
    assert parse_timestamp(text) == pytest.approx(seconds, abs=5e-7)


def test_timestamp_by_hand_and_errors(tmp_path):
    assert parse_timestamp("1970-01-01 00:00:01.500000000") == pytest.approx(1.5)
    path = tmp_path / "timestamps.txt"
    path.write_text("2011-09-26 13:02:25.964389445\nnot a time\n")
    with pytest.raises(KittiFormatError, match="line 2: not a KITTI timestamp"):
        read_timestamps(path)


def test_real_timestamps(kitti_sample):
    drive = kitti_sample / "raw/2011_09_26/2011_09_26_drive_0001_sync"
    mid = read_timestamps(drive / "velodyne_points/timestamps.txt")
    start = read_timestamps(drive / "velodyne_points/timestamps_start.txt")
    end = read_timestamps(drive / "velodyne_points/timestamps_end.txt")
    assert len(mid) == 108
    # The sweeps tile time and the trigger time is the middle of the sweep.
    np.testing.assert_allclose(end[:-1], start[1:], atol=1e-6)
    np.testing.assert_allclose(mid, 0.5 * (start + end), atol=2e-3)


@given(
    st.lists(st.floats(min_value=-1e3, max_value=1e3, allow_nan=False), min_size=25, max_size=25),
    st.lists(st.integers(min_value=0, max_value=20), min_size=5, max_size=5),
)
def test_oxts_round_trip(floats, ints):
    packet = OxtsPacket(*floats, *ints)
    assert parse_oxts_line(format_oxts(packet)) == packet


def test_real_oxts_and_errors(kitti_sample, tmp_path):
    packet = read_oxts(kitti_sample / "raw/2011_09_26/2011_09_26_drive_0001_sync/oxts/data/0000000005.txt")
    assert packet.lat == pytest.approx(49.014972699643) and packet.orimode == 6
    assert len(FIELD_NAMES) == 30
    with pytest.raises(KittiFormatError, match="expected 30 OXTS values, got 2"):
        parse_oxts_line("1 2", "x.txt")


@settings(max_examples=25)
@given(st.integers(min_value=1, max_value=20), st.integers(min_value=1, max_value=20))
def test_depth_png_round_trip(tmp_path_factory, h, w):
    depth = np.random.default_rng(h * 31 + w).uniform(0.01, 200, (h, w)).astype(np.float32)
    depth[0, 0] = 0.0
    path = tmp_path_factory.mktemp("d") / "d.png"
    write_depth_png(path, depth)
    back = read_depth_png(path, expected_size=(w, h))
    assert back[0, 0] == 0.0
    np.testing.assert_allclose(back, depth, atol=0.5 / 256 + 1e-6)


def test_depth_encoding_by_hand():
    np.testing.assert_array_equal(encode_depth(np.array([[0.0, 1.0, np.nan, 2.5]])), [[0, 256, 0, 640]])


def test_depth_png_wrong_type_or_size(tmp_path):
    write_rgb(tmp_path / "rgb.png", np.zeros((4, 5, 3), np.uint8))
    with pytest.raises(KittiFormatError, match="expected a single-channel uint16 PNG"):
        read_depth_png(tmp_path / "rgb.png")
    write_depth_png(tmp_path / "d.png", np.ones((4, 5)))
    with pytest.raises(KittiFormatError, match="expected size 6x4, got 5x4"):
        read_depth_png(tmp_path / "d.png", expected_size=(6, 4))
    assert read_rgb(tmp_path / "rgb.png").shape == (4, 5, 3)


def test_real_annotated_map(kitti_sample):
    path = (
        kitti_sample
        / "data_depth_annotated/train/2011_09_26_drive_0001_sync/proj_depth/groundtruth/image_02/0000000005.png"
    )
    depth = read_depth_png(path, expected_size=(1242, 375))
    assert 0.15 < np.count_nonzero(depth) / depth.size < 0.25
    assert depth.max() < 90


def test_drive_paths(tmp_path):
    with pytest.raises(KittiFormatError, match="drive folder does not exist"):
        DrivePaths.from_folder(tmp_path / "2011_09_26_drive_0001_sync")
    (tmp_path / "x").mkdir()
    with pytest.raises(KittiFormatError, match="not a drive folder"):
        DrivePaths.from_folder(tmp_path / "x")
    d = tmp_path / "2011_09_26_drive_0042_sync"
    (d / "velodyne_points" / "data").mkdir(parents=True)
    paths = DrivePaths.from_folder(d)
    assert (paths.date, paths.drive) == ("2011_09_26", "0042")
    assert paths.image(2, 7).name == "0000000007.png" and paths.image(2, 7).parent.parent.name == "image_02"
    names = [p.relative_to(d).as_posix() for p in paths.timestamp_files()]
    assert names == [
        "velodyne_points/timestamps.txt",
        "velodyne_points/timestamps_start.txt",
        "velodyne_points/timestamps_end.txt",
        "oxts/timestamps.txt",
        "image_02/timestamps.txt",
        "image_03/timestamps.txt",
    ]
    assert paths.oxts_dataformat.relative_to(d).as_posix() == "oxts/dataformat.txt"
    with pytest.raises(ValueError, match="which"):
        paths.scan_timestamps("middle")


def test_split_path_patterns():
    m = RAW_IMAGE_RE.search("kitti/2011_09_26/2011_09_26_drive_0002_sync/image_03/data/0000000069.jpg")
    assert (m["date2"], m["drive"], m["date"], m["cam"], m["frame"]) == (
        "2011_09_26",
        "2011_09_26_drive_0002_sync",
        "2011_09_26",
        "3",
        "0000000069",
    )
    assert RAW_IMAGE_RE.search("2011_09_26/2011_09_26_drive_0002_sync/image_01/data/0000000069.png") is None
    m = ANNOTATED_MAP_RE.search(
        "data_depth_annotated/val/2011_09_26_drive_0002_sync/proj_depth/groundtruth/image_02/0000000069.png"
    )
    assert (m["subset"], m["drive"], m["cam"], m["frame"]) == ("val", "2011_09_26_drive_0002_sync", "2", "0000000069")
    assert (
        ANNOTATED_MAP_RE.search("test/2011_09_26_drive_0002_sync/proj_depth/groundtruth/image_02/0000000069.png")
        is None
    )


def test_format_error_crosses_process_boundaries():
    import pickle

    from kitbase.errors import KittiFormatError

    err = pickle.loads(pickle.dumps(KittiFormatError("/data/x.bin", "size 33 bytes")))
    assert (
        isinstance(err, KittiFormatError) and str(err) == "/data/x.bin: size 33 bytes" and err.reason == "size 33 bytes"
    )
