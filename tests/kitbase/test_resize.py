"""Pure resizing functions: the nearest-point rule for sparse maps, images, intrinsics."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from kitbase.resize import (
    dense_inverse_depth,
    resize_image,
    resize_sparse,
    resize_sparse_nearest,
    sample_sparse_nearest,
    scale_intrinsics,
    sparse_inverse_depth,
    target_pixels,
)
from kittiprep.io.images import read_depth_png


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
    np.testing.assert_array_equal(
        dense_inverse_depth(index, rho, 3, 5), np.where(depth > 0, 1 / np.maximum(depth, 1e-9), 0)
    )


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


def test_nearest_sampling_takes_the_source_pixel_under_each_target_centre():
    depth = np.zeros((4, 6), np.float32)
    depth[0, 0], depth[1, 1], depth[1, 4], depth[3, 2], depth[2, 5] = 5.0, 7.0, 9.0, 11.0, np.nan
    # 4 x 6 -> 2 x 3: target (i, j) <- source (floor((i + 0.5) * 2), floor((j + 0.5) * 2)) = (2i + 1, 2j + 1)
    out = sample_sparse_nearest(depth, 2, 3)
    np.testing.assert_array_equal(out, [[7.0, 0.0, 0.0], [0.0, 0.0, 0.0]])  # (1, 1) kept; (0, 0), (3, 2) dropped
    # 4 x 6 -> 3 x 4: rows floor((2i + 1) * 4 / 6) = 0, 2, 3; cols floor((2j + 1) * 6 / 8) = 0, 2, 3, 5
    out = sample_sparse_nearest(depth, 3, 4)
    expected = np.zeros((3, 4), np.float32)
    expected[0, 0], expected[2, 1] = 5.0, 11.0  # (2, 5) is NaN: empty
    np.testing.assert_array_equal(out, expected)
    assert out.dtype == np.float32
    np.testing.assert_array_equal(resize_sparse(depth, 3, 4, "nearest"), out)
    np.testing.assert_array_equal(resize_sparse(depth, 3, 4, "zbuffer"), resize_sparse_nearest(depth, 3, 4))
    with pytest.raises(ValueError, match="zbuffer"):
        resize_sparse(depth, 3, 4, "bilinear")


def test_nearest_sampling_at_the_same_size_is_the_identity():
    rng = np.random.default_rng(2)
    depth = np.where(rng.random((30, 50)) < 0.2, rng.uniform(1, 80, (30, 50)), 0).astype(np.float32)
    np.testing.assert_array_equal(sample_sparse_nearest(depth, 30, 50), depth)


def test_target_density_of_the_two_rules_on_the_real_annotated_map(kitti_sample):
    """KITTI's annotated map carries ~20% targets at full size; the
    z-buffer rule more than doubles that at 128 x 256, nearest sampling keeps it."""
    depth = read_depth_png(
        kitti_sample / "data_depth_annotated/train/2011_09_26_drive_0001_sync/proj_depth/"
        "groundtruth/image_02/0000000005.png"
    )
    source = np.mean(depth > 0)
    assert 0.18 < source < 0.22
    zbuffer = np.mean(resize_sparse(depth, 128, 256, "zbuffer") > 0)
    nearest = np.mean(resize_sparse(depth, 128, 256, "nearest") > 0)
    assert abs(nearest - source) < 0.01 and zbuffer > 2 * source
    assert zbuffer == pytest.approx(0.448, abs=0.005) and nearest == pytest.approx(0.195, abs=0.005)
