"""The synthetic stereo dataset (geometry it claims) and the on-load resizing of samples."""

from __future__ import annotations

import pytest
import torch

from semidepth.data.sample import check_sample, to_float, to_uint8
from semidepth.losses import reconstruct_left_from_right
from semidepth.train.resize import ResizedDataset, resize_sparse
from semidepth.testing import SyntheticStereo


def test_synthetic_follows_the_contract_and_its_geometry():
    ds = SyntheticStereo(3, 64, 128, seed=0, density=0.1)
    assert len(ds) == 3
    s = ds[1]
    check_sample(s, 64, 128)
    assert s["index"].item() == 1 and s["bf"].item() == pytest.approx(0.31 * 128)
    rho = ds.true_rho(1)
    assert rho[0, 0, 0].item() == pytest.approx(1 / 40) and rho[0, -1, 0].item() == pytest.approx(1 / 5)
    assert s["left"].dtype == torch.uint8 and s["left"].max() > 200  # 8-bit, full range used
    for view in ("left", "right"):
        m = s[f"rho_{view}"] > 0
        assert 0.05 < m.float().mean() < 0.09  # 10% of the lower two thirds
        assert not m[:, : 64 // 3].any()
        assert torch.allclose(s[f"rho_{view}"][m], rho[m])
    # right(x - d) == left(x) with the claimed disparity (up to linear interpolation, applied twice)
    errors = {}
    for factor in (0.9, 1.0, 1.1):
        rebuilt = reconstruct_left_from_right(to_float(s["right"][None]), factor * s["bf"] * rho[None])
        errors[factor] = (rebuilt - to_float(s["left"][None]))[..., 10:].abs().mean().item()
    assert errors[1.0] < 0.025
    assert errors[1.0] < 0.7 * min(errors[0.9], errors[1.1])
    assert not torch.equal(ds[0]["left"], ds[1]["left"])
    assert torch.equal(SyntheticStereo(3, 64, 128, seed=0, density=0.1)[1]["right"], s["right"])


def test_resize_sparse_keeps_the_nearest_surface():
    rho = torch.zeros(1, 4, 4)
    mask = torch.zeros(1, 4, 4, dtype=torch.bool)
    rho[0, 0, 0], rho[0, 1, 1], rho[0, 3, 3] = 0.1, 0.5, 0.2
    mask[0, 0, 0] = mask[0, 1, 1] = mask[0, 3, 3] = True
    rho[0, 2, 2] = float("nan")  # invalid pixel: ignored whatever it holds
    out, valid = resize_sparse(rho, mask, 2, 2)
    assert valid.tolist() == [[[True, False], [False, True]]]
    assert out.tolist() == [[[0.5, 0.0], [0.0, pytest.approx(0.2)]]]
    # A non-integer ratio uses the same rule (pixel containing the centre).
    out3, valid3 = resize_sparse(rho, mask, 3, 3)
    assert valid3.sum().item() == 3 and out3.max().item() == pytest.approx(0.5)


def test_resized_dataset_scales_bf_and_keeps_the_contract():
    base = SyntheticStereo(2, 128, 256, seed=1, density=0.1)
    ds = ResizedDataset(base, 64, 128)
    s, b = ds[0], base[0]
    check_sample(s, 64, 128)
    assert s["bf"].item() == pytest.approx(b["bf"].item() / 2)
    assert torch.equal(s["left"], to_uint8(torch.nn.functional.avg_pool2d(to_float(b["left"][None]), 2)[0]))
    # inverse depth is a physical quantity: resizing leaves the values, only the disparity scale changes
    kept = s["rho_left"][s["rho_left"] > 0]
    assert kept.min() >= b["rho_left"][b["rho_left"] > 0].min() - 1e-6
    assert (s["rho_left"] > 0).float().mean() > (b["rho_left"] > 0).float().mean()  # 2x2 blocks gather points


def test_contract_conversions_round_trip_8_bit_values():
    values = torch.arange(256, dtype=torch.uint8).view(1, 16, 16)
    assert torch.equal(to_uint8(to_float(values)), values)
    assert to_float(values).max().item() == 1.0 and to_float(values).dtype == torch.float32
    assert to_uint8(torch.tensor([-0.5, 0.5 / 255, 0.6 / 255, 2.0])).tolist() == [0, 0, 1, 255]  # round half even


def test_check_sample_rejects_float_images_masks_and_negative_targets():
    s = SyntheticStereo(1, 64, 128)[0]
    check_sample(s, 64, 128)
    with pytest.raises(ValueError, match=r"sample\['left'\]: expected \(3, 64, 128\) torch.uint8"):
        check_sample(dict(s, left=to_float(s["left"])), 64, 128)
    with pytest.raises(ValueError, match="unexpected keys \\['mask_left'\\]"):
        check_sample(dict(s, mask_left=s["rho_left"] > 0), 64, 128)
    with pytest.raises(ValueError, match="finite and >= 0"):
        check_sample(dict(s, rho_left=-s["rho_left"]), 64, 128)
