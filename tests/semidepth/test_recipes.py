"""The recipes' ingredients, each released-code formula against values computed by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from kitbase.resize import TARGET_RESIZES
from semidepth.losses import (
    PAPER,
    RECIPES,
    RELEASED,
    LidarTargets,
    LossFormulas,
    LossWeights,
    census_distance,
    census_unflow,
    downsample_target,
    reconstruction_error,
    released_smoothness,
    sobel_x,
    total_loss,
)
from semidepth.losses.recipes import TARGET_RESIZE, Recipe


def test_the_two_recipes_and_the_one_home_of_their_defaults():
    assert RECIPES == {"paper": PAPER, "released": RELEASED}
    assert PAPER.ingredients() == {
        "lidar_weight": 150.0,
        "census": "mean",
        "smoothness": "paper",
        "supervision": "upsample-prediction",
        "target_resize": "zbuffer",
    }
    assert RELEASED.ingredients() == {
        "lidar_weight": 15.0,
        "census": "unflow",
        "smoothness": "released",
        "supervision": "downsample-target",
        "target_resize": "nearest",
    }
    assert LossWeights().supervised == PAPER.lidar_weight
    assert TARGET_RESIZE == TARGET_RESIZES
    with pytest.raises(ValueError, match="census"):
        LossFormulas("sum", "paper", "upsample-prediction")
    with pytest.raises(ValueError, match="target_resize"):
        Recipe("x", 1.0, PAPER.formulas, "bilinear")
    with pytest.raises(ValueError, match="lidar_weight"):
        Recipe("x", -1.0, PAPER.formulas, "zbuffer")


# --- census: UnFlow's ternary loss --------------------------------------------------------


def _unflow_by_loops(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """UnFlow's ternary loss per pixel, written out pixel by pixel (grey (H, W) images in 0..255)."""
    h, w = x.shape
    out = np.zeros((h, w))
    for r in range(1, h - 1):
        for c in range(1, w - 1):
            total = 0.0
            for dr in (-1, 0, 1):
                for dc in (-1, 0, 1):
                    tx = x[r + dr, c + dc] - x[r, c]
                    ty = y[r + dr, c + dc] - y[r, c]
                    d = tx / math.sqrt(0.81 + tx * tx) - ty / math.sqrt(0.81 + ty * ty)
                    total += d * d / (0.1 + d * d)
            out[r, c] = (total * total + 0.001**2) ** 0.45
    return out


def test_census_unflow_by_hand_on_a_3x3_image():
    # x all 0; y's centre 1 grey level above 0: every neighbour gives D = 1 / sqrt(1.81).
    x = torch.zeros(1, 3, 3, 3, dtype=torch.float64)
    y = x.clone()
    y[..., 1, 1] = 1.0 / 255.0
    d2 = 1 / 1.81
    hamming = 8 * d2 / (0.1 + d2)  # 6.77392...
    expected = (hamming**2 + 1e-6) ** 0.45  # 5.594...
    out = census_unflow(x, y)
    assert out.shape == (1, 1, 3, 3)
    assert out[0, 0, 1, 1].item() == pytest.approx(expected, rel=1e-9) and expected == pytest.approx(5.5944, abs=1e-3)
    assert out.sum().item() == pytest.approx(expected)  # the 1-pixel border is 0
    # The mean normalisation of the same pixel: the Hamming sum over 8.
    assert census_distance(x, y)[0, 0, 1, 1].item() == pytest.approx(hamming / 8, rel=1e-9)


def test_census_unflow_equals_the_formula_written_pixel_by_pixel():
    rng = np.random.default_rng(0)
    grey_x, grey_y = rng.uniform(0, 1, (2, 5, 6))
    x = torch.from_numpy(np.repeat(grey_x[None, None], 3, axis=1))  # equal channels: grey = the value
    y = torch.from_numpy(np.repeat(grey_y[None, None], 3, axis=1))
    expected = _unflow_by_loops(grey_x * 255, grey_y * 255)
    np.testing.assert_allclose(census_unflow(x, y)[0, 0].numpy(), expected, rtol=1e-9, atol=1e-12)


