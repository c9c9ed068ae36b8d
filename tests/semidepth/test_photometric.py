"""SSIM, soft census and the blended reconstruction error, against hand-computed values."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from semidepth.losses.photometric import (
    SSIM_C1,
    SSIM_C2,
    census_distance,
    census_transform,
    reconstruction_error,
    ssim,
    to_grey,
)
from semidepth.losses.total import LossWeights


def _img(values, dtype=torch.float64) -> torch.Tensor:
    return torch.tensor(values, dtype=dtype).view(1, 1, *np.shape(values))


def test_ssim_identical_is_one_and_census_zero():
    torch.manual_seed(0)
    x = torch.rand(2, 3, 8, 10)
    for padding in ("reflect", "valid"):
        assert torch.allclose(ssim(x, x, padding), torch.ones(()), atol=1e-5)
        assert torch.count_nonzero(census_distance(x, x, padding)) == 0
    assert ssim(x, x, "valid").shape == (2, 3, 6, 8)
    assert ssim(x, x).shape == (2, 3, 8, 10)
    assert census_distance(x, x).shape == (2, 1, 8, 10)


def test_ssim_constant_patches_by_hand():
    # Flat windows: all variances are 0 and SSIM = (2 mx my + C1) / (mx^2 + my^2 + C1).
    x = torch.full((1, 1, 3, 3), 0.5, dtype=torch.float64)
    y = torch.full((1, 1, 3, 3), 0.25, dtype=torch.float64)
    # (2 * 0.5 * 0.25 + 1e-4) / (0.25 + 0.0625 + 1e-4) = 0.2501 / 0.3126 = 0.800064...
    assert ssim(x, y, "valid").item() == pytest.approx(0.2501 / 0.3126, rel=1e-12)


def test_ssim_textured_3x3_by_hand():
    a = np.array([[0.1, 0.9, 0.3], [0.5, 0.2, 0.8], [0.7, 0.4, 0.6]])
    b = np.array([[0.2, 0.8, 0.1], [0.4, 0.3, 0.9], [0.6, 0.5, 0.4]])
    mx, my = a.mean(), b.mean()
    vx, vy = ((a - mx) ** 2).mean(), ((b - my) ** 2).mean()  # population (co)variances
    cxy = ((a - mx) * (b - my)).mean()
    expected = (2 * mx * my + SSIM_C1) * (2 * cxy + SSIM_C2) / ((mx**2 + my**2 + SSIM_C1) * (vx + vy + SSIM_C2))
    got = ssim(_img(a), _img(b), "valid")
    assert got.shape == (1, 1, 1, 1)
    assert got.item() == pytest.approx(expected, rel=1e-10)
    assert 0.5 < expected < 1.0


def test_ssim_reflect_matches_valid_inside():
    torch.manual_seed(1)
    x, y = torch.rand(1, 2, 6, 7), torch.rand(1, 2, 6, 7)
    assert torch.allclose(ssim(x, y, "reflect")[..., 1:-1, 1:-1], ssim(x, y, "valid"), atol=1e-6)
    # Border pixel (0, 0) uses the mirrored window rows/cols [1, 0, 1].
    idx = torch.tensor([1, 0, 1])
    xm, ym = x[..., idx, :][..., idx], y[..., idx, :][..., idx]
    assert torch.allclose(ssim(x, y, "reflect")[..., 0, 0], ssim(xm, ym, "valid")[..., 0, 0], atol=1e-6)


def test_census_one_grey_level_centre_by_hand():
    # All 8 neighbours differ by -1 grey level from the centre in b, by 0 in a:
    # t = -1/sqrt(1.81), D^2 = 1/1.81, D^2/(0.1+D^2) = 1/1.181 for each neighbour; mean = 1/1.181.
    a = torch.zeros(1, 1, 3, 3, dtype=torch.float64)
    b = a.clone()
    b[0, 0, 1, 1] = 1.0 / 255.0
    assert census_distance(a, b, "valid").item() == pytest.approx(1 / 1.181, rel=1e-9)
    t = census_transform(b, "valid")
    assert t.shape == (1, 8, 1, 1)
    assert torch.allclose(t, torch.full_like(t, -1 / math.sqrt(1.81)))


def test_census_one_neighbour_by_hand():
    a = torch.zeros(1, 1, 3, 3, dtype=torch.float64)
    b = a.clone()
    b[0, 0, 0, 0] = 3.0 / 255.0  # top-left neighbour 3 grey levels up
    t = census_transform(b, "valid").flatten()
    assert t[0].item() == pytest.approx(3 / math.sqrt(9.81), rel=1e-9)
    assert torch.count_nonzero(t[1:]) == 0
    assert census_distance(a, b, "valid").item() == pytest.approx((9 / 9.81) / (0.1 + 9 / 9.81) / 8, rel=1e-9)


def test_census_ignores_brightness_offset_and_uses_luma():
    torch.manual_seed(2)
    x = torch.rand(1, 3, 6, 6, dtype=torch.float64)
    assert census_distance(x, x + 0.1).abs().max().item() < 1e-12  # ternary signature: offsets cancel
    grey = to_grey(x)
    expected = 0.299 * x[:, 0] + 0.587 * x[:, 1] + 0.114 * x[:, 2]
    assert torch.allclose(grey[:, 0], expected)
    assert to_grey(x[:, :2]).shape == (1, 1, 6, 6)


def test_gradcheck_ssim_and_census():
    torch.manual_seed(3)
    x = torch.rand(1, 2, 4, 5, dtype=torch.float64, requires_grad=True)
    y = torch.rand(1, 2, 4, 5, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda a, b: ssim(a, b), (x, y))
    assert torch.autograd.gradcheck(lambda a, b: ssim(a, b, "valid"), (x, y))
    assert torch.autograd.gradcheck(lambda a, b: census_distance(a, b, intensity_scale=5.0), (x, y))
    assert torch.autograd.gradcheck(lambda a, b: census_distance(a, b, "valid"), (x, y))


def test_reconstruction_error_blend_by_hand():
    torch.manual_seed(4)
    x = torch.rand(2, 3, 5, 6, dtype=torch.float64)
    y = torch.rand(2, 3, 5, 6, dtype=torch.float64)
    paper = LossWeights().photometric()
    assert paper == {"ssim_weight": 0.85, "l1_weight": 0.15, "census_weight": 0.08}
    err = reconstruction_error(x, y, **paper)
    assert err.shape == (2, 1, 5, 6)
    dssim = ((1 - ssim(x, y)) / 2).clamp(0, 1).mean(1, keepdim=True)
    l1 = (x - y).abs().mean(1, keepdim=True)
    expected = 0.85 * dssim + 0.15 * l1 + 0.08 * census_distance(x, y)
    assert torch.allclose(err, expected)
    assert torch.allclose(reconstruction_error(x, y, 0.0, 1.0, 0.0), l1)
    assert torch.count_nonzero(reconstruction_error(x, x, **paper)) == 0
    # A constant offset of 0.1: L1 = 0.1 and census = 0; SSIM drops only a little.
    offset = reconstruction_error(x, x + 0.1, **(paper | {"ssim_weight": 0.0}))
    assert torch.allclose(offset, torch.full_like(offset, 0.015))


def test_photometric_errors():
    x = torch.rand(1, 3, 4, 4)
    with pytest.raises(ValueError, match=r"same shape"):
        ssim(x, torch.rand(1, 3, 4, 5))
    with pytest.raises(ValueError, match=r"H, W >= 3"):
        census_distance(x[..., :2, :], x[..., :2, :])
    with pytest.raises(ValueError, match=r"padding: expected 'reflect' or 'valid'"):
        ssim(x, x, "zeros")
    with pytest.raises(TypeError, match=r"y: expected a torch.Tensor"):
        ssim(x, x.numpy())
