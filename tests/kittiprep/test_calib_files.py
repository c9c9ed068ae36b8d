import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from kitbase.errors import KittiFormatError
from kittiprep.io.calib_files import format_calib_text, parse_calib_text, read_calib_file, require

keys = st.from_regex(r"[A-Za-z][A-Za-z0-9_]{0,10}", fullmatch=True).filter(lambda k: k != "calib_time")
values = st.lists(
    st.floats(allow_nan=False, allow_infinity=False, width=32, min_value=-1e6, max_value=1e6), min_size=1, max_size=12
)


@given(st.dictionaries(keys, values, min_size=1, max_size=6))
def test_format_parse_round_trip(entries):
    parsed = parse_calib_text(format_calib_text(entries.items()))
    assert set(parsed) == set(entries)
    for key, vals in entries.items():
        # %e keeps 7 significant digits, as KITTI's files do.
        np.testing.assert_allclose(parsed[key], vals, rtol=1e-6, atol=1e-300)


def test_parses_kitti_syntax_by_hand():
    text = "calib_time: 09-Jan-2012 13:57:47\nS_02: 1.392000e+03 5.120000e+02\n\nR: 1 0 0 0 1 0 0 0 1\n"
    parsed = parse_calib_text(text)
    assert parsed["calib_time"] == "09-Jan-2012 13:57:47"
    np.testing.assert_array_equal(parsed["S_02"], [1392.0, 512.0])
    assert parsed["R"].shape == (9,)


@pytest.mark.parametrize(
    "text, fragment",
    [
        ("P_rect_02: 1 2 x 4\n", "'P_rect_02': values are not numbers"),
        ("P_rect_02 1 2 3\n", "expected 'key: values'"),
        ("R: 1 2\nR: 3 4\n", "appears twice"),
        ("T: nan 0 0\n", "non-finite"),
        (": 1 2\n", "expected 'key: values'"),
    ],
)
def test_malformed_lines_are_rejected_with_file_and_key(tmp_path, text, fragment):
    path = tmp_path / "calib_cam_to_cam.txt"
    path.write_text(text)
    with pytest.raises(KittiFormatError) as err:
        read_calib_file(path)
    assert str(path) in str(err.value) and fragment in str(err.value)


def test_require_names_missing_key_and_wrong_size():
    calib = {"R": np.zeros(9)}
    with pytest.raises(KittiFormatError, match=r"f\.txt: required key 'T' is missing"):
        require(calib, "T", 3, "f.txt")
    with pytest.raises(KittiFormatError, match=r"key 'R': expected 12 values, got 9 values"):
        require(calib, "R", 12, "f.txt")


def test_missing_file(tmp_path):
    with pytest.raises(KittiFormatError, match="calibration file is missing"):
        read_calib_file(tmp_path / "nope.txt")


def test_a_non_utf8_line_names_the_file(tmp_path):
    path = tmp_path / "calib_cam_to_cam.txt"
    path.write_bytes(b"calib_time: 09-Jan-2012\nS_02: 1.0 \xff 2.0\n")
    with pytest.raises(KittiFormatError, match=r"calib_cam_to_cam.txt: line 2: not UTF-8 text \(byte 0xff"):
        read_calib_file(path)
