"""Monodepth-style decoder with skip connections and one inverse-depth output per scale.

From the encoder's coarsest map the decoder goes up once per encoder feature map: six times
from the paper encoders' H/64 bottleneck, five times from an ImageNet ResNet's H/32 (as
monodepth2's decoder). Each step is an "upconv"
(nearest-neighbour x2 upsampling, then a 3x3 convolution with ELU), a concatenation with
the encoder feature map of that resolution, and a 3x3 convolution with ELU ("iconv"). At
H/8, H/4, H/2 and H a 3x3 convolution followed by a sigmoid predicts the inverse depth
rho in (0, 1) (1/m); the three finer steps also concatenate the coarser prediction,
upsampled by nearest neighbour, as Monodepth does with its disparities. Unlike
Monodepth (two disparity channels, left and right, scaled by 0.3) there is ONE output
channel per scale: each view goes through the network on its own.

Decoder widths, coarse to fine: 32, 16, 8, 4, 2, 1 times ``base_channels`` (Monodepth:
base 16, i.e. 512, 256, 128, 64, 32, 16); from a five-map encoder the last five (monodepth2:
256, 128, 64, 32, 16).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from semidepth.models.conv import Conv2d
from semidepth.models.encoders import conv_elu

NUM_SCALES = 4
FEATURE_COUNTS = (6, 5)  # encoder maps the decoder takes: the paper encoders' (to H/64), an ImageNet ResNet's (to H/32)
_WIDTH_FACTORS = (32, 16, 8, 4, 2, 1)
# Heads start at sigmoid(-3) = 0.047 1/m (about 20 m, a few pixels of disparity): from the
# default 0 (rho = 0.5, 2 m) unsupervised training sits on a plateau (bench/results/train.md).
HEAD_BIAS = -3.0


def _upsample2(x: Tensor) -> Tensor:
    return F.interpolate(x, scale_factor=2.0, mode="nearest")


class DepthDecoder(nn.Module):
    """Decoder producing inverse depth at full, 1/2, 1/4 and 1/8 of the input resolution.

    Args:
        skip_channels: channels of the encoder's feature maps, finest (H/2) first: six (the
            last the H/64 bottleneck) or five (the last at H/32).
        base_channels: width of the finest decoder stage (Monodepth: 16).
    """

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
        # Skips concatenated at each step, coarse to fine: the encoder's maps but its coarsest, none at H.
        skips = (*reversed(skip_channels[:-1]), 0)
        self.upconvs = nn.ModuleList()
        self.iconvs = nn.ModuleList()
        self.heads = nn.ModuleList()
        in_channels = skip_channels[-1]
        for step, (width, skip) in enumerate(zip(widths, skips)):
            rho_in = 1 if step > self.first_head else 0  # the three finest steps also take the coarser prediction
            self.upconvs.append(conv_elu(in_channels, width, 3))
            self.iconvs.append(conv_elu(width + skip + rho_in, width, 3))
            if step >= self.first_head:
                head = Conv2d(width, 1, 3, padding=1)
                nn.init.constant_(head.bias, HEAD_BIAS)
                self.heads.append(head)
            in_channels = width

    def forward(self, features: list[Tensor]) -> list[Tensor]:
        """Decode encoder features into inverse depth.

        Args:
            features: the encoder's maps, finest first (``ResidualEncoder.forward``,
                ``ImageNetResNet.forward``), as many as ``skip_channels``.

        Returns:
            Four (B, 1, H / 2^s, W / 2^s) inverse-depth maps in (0, 1), s = 0..3 (finest
            first), for an input image of size H x W.
        """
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
