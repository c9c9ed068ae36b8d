"""ResNet-18 and ResNet-50 encoders in torchvision's layout (monodepth2's encoder), so that
torchvision's ImageNet weights load unchanged (:mod:`semidepth.models.imagenet_weights`).

Every ``state_dict`` key and shape is torchvision's (``conv1.weight``, ``bn1.running_mean``,
``layer2.0.downsample.0.weight``, ...) without the classifier ``fc``; the Bottleneck strides in
its 3x3 ("v1.5"). The five maps returned, finest first, are monodepth2's: the stem after its
ReLU (H/2) and ``layer1`` .. ``layer4`` (H/4 .. H/32). ``normalise=True`` standardises the
[0, 1] image with ImageNet's mean and standard deviation first, as the weights were trained.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

# name -> (block kind, blocks per layer)
IMAGENET_LAYOUTS: dict[str, tuple[str, tuple[int, int, int, int]]] = {
    "tv-resnet18": ("basic", (2, 2, 2, 2)),
    "tv-resnet50": ("bottleneck", (3, 4, 6, 3)),
}
LAYER_WIDTHS = (64, 128, 256, 512)
EXPANSION = {"basic": 1, "bottleneck": 4}
IMAGENET_SKIP_CHANNELS = {
    name: (64, *(w * EXPANSION[kind] for w in LAYER_WIDTHS)) for name, (kind, _) in IMAGENET_LAYOUTS.items()
}
# The statistics torchvision's ImageNet weights were trained with (RGB, images in [0, 1]).
IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


def _conv(in_channels: int, out_channels: int, kernel_size: int, stride: int = 1) -> nn.Conv2d:
    """A bias-free convolution with 'same' zero padding, as torchvision's."""
    return nn.Conv2d(in_channels, out_channels, kernel_size, stride, padding=kernel_size // 2, bias=False)


def _downsample(in_channels: int, out_channels: int, stride: int) -> nn.Sequential | None:
    """torchvision's projection shortcut (1x1 convolution and batch norm) where the shape changes, else None."""
    if stride == 1 and in_channels == out_channels:
        return None
    return nn.Sequential(_conv(in_channels, out_channels, 1, stride), nn.BatchNorm2d(out_channels))


class Block(nn.Module):
    """torchvision's ``basic`` block (3x3 with the stride, 3x3) or ``bottleneck`` (1x1, 3x3 with the stride, 1x1 to
    4 x ``width``): each convolution with batch norm, ReLUs between, plus the shortcut, ReLU."""

    def __init__(self, kind: str, in_channels: int, width: int, stride: int) -> None:
        super().__init__()
        out_channels = width * EXPANSION[kind]
        if kind == "basic":
            convs = ((in_channels, width, 3, stride), (width, width, 3, 1))
        else:
            convs = ((in_channels, width, 1, 1), (width, width, 3, stride), (width, out_channels, 1, 1))
        for i, (cin, cout, kernel, s) in enumerate(convs, start=1):  # torchvision's names: conv1, bn1, ...
            setattr(self, f"conv{i}", _conv(cin, cout, kernel, s))
            setattr(self, f"bn{i}", nn.BatchNorm2d(cout))
        self.depth = len(convs)
        self.relu = nn.ReLU(inplace=True)
        self.downsample = _downsample(in_channels, out_channels, stride)

    def forward(self, x: Tensor) -> Tensor:
        out = x
        for i in range(1, self.depth + 1):
            out = getattr(self, f"bn{i}")(getattr(self, f"conv{i}")(out))
            out = self.relu(out) if i < self.depth else out
        shortcut = x if self.downsample is None else self.downsample(x)
        return self.relu(out + shortcut)


class ImageNetResNet(nn.Module):
    """``tv-resnet18`` or ``tv-resnet50`` without the classifier (see the module docstring);
    ``skip_channels``: the five returned maps' channels, finest first."""

    def __init__(self, name: str = "tv-resnet18", normalise: bool = False) -> None:
        super().__init__()
        if name not in IMAGENET_LAYOUTS:
            raise ValueError(f"encoder: expected one of {sorted(IMAGENET_LAYOUTS)}, got {name!r}")
        if not isinstance(normalise, bool):
            raise ValueError(f"normalise: expected a bool, got {normalise!r}")
        kind, counts = IMAGENET_LAYOUTS[name]
        self.name, self.normalise = name, normalise
        self.conv1, self.bn1 = _conv(3, 64, 7, 2), nn.BatchNorm2d(64)
        self.relu = nn.ReLU(inplace=True)
        self.maxpool = nn.MaxPool2d(3, stride=2, padding=1)
        in_channels = 64
        for index, (width, count) in enumerate(zip(LAYER_WIDTHS, counts), start=1):
            blocks = []
            for i in range(count):
                blocks.append(Block(kind, in_channels, width, 2 if i == 0 and index > 1 else 1))
                in_channels = width * EXPANSION[kind]
            setattr(self, f"layer{index}", nn.Sequential(*blocks))
        self.skip_channels: tuple[int, ...] = IMAGENET_SKIP_CHANNELS[name]
        # Not in the state_dict (persistent=False): the keys stay torchvision's.
        self.register_buffer("mean", torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(IMAGENET_STD).view(1, 3, 1, 1), persistent=False)
        self._initialise()

    def _initialise(self) -> None:
        """torchvision's: He (fan-out) convolutions, unit batch norms."""
        for module in self.modules():
            if isinstance(module, nn.Conv2d):
                nn.init.kaiming_normal_(module.weight, mode="fan_out", nonlinearity="relu")
            elif isinstance(module, nn.BatchNorm2d):
                nn.init.ones_(module.weight)
                nn.init.zeros_(module.bias)

    def forward(self, image: Tensor) -> list[Tensor]:
        """Five maps (B, skip_channels[i], H / 2^(i+1), W / 2^(i+1)) of a (B, 3, H, W) image in [0, 1]."""
        x = (image - self.mean.to(image.dtype)) / self.std.to(image.dtype) if self.normalise else image
        stem = self.relu(self.bn1(self.conv1(x)))
        features = [stem]
        x = self.maxpool(stem)
        for layer in (self.layer1, self.layer2, self.layer3, self.layer4):
            x = layer(x)
            features.append(x)
        return features
