"""Residual encoders in the style of Monodepth (Godard et al. 2017).

Monodepth's "resnet50" encoder, as the SemiDepth paper uses it:

    conv1  7x7, stride 2, 64 ch, ELU            H/2
    pool1  3x3 max-pool, stride 2               H/4
    stage  3 bottleneck blocks,  64 -> 256 ch   H/8
    stage  4 bottleneck blocks, 128 -> 512 ch   H/16
    stage  6 bottleneck blocks, 256 -> 1024 ch  H/32
    stage  3 bottleneck blocks, 512 -> 2048 ch  H/64

A bottleneck block is 1x1 (ELU), 3x3 (ELU), 1x1 to 4x the width, added to a shortcut
and passed through an ELU. As in Monodepth,
every convolution has a bias and there is no normalisation layer, and each stage
downsamples in its LAST block (the 3x3 convolution and the projection have stride 2), so
even the first stage halves the resolution and the deepest features are at H/64.

The light "resnet18" variant keeps the stem and the stage layout but uses basic blocks
(two 3x3 convolutions, no expansion), 2-2-2-2 of them, with 64/128/256/512 channels.

Shortcuts: Monodepth's released TensorFlow code tests ``tf.shape(x)[3] != num_layers``,
which compares a tensor object with an int and is therefore always true, so in practice
EVERY block there has a 1x1 projection shortcut (this is what makes its ResNet50 about
58M parameters). ``shortcut="projection"`` (the default) reproduces that;
``shortcut="identity"`` uses the standard ResNet rule (a projection only where the
shape changes, identity elsewhere).

Encoders return the six feature maps the decoder needs as skips, finest first:
``[conv1 (H/2), pool1 (H/4), stage1 (H/8), stage2 (H/16), stage3 (H/32), stage4 (H/64)]``.
"""

from __future__ import annotations

from torch import Tensor, nn

from semidepth.models.conv import Conv2d

ENCODER_LAYOUTS: dict[str, tuple[str, tuple[int, int, int, int]]] = {
    "resnet50": ("bottleneck", (3, 4, 6, 3)),
    "resnet18": ("basic", (2, 2, 2, 2)),
}
STAGE_WIDTHS = (64, 128, 256, 512)
SHORTCUTS = ("projection", "identity")


def conv_elu(in_channels: int, out_channels: int, kernel_size: int, stride: int = 1, elu: bool = True) -> nn.Sequential:
    """Convolution with 'same' zero padding (k // 2) and bias, followed by an ELU unless ``elu`` is False."""
    layers: list[nn.Module] = [Conv2d(in_channels, out_channels, kernel_size, stride, padding=kernel_size // 2)]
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


def bottleneck_block(in_channels: int, width: int, stride: int, project: bool = True) -> _Residual:
    """Monodepth's bottleneck: 1x1 (ELU), 3x3 / stride (ELU), 1x1 to 4 x width, plus shortcut."""
    body = nn.Sequential(
        conv_elu(in_channels, width, 1), conv_elu(width, width, 3, stride), conv_elu(width, 4 * width, 1, elu=False)
    )
    return _Residual(body, in_channels, 4 * width, stride, project)


def basic_block(in_channels: int, width: int, stride: int, project: bool = True) -> _Residual:
    """Basic block: 3x3 / stride (ELU), 3x3 to width, plus shortcut."""
    body = nn.Sequential(conv_elu(in_channels, width, 3, stride), conv_elu(width, width, 3, elu=False))
    return _Residual(body, in_channels, width, stride, project)


class ResidualEncoder(nn.Module):
    """Monodepth-style residual encoder (see the module docstring).

    Args:
        name: ``"resnet50"`` (bottleneck blocks 3-4-6-3) or ``"resnet18"`` (basic blocks
            2-2-2-2).
        shortcut: ``"projection"`` (1x1 projection in every block, as Monodepth's code
            effectively has) or ``"identity"`` (projection only where the shape changes).

    Attributes:
        skip_channels: channels of the six returned feature maps, finest first.
    """

    def __init__(self, name: str = "resnet50", shortcut: str = "projection") -> None:
        super().__init__()
        if name not in ENCODER_LAYOUTS:
            raise ValueError(f"encoder: expected one of {sorted(ENCODER_LAYOUTS)}, got {name!r}")
        if shortcut not in SHORTCUTS:
            raise ValueError(f"shortcut: expected one of {SHORTCUTS}, got {shortcut!r}")
        project = shortcut == "projection"
        kind, counts = ENCODER_LAYOUTS[name]
        make_block, expansion = (bottleneck_block, 4) if kind == "bottleneck" else (basic_block, 1)
        self.conv1 = conv_elu(3, 64, 7, 2)
        self.pool1 = nn.MaxPool2d(3, stride=2, padding=1)
        stages = []
        in_channels = 64
        for width, count in zip(STAGE_WIDTHS, counts):
            blocks = []
            for i in range(count):
                blocks.append(make_block(in_channels, width, 2 if i == count - 1 else 1, project))
                in_channels = width * expansion
            stages.append(nn.Sequential(*blocks))
        self.stages = nn.ModuleList(stages)
        self.skip_channels: tuple[int, ...] = (64, 64, *(w * expansion for w in STAGE_WIDTHS))

    def forward(self, image: Tensor) -> list[Tensor]:
        """Encode an image.

        Args:
            image: (B, 3, H, W), H and W divisible by 64.

        Returns:
            Six feature maps, (B, skip_channels[i], H / 2^(i+1), W / 2^(i+1)) for i = 0..5.
        """
        c1 = self.conv1(image)
        features = [c1, self.pool1(c1)]
        for stage in self.stages:
            features.append(stage(features[-1]))
        return features
