"""The evaluation protocol's constants: their values, the crops, and one home for them."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from kitbase.protocol import EIGEN_CROP, GARG_CROP, MAX_DEPTH_M, MIN_DEPTH_M, check_depth_range, crop_mask

REPO = Path(__file__).resolve().parents[2]


def test_values_and_crops_on_the_kitti_size():
    assert (MIN_DEPTH_M, MAX_DEPTH_M) == (1e-3, 80.0)
    for crop, fractions, rows, cols in (
        ("garg", GARG_CROP, (153, 371), (44, 1197)),
        ("eigen", EIGEN_CROP, (124, 342), (44, 1197)),
    ):
        r, c = np.nonzero(crop_mask(375, 1242, crop))
        assert (r.min(), r.max() + 1) == rows == (int(fractions[0] * 375), int(fractions[1] * 375))
        assert (c.min(), c.max() + 1) == cols
    assert crop_mask(3, 4, "none").all()
    with pytest.raises(
        ValueError, match=r"crop: expected one of \('garg', 'eigen', 'none', 'garg_window'\), got 'middle'"
    ):
        crop_mask(3, 4, "middle")
    with pytest.raises(ValueError, match=r"expected a positive image size, got 0 x 4"):
        crop_mask(0, 4, "garg")


def test_depth_range_check():
    check_depth_range(1e-3, 80.0)
    check_depth_range(0.0, 80.0, allow_zero=True)
    with pytest.raises(ValueError, match=r"expected 0 < min < max, got 0.0 .. 80.0"):
        check_depth_range(0.0, 80.0)


def test_the_crop_fractions_live_only_in_kitbase_protocol():
    pattern = re.compile(r"0\.40810811|0\.99189189|0\.3324324|0\.91351351|0\.0359477")
    product = [p for d in ("kitbase", "kittiprep", "semidepth", "pipelines", "bench") for p in (REPO / d).rglob("*.py")]
    holders = sorted(str(p.relative_to(REPO)) for p in product if pattern.search(p.read_text()))
    assert holders == ["kitbase/protocol.py"]
