"""A small in-memory stereo dataset with known geometry, following the sample contract, for tests and
benchmarks that must run without a cache.

Every sample views a textured surface whose inverse depth goes linearly with the row, from
``RHO_TOP`` to ``RHO_BOTTOM``, like a road seen by a forward camera; the right image is the left
one shifted by the disparity ``bf * rho(y)`` (linear interpolation from a texture wider than the
image). The LiDAR targets are that inverse depth on random sparse pixels of the lower two thirds.
Only the texture changes between samples, so a monocular network can learn the geometry.
"""

from __future__ import annotations

import math

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor
from torch.utils.data import Dataset

from semidepth.data.sample import to_uint8


def _texture(rng: np.random.Generator, height: int, width: int) -> Tensor:
    """(3, H, W) smooth colour blobs at two sizes plus fine grain, in [0, 1]."""
    out = torch.zeros(3, height, width)
    for cell, weight in ((16, 0.5), (4, 0.3)):
        h, w = math.ceil(height / cell) + 1, math.ceil(width / cell) + 1
        coarse = torch.from_numpy(rng.random((1, 3, h, w), dtype=np.float32))
        up = F.interpolate(coarse, size=(h * cell, w * cell), mode="bicubic", align_corners=False)
        out += weight * up[0, :, :height, :width].clamp(0, 1)
    out += 0.2 * torch.from_numpy(rng.random((3, height, width), dtype=np.float32))
    return out.clamp(0, 1)


class SyntheticStereo(Dataset):
    """``num_samples`` rectified 8-bit pairs, built at construction; sample i uses
    ``default_rng([seed, i])``; ``density``: the fraction of the lower two thirds' pixels with a
    target."""

    RHO_TOP, RHO_BOTTOM = 1 / 40, 1 / 5  # inverse depth (1/m) of the top and bottom rows: 40 m and 5 m
    BF_PER_WIDTH = 0.31  # bf / width, as KITTI's: 0.54 m * 721 px / 1242 px

    def __init__(
        self, num_samples: int, height: int = 64, width: int = 128, seed: int = 0, density: float = 0.05
    ) -> None:
        if num_samples < 1 or height < 2 or width < 2:
            raise ValueError(f"SyntheticStereo: bad size {num_samples} x {height} x {width}")
        self.height, self.width = height, width
        self.bf = float(self.BF_PER_WIDTH * width)
        rows = torch.linspace(self.RHO_TOP, self.RHO_BOTTOM, height)
        self._rho = rows.view(1, height, 1).expand(1, height, width).contiguous()
        pad = int(math.ceil(self.bf * max(self.RHO_TOP, self.RHO_BOTTOM))) + 2
        shift = (self.bf * rows).view(height, 1)  # d(y) in pixels
        x_src = torch.arange(width, dtype=torch.float32).view(1, width) + shift  # (H, W) positions in the texture
        x0 = x_src.floor().long()
        frac = (x_src - x0).unsqueeze(0)
        lidar_rows = torch.arange(height).view(1, height, 1) >= height // 3
        self._samples = []
        for i in range(num_samples):
            rng = np.random.default_rng([int(seed), i])
            scene = _texture(rng, height, width + pad)
            left = scene[:, :, :width].contiguous()
            g0 = torch.gather(scene, 2, x0.expand(3, -1, -1))
            g1 = torch.gather(scene, 2, (x0 + 1).expand(3, -1, -1))
            right = (1 - frac) * g0 + frac * g1
            masks = [torch.from_numpy(rng.random((1, height, width)) < density) & lidar_rows for _ in range(2)]
            self._samples.append((to_uint8(left), to_uint8(right), masks[0], masks[1]))

    def __len__(self) -> int:
        return len(self._samples)

    def __getitem__(self, index: int) -> dict[str, Tensor]:
        left, right, mask_left, mask_right = self._samples[index]
        return {
            "left": left.clone(),
            "right": right.clone(),
            "rho_left": torch.where(mask_left, self._rho, torch.zeros(())),
            "rho_right": torch.where(mask_right, self._rho, torch.zeros(())),
            "bf": torch.tensor(self.bf, dtype=torch.float32),
            "index": torch.tensor(index, dtype=torch.int64),
        }

    def true_rho(self, index: int) -> Tensor:
        """(1, H, W) dense true inverse depth of sample ``index``'s left view (1/m)."""
        if not 0 <= index < len(self._samples):
            raise IndexError(f"index {index} out of range for {len(self._samples)} samples")
        return self._rho.clone()
