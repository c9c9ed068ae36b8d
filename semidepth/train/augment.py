"""Monodepth's training augmentation, applied to a batch on the training device (after uint8 -> float).

Per sample:

* with probability ``flip_probability``, the pair is mirrored and its views swapped:
  the new left image is the mirrored right image and vice versa, and the targets and
  masks follow their images. A mirrored right view is a valid left view of the mirrored
  scene (disparities keep their sign), so the stereo geometry and ``bf`` are unchanged.
* with probability ``probability``, both views get the same photometric shift:
  ``clip(image ** gamma * brightness * colour[c], 0, 1)`` with gamma, brightness and the
  three colour factors drawn uniformly from their ranges.

The random numbers of a sample are a pure function of (seed, epoch, sample index): they
come from ``numpy.random.default_rng([seed, epoch, index])``. The same sample in the same
epoch is therefore augmented the same way whatever the batch it falls in, the number of
DataLoader workers or processes, or whether the run was interrupted and resumed.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

from semidepth.train.config import AugmentConfig

_VIEW_PAIRS = (("left", "right"), ("rho_left", "rho_right"), ("mask_left", "mask_right"))


@dataclass(frozen=True)
class AugmentParams:
    """The random choices for a batch of B samples (CPU tensors).

    Attributes:
        flip: (B,) bool, mirror and swap the views.
        gamma: (B,) exponent (1 where no photometric shift).
        brightness: (B,) factor (1 where none).
        colour: (B, 3) per-channel factors (1 where none).
    """

    flip: Tensor
    gamma: Tensor
    brightness: Tensor
    colour: Tensor


def draw_params(config: AugmentConfig, seed: int, epoch: int, indices: Sequence[int]) -> AugmentParams:
    """Draw the augmentation of each sample from ``default_rng([seed, epoch, index])``.

    Every sample consumes the same seven numbers in the same order (flip, apply, gamma,
    brightness, 3 colours) whatever the config, so changing a probability does not
    reshuffle the other choices.

    Args:
        config: the augmentation settings.
        seed: the run's seed (>= 0).
        epoch: the epoch (>= 0).
        indices: the samples' dataset indices (>= 0).

    Returns:
        AugmentParams for ``len(indices)`` samples; all identity when ``config.enabled`` is False.
    """
    n = len(indices)
    flip = np.zeros(n, dtype=bool)
    gamma, brightness, colour = np.ones(n), np.ones(n), np.ones((n, 3))
    if config.enabled:
        for i, index in enumerate(indices):
            rng = np.random.default_rng([int(seed), int(epoch), int(index)])
            u_flip, u_apply = rng.random(2)
            g = rng.uniform(*config.gamma)
            b = rng.uniform(*config.brightness)
            c = rng.uniform(*config.colour, size=3)
            flip[i] = u_flip < config.flip_probability
            if u_apply < config.probability:
                gamma[i], brightness[i], colour[i] = g, b, c
    return AugmentParams(
        flip=torch.from_numpy(flip),
        gamma=torch.from_numpy(gamma).float(),
        brightness=torch.from_numpy(brightness).float(),
        colour=torch.from_numpy(colour).float(),
    )


def _mirror(x: Tensor) -> Tensor:
    return torch.flip(x, dims=(-1,))


def augment_batch(batch: dict[str, Tensor], params: AugmentParams) -> dict[str, Tensor]:
    """Apply ``params`` to a batch (a new dict; the input is not modified).

    Args:
        batch: a device batch (see :mod:`semidepth.data.device`): left, right (B, 3, H, W)
            float in [0, 1]; rho_left, mask_left, rho_right, mask_right (B, 1, H, W); bf (B,).
        params: from :func:`draw_params` for the same B samples.

    Returns:
        The augmented batch with the same keys, shapes, dtypes and device.
    """
    out = dict(batch)
    device = batch["left"].device
    flip = params.flip.to(device)
    if bool(params.flip.any()):
        sel = flip.view(-1, 1, 1, 1)
        for a, b in _VIEW_PAIRS:
            xa, xb = batch[a], batch[b]
            out[a] = torch.where(sel, _mirror(xb), xa)
            out[b] = torch.where(sel, _mirror(xa), xb)
    shifted = (params.gamma != 1) | (params.brightness != 1) | (params.colour != 1).any(dim=1)
    if bool(shifted.any()):
        dtype = batch["left"].dtype
        gamma = params.gamma.to(device, dtype).view(-1, 1, 1, 1)
        scale = (params.brightness.view(-1, 1) * params.colour).to(device, dtype).view(-1, 3, 1, 1)
        for key in ("left", "right"):
            out[key] = (out[key].clamp(min=0) ** gamma * scale).clamp(0.0, 1.0)
    return out
