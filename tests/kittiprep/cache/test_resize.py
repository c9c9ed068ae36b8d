"""Pure resizing functions: the nearest-point rule for sparse maps, images, intrinsics."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from kittiprep.cache.resize import (dense_inverse_depth, resize_image, resize_sparse_nearest, scale_intrinsics,
                                    sparse_inverse_depth, target_pixels)


def test_pixel_mapping_rule_at_the_edges():
    rows = np.array([0, 1, 2, 373, 374])
    cols = np.array([0, 1, 2, 1240, 1241])
    flat = target_pixels(rows, cols, (375, 1242), (256, 512))
    r, c = np.divmod(flat, 512)
    # floor((r + 0.5) * 256 / 375) and floor((c + 0.5) * 512 / 1242)
    assert r.tolist() == [0, 1, 1, 254, 255]
    assert c.tolist() == [0, 0, 1, 511, 511]


def test_nearest_point_wins_and_nothing_is_interpolated():
    depth = np.zeros((4, 4), np.float32)
    depth[0, 0], depth[0, 1], depth[1, 1] = 20.0, 7.0, 30.0  # all land on target (0, 0)
    depth[3, 3] = 12.5  # alone on target (1, 1)
    out = resize_sparse_nearest(depth, 2, 2)
    np.testing.assert_array_equal(out, [[7.0, 0.0], [0.0, 12.5]])


def test_invalid_values_are_empty():
    depth = np.array([[np.nan, -1.0], [np.inf, 0.0]], np.float32)
    assert not resize_sparse_nearest(depth, 1, 1).any()


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**31 - 1), st.integers(1, 40), st.integers(1, 60), st.integers(1, 40), st.integers(1, 60))
def test_each_target_is_the_minimum_of_the_sources_that_land_on_it(seed, h0, w0, h, w):
    rng = np.random.default_rng(seed)
    depth = np.where(rng.random((h0, w0)) < 0.3, rng.uniform(0.5, 90.0, (h0, w0)), 0.0).astype(np.float32)
    out = resize_sparse_nearest(depth, h, w)
    expected = np.zeros((h, w), np.float32)
    for r, c in zip(*np.nonzero(depth)):
        tr, tc = int(np.floor((r + 0.5) * h / h0)), int(np.floor((c + 0.5) * w / w0))
        if expected[tr, tc] == 0 or depth[r, c] < expected[tr, tc]:
            expected[tr, tc] = depth[r, c]
    np.testing.assert_array_equal(out, expected)
    assert set(np.unique(out[out > 0])) <= set(np.unique(depth[depth > 0]))


def test_same_size_is_the_identity():
    rng = np.random.default_rng(1)
    depth = np.where(rng.random((30, 50)) < 0.2, rng.uniform(1, 80, (30, 50)), 0).astype(np.float32)
    np.testing.assert_array_equal(resize_sparse_nearest(depth, 30, 50), depth)


def test_sparse_inverse_depth_round_trip():
    depth = np.zeros((3, 5), np.float32)
    depth[0, 4], depth[2, 0] = 4.0, 0.5
    index, rho = sparse_inverse_depth(depth)
    assert index.dtype == np.uint32 and rho.dtype == np.float32
    assert index.tolist() == [4, 10] and rho.tolist() == [0.25, 2.0]
    np.testing.assert_array_equal(dense_inverse_depth(index, rho, 3, 5), np.where(depth > 0, 1 / np.maximum(depth, 1e-9), 0))


def test_resize_image_is_channels_first_and_area_averaged():
    rgb = np.zeros((4, 6, 3), np.uint8)
    rgb[:, :3] = (200, 100, 50)
    out = resize_image(rgb, 2, 2)
    assert out.shape == (3, 2, 2) and out.dtype == np.uint8 and out.flags.c_contiguous
    assert out[:, 0, 0].tolist() == [200, 100, 50] and out[:, 0, 1].tolist() == [0, 0, 0]
    with pytest.raises(ValueError, match="expected"):
        resize_image(rgb[..., 0], 2, 2)


def test_scaled_intrinsics_agree_with_the_pixel_mapping():
    K = np.array([[721.5377, 0, 609.5593], [0, 721.5377, 172.854], [0, 0, 1]])
    K2 = scale_intrinsics(K, (1242, 375), (512, 256))
    point = np.array([3.0, -1.0, 20.0])
    u0, v0 = (K @ point)[:2] / point[2]
    u1, v1 = (K2 @ point)[:2] / point[2]
    assert u1 == pytest.approx((u0 + 0.5) * 512 / 1242 - 0.5)
    assert v1 == pytest.approx((v0 + 0.5) * 256 / 375 - 0.5)
    assert K2[0, 0] == pytest.approx(721.5377 * 512 / 1242) and K2[1, 1] == pytest.approx(721.5377 * 256 / 375)
    # Consistency of the two rules: the target pixel a source pixel goes to contains its
    # centre's scaled coordinate, for every column and row of a KITTI image.
    cols = np.arange(1242)
    target_cols = target_pixels(np.zeros_like(cols), cols, (375, 1242), (256, 512))
    scaled = (cols + 0.5) * 512 / 1242 - 0.5
    assert np.all((target_cols - 0.5 <= scaled) & (scaled < target_cols + 0.5))
    rows = np.arange(375)
    target_rows = target_pixels(rows, np.zeros_like(rows), (375, 1242), (256, 512)) // 512
    scaled = (rows + 0.5) * 256 / 375 - 0.5
    assert np.all((target_rows - 0.5 <= scaled) & (scaled < target_rows + 0.5))