def test_census_unflow_gradcheck_and_the_photometric_switch():
    torch.manual_seed(0)
    x = torch.rand(1, 3, 4, 5, dtype=torch.float64)
    y = torch.rand(1, 3, 4, 5, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda t: census_unflow(x, t), (y,))
    mean = reconstruction_error(x, y.detach(), 0.0, 0.0, 1.0, census="mean")
    unflow = reconstruction_error(x, y.detach(), 0.0, 0.0, 1.0, census="unflow")
    torch.testing.assert_close(mean, census_distance(x, y.detach()))
    torch.testing.assert_close(unflow, census_unflow(x, y.detach()))
    assert reconstruction_error(x, y.detach(), 0.0, 0.0, 1.0).equal(mean)  # default: the paper recipe's
    with pytest.raises(ValueError, match="census"):
        reconstruction_error(x, y.detach(), 0.0, 0.0, 1.0, census="ternary")


# --- smoothness: Sobel, x only, / 2^s ------------------------------------------------------


def test_sobel_x_by_hand_with_zero_padding():
    ramp = torch.tensor([[0.0, 1.0, 2.0]] * 3, dtype=torch.float64).view(1, 1, 3, 3)
    # Interior: (2 - 0) + 2 (2 - 0) + (2 - 0) = 8; the borders see zeros outside the image.
    expected = torch.tensor([[3.0, 6.0, -3.0], [4.0, 8.0, -4.0], [3.0, 6.0, -3.0]], dtype=torch.float64)
    torch.testing.assert_close(sobel_x(ramp)[0, 0], expected)
    # Colour: the Sobel of the channel sum.
    image = torch.stack([ramp[0, 0], 2 * ramp[0, 0], torch.zeros(3, 3, dtype=torch.float64)])[None]
    torch.testing.assert_close(sobel_x(image)[0, 0], 3 * expected)


def test_released_smoothness_by_hand():
    rho = torch.tensor([[0.0, 1.0, 2.0]] * 3, dtype=torch.float64).view(1, 1, 3, 3)
    flat = torch.full((1, 3, 3, 3), 0.5, dtype=torch.float64)
    # |S_x rho| = [[3, 6, 3], [4, 8, 4], [3, 6, 3]]; the constant image's Sobel (channel sum 1.5)
    # is 0 inside and 3 * 1.5 = 4.5 / 4 * 1.5 = 6 in the border columns, from the zero padding.
    expected = (20 + 12 * math.exp(-4.5) + 8 * math.exp(-6.0)) / 9
    assert released_smoothness(rho, flat, 0).item() == pytest.approx(expected, rel=1e-12)
    assert released_smoothness(rho, flat, 2).item() == pytest.approx(expected / 4, rel=1e-12)


def test_released_smoothness_has_no_y_term_the_slip():
    # A vertical ramp, which the paper's y term penalises everywhere: the released code only
    # sees the x Sobel, non-zero only in the border columns (zero padding):
    # column 0: rows (0 + 2*0 + 1, 0 + 2*1 + 2, 1 + 2*2 + 0) = (1, 4, 5), column 2 the negatives.
    rho = torch.tensor([[0.0] * 3, [1.0] * 3, [2.0] * 3], dtype=torch.float64).view(1, 1, 3, 3)
    black = torch.zeros(1, 3, 3, 3, dtype=torch.float64)
    assert released_smoothness(rho, black, 0).item() == pytest.approx(2 * (1 + 4 + 5) / 9, rel=1e-12)
    # Transposing the input changes the value: there is no y counterpart.
    assert released_smoothness(rho.transpose(-1, -2), black, 0).item() == pytest.approx(40 / 9, rel=1e-12)


def test_released_smoothness_gradcheck():
    torch.manual_seed(1)
    rho = torch.rand(1, 1, 4, 5, dtype=torch.float64, requires_grad=True)
    image = torch.rand(1, 3, 4, 5, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda r, i: released_smoothness(r, i, 1), (rho, image))
    with pytest.raises(ValueError, match="scale"):
        released_smoothness(rho, image, -1)


