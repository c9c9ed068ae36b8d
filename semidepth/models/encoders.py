"""Monodepth's residual encoders (Godard et al. 2017), the SemiDepth paper's: ``resnet50``
(3-4-6-3 bottleneck blocks) and ``resnet18`` (2-2-2-2 basic blocks) after a 7x7 / 2 conv and a
max-pool; biases, no normalisation, ELUs, each stage downsampling in its LAST block, to H/64.
Monodepth's code tests ``tf.shape(x)[3] != num_layers``, always true, so every block has a 1x1
projection shortcut (``shortcut="projection"``); ``"identity"`` projects only where the shape
changes. Six maps, finest first: conv1 (H/2), pool1 (H/4), the stages (H/8 .. H/64).
"""

from __future__ import annotations

from torch import Tensor, nn

from kitbase.errors import check_choice

ENCODER_LAYOUTS: dict[str, tuple[str, tuple[int, int, int, int]]] = {
    "resnet50": ("bottleneck", (3, 4, 6, 3)),
    "resnet18": ("basic", (2, 2, 2, 2)),
}
STAGE_WIDTHS = (64, 128, 256, 512)
SHORTCUTS = ("projection", "identity")


def conv_elu(in_channels: int, out_channels: int, kernel_size: int, stride: int = 1, elu: bool = True) -> nn.Sequential:
    """Convolution with 'same' zero padding and bias, then an ELU unless ``elu`` is False."""
    layers: list[nn.Module] = [nn.Conv2d(in_channels, out_channels, kernel_size, stride, padding=kernel_size // 2)]
    if elu:
        layers.append(nn.ELU(inplace=True))
    return nn.Sequential(*layers)


class _Residual(nn.Module):
    """Residual unit: ELU(body(x) + shortcut(x)), the shortcut a 1x1 projection or the identity."""

    def __init__(self, body: nn.Sequential, in_channels: int, out_channels: int, stride: int, project: bool) -> None:
        super().__init__()
        self.body = body
        if project or stride != 1 or in_channels != out_channels:
            self.shortcut: nn.Module = conv_elu(in_channels, out_channels, 1, stride, elu=False)
        else:
            self.shortcut = nn.Identity()
        self.act = nn.ELU(inplace=True)

    def forward(self, x: Tensor) -> Tensor:
        return self.act(self.body(x) + self.shortcut(x))


def residual_block(kind: str, in_channels: int, width: int, stride: int, project: bool = True) -> _Residual:
    """Monodepth's ``bottleneck`` (1x1, 3x3 / stride, 1x1 to 4 x width) or ``basic`` block (3x3 / stride,
    3x3 to width), ELUs between, plus the shortcut."""
    if kind == "bottleneck":
        out_channels, convs = 4 * width, [conv_elu(in_channels, width, 1), conv_elu(width, width, 3, stride)]
    else:
        out_channels, convs = width, [conv_elu(in_channels, width, 3, stride)]
    body = nn.Sequential(*convs, conv_elu(width, out_channels, 1 if kind == "bottleneck" else 3, elu=False))
    return _Residual(body, in_channels, out_channels, stride, project)


class ResidualEncoder(nn.Module):
    """Monodepth-style residual encoder ``resnet50`` or ``resnet18`` (see the module docstring);
    ``skip_channels``: the six returned maps' channels, finest first."""

    def __init__(self, name: str = "resnet50", shortcut: str = "projection") -> None:
        super().__init__()
        if name not in ENCODER_LAYOUTS:
            raise ValueError(f"encoder: expected one of {sorted(ENCODER_LAYOUTS)}, got {name!r}")
        check_choice("shortcut", shortcut, SHORTCUTS)
        project = shortcut == "projection"
        kind, counts = ENCODER_LAYOUTS[name]
        expansion = 4 if kind == "bottleneck" else 1
        self.conv1 = conv_elu(3, 64, 7, 2)
        self.pool1 = nn.MaxPool2d(3, stride=2, padding=1)
        stages = []
        in_channels = 64
        for width, count in zip(STAGE_WIDTHS, counts):
            blocks = []
            for i in range(count):
                blocks.append(residual_block(kind, in_channels, width, 2 if i == count - 1 else 1, project))
                in_channels = width * expansion
            stages.append(nn.Sequential(*blocks))
        self.stages = nn.ModuleList(stages)
        self.skip_channels: tuple[int, ...] = (64, 64, *(w * expansion for w in STAGE_WIDTHS))

    def forward(self, image: Tensor) -> list[Tensor]:
        """Six maps (B, skip_channels[i], H / 2^(i+1), W / 2^(i+1)) of a (B, 3, H, W) image."""
        c1 = self.conv1(image)
        features = [c1, self.pool1(c1)]
        for stage in self.stages:
            features.append(stage(features[-1]))
        return features
