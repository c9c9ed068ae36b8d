"""Monodepth-style decoder: from the encoder's coarsest map, once per encoder map, nearest x2
upsampling, a 3x3 conv + ELU, the encoder map of that size concatenated, a 3x3 conv + ELU; at
H/8 .. H a 3x3 conv and a sigmoid predict rho in (0, 1) (1/m), the finer steps also taking the
coarser rho. One output channel (each view goes through alone, unlike Monodepth). Widths,
coarse to fine: 32, 16, 8, 4, 2, 1 x ``base_channels`` (the last five from a five-map encoder).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from semidepth.models.encoders import conv_elu

NUM_SCALES = 4
FEATURE_COUNTS = (6, 5)  # encoder maps the decoder takes: the paper encoders' (to H/64), an ImageNet ResNet's (to H/32)
_WIDTH_FACTORS = (32, 16, 8, 4, 2, 1)
# Heads start at sigmoid(-3) = 0.047 1/m (about 20 m): from rho = 0.5 (2 m) unsupervised
# training sits on a plateau (bench/results/train.md).
HEAD_BIAS = -3.0


def _upsample2(x: Tensor) -> Tensor:
    return F.interpolate(x, scale_factor=2.0, mode="nearest")


class DepthDecoder(nn.Module):
    """Inverse depth at 1, 1/2, 1/4, 1/8 of the input size from the encoder's maps, whose
    ``skip_channels`` (six or five, finest first) it takes; ``base_channels``: Monodepth's 16."""

    def __init__(self, skip_channels: tuple[int, ...], base_channels: int = 16) -> None:
        super().__init__()
        if len(skip_channels) not in FEATURE_COUNTS:
            raise ValueError(
                f"skip_channels: expected {' or '.join(map(str, FEATURE_COUNTS))} encoder widths "
                f"(H/2 .. H/64 or H/32), got {skip_channels!r}"
            )
        steps = len(skip_channels)
        self.first_head = steps - NUM_SCALES  # the steps from here on predict, at H/8 .. H
        widths = [f * base_channels for f in _WIDTH_FACTORS[-steps:]]
        # Skips, coarse to fine: the encoder's maps but its coarsest, none at H.
        skips = (*reversed(skip_channels[:-1]), 0)
        self.upconvs, self.iconvs, self.heads = nn.ModuleList(), nn.ModuleList(), nn.ModuleList()
        in_channels = skip_channels[-1]
        for step, (width, skip) in enumerate(zip(widths, skips)):
            rho_in = 1 if step > self.first_head else 0  # the three finest steps also take the coarser prediction
            self.upconvs.append(conv_elu(in_channels, width, 3))
            self.iconvs.append(conv_elu(width + skip + rho_in, width, 3))
            if step >= self.first_head:
                head = nn.Conv2d(width, 1, 3, padding=1)
                nn.init.constant_(head.bias, HEAD_BIAS)
                self.heads.append(head)
            in_channels = width

    def forward(self, features: list[Tensor]) -> list[Tensor]:
        """Four (B, 1, H / 2^s, W / 2^s) inverse depths in (0, 1), finest first, of the encoder's maps."""
        if len(features) != len(self.upconvs):
            raise ValueError(f"features: expected {len(self.upconvs)} encoder maps, got {len(features)}")
        x = features[-1]
        skips = [*reversed(features[:-1]), None]
        rhos: list[Tensor] = []
        for step, (upconv, iconv, skip) in enumerate(zip(self.upconvs, self.iconvs, skips)):
            x = upconv(_upsample2(x))
            parts = [x] if skip is None else [x, skip]
            if rhos:
                parts.append(_upsample2(rhos[-1]))
            x = iconv(torch.cat(parts, dim=1))
            if step >= self.first_head:
                rhos.append(torch.sigmoid(self.heads[step - self.first_head](x)))
        return rhos[::-1]
