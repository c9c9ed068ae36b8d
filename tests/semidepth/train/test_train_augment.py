"""Monodepth augmentation: view-swapping flip, photometric shifts, randomness from (seed, epoch, index)."""

from __future__ import annotations

import torch
from torch.utils.data import default_collate

from semidepth.data.device import to_device
from semidepth.losses import reconstruct_left_from_right
from semidepth.testing import SyntheticStereo
from semidepth.train.config import AugmentConfig
from semidepth.train.data import augment_batch, draw_params

FLIP_ONLY = AugmentConfig(flip_probability=1.0, probability=0.0)
SHIFT_ONLY = AugmentConfig(flip_probability=0.0, probability=1.0)


def batch_of(dataset, indices):
    """The device batch (float images, masks) of the samples, as the loop makes it."""
    return to_device(default_collate([dataset[i] for i in indices]), torch.device("cpu"))


def test_params_are_a_pure_function_of_seed_epoch_index():
    cfg = AugmentConfig()
    together = draw_params(cfg, 7, 3, [4, 9, 2])
    alone = [draw_params(cfg, 7, 3, [i]) for i in (4, 9, 2)]
    for name in ("flip", "gamma", "brightness", "colour"):
        assert torch.equal(getattr(together, name), torch.cat([getattr(a, name) for a in alone]))
    other_epoch = draw_params(cfg, 7, 4, [4, 9, 2])
    other_seed = draw_params(cfg, 8, 3, [4, 9, 2])
    assert not torch.equal(together.colour, other_epoch.colour)
    assert not torch.equal(together.colour, other_seed.colour)


def test_probabilities_and_ranges():
    p = draw_params(AugmentConfig(), 0, 0, range(4000))
    assert abs(p.flip.float().mean().item() - 0.5) < 0.03
    shifted = p.gamma != 1
    assert abs(shifted.float().mean().item() - 0.5) < 0.03
    assert torch.equal(shifted, p.brightness != 1)
    g, b, c = p.gamma[shifted], p.brightness[shifted], p.colour[shifted]
    assert 0.8 <= g.min() and g.max() <= 1.2 and g.std() > 0.1
    assert 0.5 <= b.min() and b.max() <= 2.0
    assert 0.8 <= c.min() and c.max() <= 1.2
    assert torch.all(p.colour[~shifted] == 1)


def test_disabled_is_identity():
    ds = SyntheticStereo(2, 64, 128, seed=1)
    batch = batch_of(ds, [0, 1])
    out = augment_batch(batch, draw_params(AugmentConfig(enabled=False), 0, 0, [0, 1]))
    for key in batch:
        assert torch.equal(out[key], batch[key])


def test_flip_swaps_views_and_their_targets():
    ds = SyntheticStereo(2, 64, 128, seed=2, density=0.2)
    batch = batch_of(ds, [0, 1])
    out = augment_batch(batch, draw_params(FLIP_ONLY, 0, 0, [0, 1]))
    for a, b in (("left", "right"), ("rho_left", "rho_right"), ("mask_left", "mask_right")):
        assert torch.equal(out[a], batch[b].flip(-1))
        assert torch.equal(out[b], batch[a].flip(-1))
    assert torch.equal(out["bf"], batch["bf"]) and torch.equal(out["index"], batch["index"])
    assert batch["left"].data_ptr() != out["left"].data_ptr()  # input untouched


def test_flipped_pair_is_still_a_stereo_pair():
    ds = SyntheticStereo(1, 64, 128, seed=3)
    batch = batch_of(ds, [0])
    out = augment_batch(batch, draw_params(FLIP_ONLY, 0, 0, [0]))
    disparity = out["bf"].view(-1, 1, 1, 1) * ds.true_rho(0).flip(-1)[None]
    rebuilt = reconstruct_left_from_right(out["right"], disparity)
    inner = (slice(None), slice(None), slice(None), slice(12, None))  # columns with x - d inside the image
    err = (rebuilt - out["left"])[inner].abs().mean().item()
    mismatched = (rebuilt - batch["left"])[inner].abs().mean().item()
    assert err < 0.01 < mismatched


def test_photometric_shift_same_for_both_views():
    ds = SyntheticStereo(3, 64, 128, seed=4)
    batch = batch_of(ds, [0, 1, 2])
    batch["right"] = batch["left"].clone()
    params = draw_params(SHIFT_ONLY, 5, 1, [0, 1, 2])
    out = augment_batch(batch, params)
    assert torch.equal(out["left"], out["right"])
    g = params.gamma.view(-1, 1, 1, 1)
    scale = (params.brightness.view(-1, 1) * params.colour).view(-1, 3, 1, 1)
    expected = (batch["left"] ** g * scale).clamp(0, 1)
    assert torch.allclose(out["left"], expected, atol=1e-6)
    assert out["left"].min() >= 0 and out["left"].max() <= 1
    assert not torch.allclose(out["left"], batch["left"], atol=1e-3)
    assert torch.equal(out["rho_left"], batch["rho_left"])
