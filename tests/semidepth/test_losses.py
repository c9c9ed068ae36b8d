"""Left-right consistency, LiDAR, smoothness and the combined multi-scale loss."""

from __future__ import annotations

import math
import time

import pytest
import torch
import torch.nn.functional as F
from torch.overrides import TorchFunctionMode

from semidepth.losses import (
    LidarTargets,
    LossTerms,
    LossWeights,
    edge_aware_smoothness,
    effective_weights,
    left_right_consistency,
    left_right_consistency_maps,
    masked_inverse_depth_l1,
    total_loss,
)
from semidepth.models import DepthNet, DepthNetConfig

H, W, D_PX, BF = 64, 128, 8, 80.0  # synthetic rig: disparity 8 px at W = 128, rho = 8 / 80 = 0.1 (10 m)


def stereo_batch(batch: int = 2, seed: int = 0, density: float = 0.1):
    """Smooth random texture seen by a rectified pair with a constant disparity D_PX (right(x) = left(x + D_PX))."""
    g = torch.Generator().manual_seed(seed)
    # Blobs about 8 px wide (a wide photometric basin) plus a little fine grain.
    coarse = torch.rand(batch, 3, H // 8, (W + D_PX) // 8, generator=g)
    fine = torch.rand(batch, 3, H, W + D_PX, generator=g)
    scene = 0.8 * F.interpolate(coarse, scale_factor=8, mode="bicubic", align_corners=False).clamp(0, 1) + 0.2 * fine
    left, right = scene[..., :W].contiguous(), scene[..., D_PX : D_PX + W].contiguous()
    rho = D_PX / BF
    masks = [torch.rand(batch, 1, H, W, generator=g) < density for _ in range(2)]
    targets = [torch.where(m, torch.full_like(m, rho, dtype=torch.float32), torch.zeros(())) for m in masks]
    return left, right, targets[0], masks[0], targets[1], masks[1], torch.full((batch,), BF)


def constant_pyramid(value: float, batch: int = 2) -> list[torch.Tensor]:
    return [torch.full((batch, 1, H >> s, W >> s), value) for s in range(4)]


# --- E_lr -------------------------------------------------------------------------------


def test_lr_constant_planes_consistent_and_offset_measured():
    rho = torch.full((2, 1, 8, 16), 0.05)
    assert left_right_consistency(rho, rho, torch.tensor([40.0, 60.0])).item() == pytest.approx(0.0, abs=1e-7)
    # Constant planes 0.05 and 0.06: each view sees an error of exactly 0.01.
    value = left_right_consistency(rho, rho + 0.01, 40.0).item()
    assert value == pytest.approx(0.02, abs=1e-6)


def test_lr_slanted_plane_consistent_inside():
    # Left disparity d_l(x) = a x + c maps x to x_r = (1 - a) x - c; there d_r(x_r) = (a x_r + c) / (1 - a).
    a, c, w, bf = 0.1, 2.0, 32, 50.0
    xs = torch.arange(w, dtype=torch.float64)
    rho_l = ((a * xs + c) / bf).view(1, 1, 1, w).expand(1, 1, 4, w)
    rho_r = ((a * xs + c) / (1 - a) / bf).view(1, 1, 1, w).expand(1, 1, 4, w)
    err_l, err_r = left_right_consistency_maps(rho_l, rho_r, torch.tensor([bf], dtype=torch.float64))
    assert err_l[..., 3:].max().item() < 1e-12  # samples stay inside [0, W-1] for x >= 3
    assert err_r[..., :26].max().item() < 1e-12  # and for x_r <= 25
    assert err_l[..., 0].min().item() > 1e-3  # the border does not fit: clamped samples
    # A wrong scale (bf off by 20%) breaks the consistency inside too.
    err_l, _ = left_right_consistency_maps(rho_l, rho_r, 1.2 * bf)
    assert err_l[..., 3:26].mean().item() > 1e-3


def test_lr_shape_errors():
    with pytest.raises(ValueError, match=r"rho_left and rho_right must share"):
        left_right_consistency(torch.zeros(1, 1, 4, 8), torch.zeros(1, 1, 4, 6), 1.0)
    with pytest.raises(ValueError, match=r"bf: expected a number or shape \(1,\)"):
        left_right_consistency(torch.zeros(1, 1, 4, 8), torch.zeros(1, 1, 4, 8), torch.ones(3))


# --- E_sup ------------------------------------------------------------------------------


def test_supervised_by_hand_and_pooled_over_batch():
    rho = torch.tensor([[0.1, 0.2], [0.3, 0.4]]).view(1, 1, 2, 2)
    target = torch.tensor([[0.15, 9.0], [0.1, 9.0]]).view(1, 1, 2, 2)
    mask = torch.tensor([[True, False], [True, False]]).view(1, 1, 2, 2)
    assert masked_inverse_depth_l1(rho, target, mask).item() == pytest.approx((0.05 + 0.2) / 2)
    assert masked_inverse_depth_l1(rho, target, mask.float()).item() == pytest.approx(0.125)
    # Two samples with 1 and 3 valid pixels: the mean is over the 4 valid pixels of the batch.
    rho2 = torch.zeros(2, 1, 2, 2)
    target2 = torch.ones(2, 1, 2, 2)
    mask2 = torch.zeros(2, 1, 2, 2, dtype=torch.bool)
    mask2[0, 0, 0, 0] = True
    mask2[1, 0, :, 0] = True
    mask2[1, 0, 0, 1] = True
    target2[0] = 2.0
    assert masked_inverse_depth_l1(rho2, target2, mask2).item() == pytest.approx((2.0 + 3 * 1.0) / 4)


def test_supervised_ignores_pixels_without_target():
    torch.manual_seed(0)
    rho = torch.rand(2, 1, 6, 7, requires_grad=True)
    target = torch.rand(2, 1, 6, 7)
    mask = torch.rand(2, 1, 6, 7) < 0.3
    target_nan = torch.where(mask, target, torch.tensor(float("nan")))
    base = masked_inverse_depth_l1(rho, target_nan, mask)
    changed = torch.where(mask, rho, torch.rand_like(rho) * 50)
    assert masked_inverse_depth_l1(changed, target, mask).item() == pytest.approx(base.item(), rel=1e-6)
    base.backward()
    assert torch.isfinite(rho.grad).all()
    assert torch.count_nonzero(rho.grad[~mask]) == 0
    assert torch.count_nonzero(rho.grad[mask]) == mask.sum()


def test_supervised_without_valid_pixels_is_zero_and_finite():
    rho = torch.rand(3, 1, 4, 4, requires_grad=True)
    target = torch.full((3, 1, 4, 4), float("inf"))
    value = masked_inverse_depth_l1(rho, target, torch.zeros(3, 1, 4, 4, dtype=torch.bool))
    value.backward()
    assert value.item() == 0.0
    assert torch.count_nonzero(rho.grad) == 0 and torch.isfinite(rho.grad).all()
    with pytest.raises(ValueError, match=r"mask: expected shape \(3, 1, 4, 4\)"):
        masked_inverse_depth_l1(rho, target, torch.ones(3, 1, 4, 5, dtype=torch.bool))


# --- E_smooth ---------------------------------------------------------------------------


def test_smoothness_by_hand():
    rho = torch.tensor([[0.0, 1.0, 3.0], [0.0, 1.0, 1.0]], dtype=torch.float64).view(1, 1, 2, 3)
    flat = torch.zeros(1, 3, 2, 3, dtype=torch.float64)
    # dx: |1|, |2|, |1|, |0| -> mean 1; dy: 0, 0, 2 -> mean 2/3.
    assert edge_aware_smoothness(rho, flat).item() == pytest.approx(1 + 2 / 3, rel=1e-12)
    edge = flat.clone()
    edge[0, 0, :, 2] = 1.0  # a vertical edge between columns 1 and 2 in one of three channels
    expected = (1 + 2 * math.exp(-1 / 3) + 1 + 0) / 4 + 2 / 3
    assert edge_aware_smoothness(rho, edge).item() == pytest.approx(expected, rel=1e-12)
    assert edge_aware_smoothness(torch.full((1, 1, 4, 4), 0.3), torch.rand(1, 3, 4, 4)).item() == 0.0


# --- weights and modes ------------------------------------------------------------------


def test_weights_defaults_modes_and_validation():
    w = LossWeights()
    assert (w.reconstruction, w.left_right, w.supervised, w.smoothness) == (1.0, 1.0, 150.0, 0.1)
    assert (w.ssim, w.l1, w.census) == (0.85, 0.15, 0.08)
    assert effective_weights(w, "semi") == w
    assert effective_weights(w, "unsupervised").supervised == 0.0
    sup = effective_weights(LossWeights(supervised=15.0), "supervised")
    assert (sup.reconstruction, sup.left_right, sup.supervised, sup.smoothness) == (0.0, 0.0, 15.0, 0.1)
    assert effective_weights(w, "semi", use_lr=False).left_right == 0.0
    with pytest.raises(ValueError, match=r"mode: expected one of"):
        effective_weights(w, "self")
    with pytest.raises(ValueError, match=r"LossWeights.smoothness: expected a finite number >= 0"):
        LossWeights(smoothness=-0.1)
    with pytest.raises(AttributeError):
        w.supervised = 1.0  # frozen


# --- total loss -------------------------------------------------------------------------


def test_total_at_truth_is_small_and_terms_add_up():
    left, right, tl, ml, tr, mr, bf = stereo_batch()
    truth = constant_pyramid(D_PX / BF)
    terms = total_loss(left, right, truth, truth, bf, LidarTargets(tl, ml, tr, mr))
    assert isinstance(terms, LossTerms)
    assert terms.supervised.item() < 1e-6
    assert terms.left_right.item() < 1e-6
    assert terms.smoothness.item() == 0.0
    wrong = constant_pyramid(0.05)
    bad = total_loss(left, right, wrong, wrong, bf, LidarTargets(tl, ml, tr, mr))
    # Half the disparity: a worse photometric fit and a LiDAR error of 0.05 x 2 views x 4 scales.
    assert bad.reconstruction.item() > 2 * terms.reconstruction.item()
    assert bad.supervised.item() == pytest.approx(0.05 * 8, rel=1e-4)
    w = LossWeights()
    combined = (
        w.reconstruction * bad.reconstruction
        + w.left_right * bad.left_right
        + w.supervised * bad.supervised
        + w.smoothness * bad.smoothness
    )
    assert bad.total.item() == pytest.approx(combined.item(), rel=1e-6)
    assert set(bad.scalars()) == {"total", "reconstruction", "left_right", "supervised", "smoothness"}


def test_total_modes_skip_terms():
    left, right, tl, ml, tr, mr, bf = stereo_batch(batch=1)
    rho = constant_pyramid(0.07, batch=1)
    unsup = total_loss(left, right, rho, rho, bf, weights=effective_weights(mode="unsupervised"))
    assert unsup.supervised is None and unsup.reconstruction is not None
    sup = total_loss(
        left, right, rho, rho, bf, LidarTargets(tl, ml, tr, mr), weights=effective_weights(mode="supervised")
    )
    assert sup.reconstruction is None and sup.left_right is None
    assert sup.total.item() == pytest.approx(150 * 0.03 * 8, rel=1e-4)
    no_lr = total_loss(left, right, rho, rho, bf, LidarTargets(tl, ml, tr, mr), weights=effective_weights(use_lr=False))
    assert no_lr.left_right is None
    assert set(no_lr.scalars()) == {"total", "reconstruction", "supervised", "smoothness"}
    with pytest.raises(ValueError, match=r"lidar is required when weights.supervised > 0"):
        total_loss(left, right, rho, rho, bf)
    with pytest.raises(ValueError, match=r"same non-zero number of scales"):
        total_loss(left, right, rho, rho[:3], bf, LidarTargets(tl, ml, tr, mr))
    with pytest.raises(ValueError, match=r"mask_right: expected shape"):
        total_loss(left, right, rho, rho, bf, LidarTargets(tl, ml, tr, mr[..., :-1]))


class _CountCalls(TorchFunctionMode):
    def __init__(self) -> None:
        super().__init__()
        self.calls = 0

    def __torch_function__(self, func, types, args=(), kwargs=None):
        self.calls += 1
        return func(*args, **(kwargs or {}))


def test_total_is_vectorised_over_the_batch():
    counts = []
    for batch in (1, 4):
        left, right, tl, ml, tr, mr, bf = stereo_batch(batch=batch)
        rho_l = [r.requires_grad_() for r in constant_pyramid(0.08, batch)]
        rho_r = [r.requires_grad_() for r in constant_pyramid(0.09, batch)]
        with _CountCalls() as mode:
            total_loss(left, right, rho_l, rho_r, bf, LidarTargets(tl, ml, tr, mr)).total.backward()
        counts.append(mode.calls)
    # The same torch calls whatever the batch size (no Python loop over samples or pixels).
    assert counts[0] == counts[1]
    assert counts[0] < 4000  # attribute reads included; a per-pixel loop would be far above


def test_depth_net_training_halves_the_loss():
    torch.manual_seed(0)
    left, right, tl, ml, tr, mr, bf = stereo_batch(batch=2, seed=1, density=0.05)
    model = DepthNet(DepthNetConfig(encoder="resnet18"))
    # Monodepth's learning rate; a short momentum memory keeps the sigmoid outputs from overshooting
    # past the target within so few steps.
    optimiser = torch.optim.Adam(model.parameters(), lr=1e-4, betas=(0.5, 0.999))
    losses, start = [], time.perf_counter()
    for _ in range(24):
        terms = total_loss(left, right, model(left), model(right), bf, LidarTargets(tl, ml, tr, mr))
        optimiser.zero_grad()
        terms.total.backward()
        optimiser.step()
        losses.append(terms.total.item())
    with torch.no_grad():
        rho = model(left)[0]
    print(
        f"resnet18 64x128 x2: total {losses[0]:.1f} -> {losses[-1]:.1f}, mean rho {rho.mean():.3f} (true 0.1), "
        f"{time.perf_counter() - start:.1f} s"
    )
    assert min(losses[-3:]) < 0.5 * losses[0]
    assert 0.04 < rho.mean().item() < 0.25  # moved from 0.5 towards the true 0.1, not collapsed
