"""The image-blind baseline on hand-made maps."""

import numpy as np
import pytest

from semidepth.evaluation.image_blind import baseline_at, image_blind_depth, spaced


def test_pixel_median_then_row_median_then_nearest_covered_row():
    a = np.zeros((4, 3), np.float32)
    b = np.zeros((4, 3), np.float32)
    c = np.zeros((4, 3), np.float32)
    a[2, 0], b[2, 0], c[2, 0] = 10.0, 12.0, 30.0  # pixel (2, 0): median of three = 12
    a[2, 1] = 4.0  # pixel (2, 1): one frame only
    a[3, 2], b[3, 2] = 2.0, 6.0  # pixel (3, 2): median of two = 4
    out = image_blind_depth([a, b, c])
    assert out[2, 0] == 12.0 and out[2, 1] == 4.0 and out[3, 2] == 4.0
    assert out[2, 2] == 11.0  # row 2 has points 10, 12, 30, 4: median 11
    assert out[3, 0] == out[3, 1] == 4.0  # row 3: 2, 6
    assert np.all(out[:2] == 11.0)  # rows 0-1, above every point: the median of row 2, the nearest covered
    assert out.dtype == np.float32


def test_bad_input():
    with pytest.raises(ValueError, match="at least one training map"):
        image_blind_depth([])
    with pytest.raises(ValueError, match=r"one size, got \[\(2, 2\), \(3, 2\)\]"):
        image_blind_depth([np.ones((2, 2)), np.ones((3, 2))])
    with pytest.raises(ValueError, match="hold no LiDAR point"):
        image_blind_depth([np.zeros((2, 2))])


def test_spaced_and_resized():
    assert spaced(list(range(10)), 4) == [0, 3, 6, 9]
    assert spaced([1, 2], 5) == [1, 2]
    base = np.arange(6, dtype=np.float32).reshape(2, 3)
    assert baseline_at(base, 2, 3) is base
    assert baseline_at(base, 4, 6).shape == (4, 6) and baseline_at(base, 4, 6)[3, 5] == 5.0


def test_from_files_of_two_sizes(tmp_path):
    from kittiprep.io.images import write_depth_png
    from semidepth.evaluation.image_blind import baseline_from_files

    a, b = np.zeros((4, 6), np.float32), np.zeros((2, 3), np.float32)
    a[3, 0], b[1, 0] = 8.0, 10.0  # z-buffer: b's pixel (1, 0) lands once, on a's (3, 1): rows (2*1+1)*4//4, cols 1*6//6
    write_depth_png(tmp_path / "a.png", a)
    write_depth_png(tmp_path / "b.png", b)
    base, used = baseline_from_files([tmp_path / "a.png", tmp_path / "b.png"])
    assert used == 2 and base.shape == (4, 6)
    assert base[3, 0] == 8.0 and base[3, 1] == 10.0
    assert base[2, 1] == 9.0  # row 2 has no point: the median of the nearest covered row, 3
    small, _ = baseline_from_files([tmp_path / "a.png", tmp_path / "b.png"], size=(2, 3))
    assert small.shape == (2, 3) and small[1, 0] == 9.0  # a's (3, 0) lands on (1, 0) beside b's point
    with pytest.raises(ValueError, match="no projected map"):
        baseline_from_files([])