# --- supervision: target downsampled per scale ----------------------------------------------


def test_downsample_target_samples_the_pixel_under_each_centre():
    target = torch.arange(16, dtype=torch.float32).view(1, 1, 4, 4)
    mask = target.remainder(3) == 0
    t2, m2 = downsample_target(target, mask, (2, 2))
    # (2i + 1, 2j + 1): pixels 5, 7, 13, 15
    assert t2.flatten().tolist() == [5.0, 7.0, 13.0, 15.0] and m2.flatten().tolist() == [False, False, False, True]
    t, m = downsample_target(target, mask, (4, 4))
    assert t.equal(target) and m.equal(mask)
    with pytest.raises(ValueError, match="within"):
        downsample_target(target, mask, (8, 8))


def _supervised_only(supervision: str) -> float:
    """E_sup of a hand-made two-scale case, every other term off."""
    images = torch.zeros(1, 3, 4, 4, dtype=torch.float64)
    target = torch.zeros(1, 1, 4, 4, dtype=torch.float64)
    target[0, 0, 0, 0], target[0, 0, 1, 1], target[0, 0, 3, 3] = 0.2, 0.3, 0.005
    mask = target > 0
    rho = [torch.full((1, 1, 4, 4), 0.5, dtype=torch.float64), torch.full((1, 1, 2, 2), 0.25, dtype=torch.float64)]
    weights = LossWeights(reconstruction=0, left_right=0, supervised=2.0, smoothness=0)
    formulas = LossFormulas("mean", "paper", supervision)
    terms = total_loss(
        images, images, rho, rho, 1.0, LidarTargets(target, mask, target, mask), weights=weights, formulas=formulas
    )
    assert terms.total.item() == pytest.approx(2.0 * terms.supervised.item())
    return terms.supervised.item()


def test_supervision_per_scale_by_hand():
    # downsample-target: scale 0 keeps rho > 0.01 only: |0.5 - 0.2|, |0.5 - 0.3| -> 0.25; scale 1
    # samples pixels (1, 1), (1, 3), (3, 1), (3, 3): 0.3 valid, 0.005 below 0.01 -> |0.25 - 0.3|.
    # Both views: 2 * (0.25 + 0.05).
    assert _supervised_only("downsample-target") == pytest.approx(2 * (0.25 + 0.05))
    # upsample-prediction: all three targets at both scales, the constant prediction upsampled.
    scale0 = (0.3 + 0.2 + 0.495) / 3
    scale1 = (0.05 + 0.05 + 0.245) / 3
    assert _supervised_only("upsample-prediction") == pytest.approx(2 * (scale0 + scale1))


def test_total_loss_with_the_released_smoothness_divides_each_scale():
    torch.manual_seed(2)
    left, right = torch.rand(2, 1, 3, 8, 8, dtype=torch.float64)
    rho_l = [torch.rand(1, 1, 8 >> s, 8 >> s, dtype=torch.float64) for s in range(3)]
    rho_r = [torch.rand(1, 1, 8 >> s, 8 >> s, dtype=torch.float64) for s in range(3)]
    weights = LossWeights(reconstruction=0, left_right=0, supervised=0, smoothness=0.1)
    terms = total_loss(left, right, rho_l, rho_r, 1.0, weights=weights, formulas=RELEASED.formulas)
    area = torch.nn.functional.interpolate
    expected = sum(
        released_smoothness(rho_l[s], area(left, size=(8 >> s, 8 >> s), mode="area") if s else left, s)
        + released_smoothness(rho_r[s], area(right, size=(8 >> s, 8 >> s), mode="area") if s else right, s)
        for s in range(3)
    )
    assert terms.smoothness.item() == pytest.approx(expected.item(), rel=1e-12)
    assert terms.total.item() == pytest.approx(0.1 * expected.item(), rel=1e-12)
