"""Horizontal stereo warping: direction, exact shifts, linear interpolation, borders, gradients."""

from __future__ import annotations

import pytest
import torch

from semidepth.losses.warp import (
    as_batch_scale,
    reconstruct_left_from_right,
    reconstruct_right_from_left,
    warp_horizontal,
)


def _const_disp(value: float, like: torch.Tensor) -> torch.Tensor:
    return torch.full((like.shape[0], 1, *like.shape[-2:]), value, dtype=like.dtype)


def test_integer_shift_left_from_right_is_exact_with_border_replication():
    torch.manual_seed(0)
    right = torch.rand(2, 3, 5, 12, dtype=torch.float64)
    out = reconstruct_left_from_right(right, _const_disp(3.0, right))
    # A left pixel at x is seen at x - 3 in the right image.
    assert torch.allclose(out[..., 3:], right[..., :-3], atol=1e-12)
    # Left of column 0 the border column is replicated.
    assert torch.allclose(out[..., :3], right[..., :1].expand(-1, -1, -1, 3), atol=1e-12)


def test_integer_shift_right_from_left_is_exact():
    torch.manual_seed(1)
    left = torch.rand(1, 2, 4, 10, dtype=torch.float64)
    out = reconstruct_right_from_left(left, _const_disp(2.0, left))
    assert torch.allclose(out[..., :-2], left[..., 2:], atol=1e-12)
    assert torch.allclose(out[..., -2:], left[..., -1:].expand(-1, -1, -1, 2), atol=1e-12)


def test_stereo_pair_round_trip():
    # right(x) = left(x + d): a constant-disparity scene; each view rebuilds the other away from borders.
    torch.manual_seed(2)
    scene = torch.rand(1, 3, 6, 20)
    d = 4
    left, right = scene[..., :16], scene[..., d : d + 16]
    rec_left = reconstruct_left_from_right(right, _const_disp(float(d), left))
    rec_right = reconstruct_right_from_left(left, _const_disp(float(d), right))
    assert torch.allclose(rec_left[..., d:], left[..., d:], atol=1e-6)
    assert torch.allclose(rec_right[..., :-d], right[..., :-d], atol=1e-6)


def test_subpixel_shift_of_a_ramp_is_linear_interpolation():
    w = 9
    ramp = (0.5 + 2.0 * torch.arange(w, dtype=torch.float64)).view(1, 1, 1, w).expand(1, 1, 3, w)
    out = reconstruct_left_from_right(ramp, _const_disp(0.25, ramp))
    xs = torch.arange(w, dtype=torch.float64)
    expected = 0.5 + 2.0 * (xs - 0.25)
    expected[0] = 0.5  # x - 0.25 < 0 is clamped to column 0 (border)
    assert torch.allclose(out[0, 0], expected.expand(3, w), atol=1e-12)
    out = reconstruct_right_from_left(ramp, _const_disp(0.7, ramp))
    expected = 0.5 + 2.0 * (xs + 0.7)
    expected[-1] = 0.5 + 2.0 * (w - 1)
    assert torch.allclose(out[0, 0], expected.expand(3, w), atol=1e-12)


def test_per_pixel_disparity_and_rows_not_mixed():
    img = torch.arange(4 * 6, dtype=torch.float64).view(1, 1, 4, 6)
    disp = torch.zeros(1, 1, 4, 6, dtype=torch.float64)
    disp[0, 0, 2, 4] = 1.5  # one pixel samples x = 2.5 of its own row
    out = reconstruct_left_from_right(img, disp)
    expected = img.clone()
    expected[0, 0, 2, 4] = 0.5 * (img[0, 0, 2, 2] + img[0, 0, 2, 3])
    assert torch.allclose(out, expected, atol=1e-12)


def test_zero_disparity_is_identity():
    torch.manual_seed(3)
    img = torch.rand(2, 3, 7, 11)
    for direction in ("left_from_right", "right_from_left"):
        out = warp_horizontal(img, torch.zeros(2, 1, 7, 11), direction)
        assert torch.allclose(out, img, atol=1e-6)


def test_single_row_image():
    img = torch.arange(5, dtype=torch.float64).view(1, 1, 1, 5)
    out = reconstruct_left_from_right(img, _const_disp(1.0, img))
    assert out.flatten().tolist() == pytest.approx([0.0, 0.0, 1.0, 2.0, 3.0])


def test_gradcheck():
    torch.manual_seed(4)
    img = torch.rand(1, 2, 3, 6, dtype=torch.float64, requires_grad=True)
    # Fractional parts in [0.3, 0.7]: away from the kinks of bilinear interpolation and of the border clamp.
    disp = (1.3 + 0.4 * torch.rand(1, 1, 3, 6, dtype=torch.float64)).requires_grad_()
    assert torch.autograd.gradcheck(lambda i, d: warp_horizontal(i, d, "left_from_right"), (img, disp))
    assert torch.autograd.gradcheck(lambda i, d: warp_horizontal(i, d, "right_from_left"), (img, disp))


def test_errors_name_what_was_expected():
    img = torch.rand(1, 3, 4, 8)
    with pytest.raises(ValueError, match=r"disparity: expected 1 channel"):
        warp_horizontal(img, torch.zeros(1, 2, 4, 8), "left_from_right")
    with pytest.raises(ValueError, match=r"share batch size and H x W"):
        warp_horizontal(img, torch.zeros(1, 1, 4, 7), "left_from_right")
    with pytest.raises(ValueError, match=r"direction: expected one of"):
        warp_horizontal(img, torch.zeros(1, 1, 4, 8), "up")
    with pytest.raises(ValueError, match=r"\(B, C, H, W\)"):
        warp_horizontal(img[0], torch.zeros(1, 4, 8), "left_from_right")
    with pytest.raises(TypeError, match=r"floating-point"):
        warp_horizontal(img.to(torch.uint8), torch.zeros(1, 1, 4, 8), "left_from_right")
    with pytest.raises(ValueError, match=r"W >= 2"):
        warp_horizontal(img[..., :1], torch.zeros(1, 1, 4, 1), "left_from_right")


def test_as_batch_scale_shapes():
    like = torch.zeros(3, 1, 2, 2)
    assert as_batch_scale("bf", 2.0, 3, like).shape == (3, 1, 1, 1)
    assert as_batch_scale("bf", torch.tensor([1.0, 2.0, 3.0]), 3, like).flatten().tolist() == [1.0, 2.0, 3.0]
    assert as_batch_scale("bf", torch.ones(3, 1, 1, 1), 3, like).shape == (3, 1, 1, 1)
    with pytest.raises(ValueError, match=r"bf: expected a number or shape \(3,\)"):
        as_batch_scale("bf", torch.ones(2), 3, like)
