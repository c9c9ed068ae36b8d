"""DepthNet: image -> inverse depth at four scales.

``DepthNet(config)(image)`` maps a (B, 3, H, W) image in [0, 1] to four inverse-depth
maps rho in (0, 1) (1/m), finest first: (B, 1, H / 2^s, W / 2^s) for s = 0, 1, 2, 3.
The paper's encoders downsample six times (to H/64), the ImageNet ResNets five (to H/32),
and the decoder concatenates skips of equal size on the way up; H and W must be multiples
of 64 whichever the encoder (one size rule for training, the model file and inference).
Left and right images go through the same network one after the other (the caller does that).

The encoders (:data:`ENCODER_NAMES`):

* ``resnet50``, ``resnet18``: the paper's (Monodepth's): biases, no batch norm, ELUs, to
  H/64 (:mod:`semidepth.models.encoders`); the default, for fidelity to the paper. No
  published weights fit them.
* ``tv-resnet18``, ``tv-resnet50``: torchvision's ResNets (monodepth2's encoder): batch norm,
  ReLUs, to H/32 (:mod:`semidepth.models.imagenet_resnet`); with
  ``input_normalisation="imagenet"`` they take torchvision's ImageNet weights
  (:mod:`semidepth.models.imagenet_weights`).

Saving and loading, with what inference needs to run the network: :mod:`semidepth.models.model_file`.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields

from torch import Tensor, nn

from semidepth.models.decoder import DepthDecoder
from semidepth.models.encoders import ENCODER_LAYOUTS, SHORTCUTS, ResidualEncoder
from semidepth.models.imagenet_resnet import IMAGENET_LAYOUTS, ImageNetResNet

SIZE_MULTIPLE = 64
PAPER_ENCODERS = tuple(ENCODER_LAYOUTS)  # ("resnet50", "resnet18")
IMAGENET_ENCODERS = tuple(IMAGENET_LAYOUTS)  # ("tv-resnet18", "tv-resnet50")
ENCODER_NAMES = (*PAPER_ENCODERS, *IMAGENET_ENCODERS)
INPUT_NORMALISATIONS = ("none", "imagenet")
# The shortcut each encoder family takes when none is given: Monodepth's projection in every
# block for the paper's; torchvision's (a projection only where the shape changes) for the others.
DEFAULT_SHORTCUT = {
    **{name: "projection" for name in PAPER_ENCODERS},
    **{name: "identity" for name in IMAGENET_ENCODERS},
}


@dataclass(frozen=True)
class DepthNetConfig:
    """Architecture of a DepthNet.

    Attributes:
        encoder: one of :data:`ENCODER_NAMES` (see the module docstring): ``"resnet50"``
            (the paper's, Monodepth's bottleneck blocks 3-4-6-3), ``"resnet18"`` (the paper's
            layout with basic blocks 2-2-2-2, lighter), ``"tv-resnet18"`` or ``"tv-resnet50"``
            (torchvision's, monodepth2's encoder).
        decoder_base_channels: width of the finest decoder stage; the others are 2, 4,
            8, 16, 32 times it (Monodepth: 16).
        shortcut: for the paper's encoders ``"projection"`` (a 1x1 projection shortcut in
            every residual block, as Monodepth's released code effectively has: ~58M
            parameters for resnet50; their default) or ``"identity"`` (standard ResNet
            shortcuts: ~49M); torchvision's encoders have only ``"identity"``. None: the
            encoder's default (:data:`DEFAULT_SHORTCUT`), filled in at construction.
        input_normalisation: ``"none"`` (the image in [0, 1] as it is) or ``"imagenet"``
            (an ImageNet encoder standardises it with ImageNet's mean and standard deviation,
            as its published weights expect; torchvision's encoders only).
    """

    encoder: str = "resnet50"
    decoder_base_channels: int = 16
    shortcut: str | None = None
    input_normalisation: str = "none"

    def __post_init__(self) -> None:
        if self.encoder not in ENCODER_NAMES:
            raise ValueError(f"DepthNetConfig.encoder: expected one of {list(ENCODER_NAMES)}, got {self.encoder!r}")
        base = self.decoder_base_channels
        if isinstance(base, bool) or not isinstance(base, int) or base < 1:
            raise ValueError(f"DepthNetConfig.decoder_base_channels: expected an int >= 1, got {base!r}")
        if self.shortcut is None:
            object.__setattr__(self, "shortcut", DEFAULT_SHORTCUT[self.encoder])
        if self.shortcut not in SHORTCUTS:
            raise ValueError(f"DepthNetConfig.shortcut: expected one of {SHORTCUTS}, got {self.shortcut!r}")
        if self.encoder in IMAGENET_ENCODERS and self.shortcut != "identity":
            raise ValueError(
                f"DepthNetConfig.shortcut: {self.encoder} has torchvision's shortcuts ('identity'), "
                f"got {self.shortcut!r}"
            )
        if self.input_normalisation not in INPUT_NORMALISATIONS:
            raise ValueError(
                f"DepthNetConfig.input_normalisation: expected one of {INPUT_NORMALISATIONS}, "
                f"got {self.input_normalisation!r}"
            )
        if self.input_normalisation == "imagenet" and self.encoder not in IMAGENET_ENCODERS:
            raise ValueError(
                f"DepthNetConfig.input_normalisation: 'imagenet' is for the ImageNet encoders "
                f"{list(IMAGENET_ENCODERS)}, got encoder {self.encoder!r}"
            )

    def to_dict(self) -> dict[str, str | int]:
        """The config as a plain dict (safe for ``torch.load(weights_only=True)``)."""
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> DepthNetConfig:
        """Rebuild a config from :meth:`to_dict`'s output: a missing key takes its default,
        an unknown key is an error."""
        known = {f.name for f in fields(cls)}
        unknown = set(data) - known
        if unknown:
            raise ValueError(f"DepthNetConfig: unknown keys {sorted(unknown)}; expected a subset of {sorted(known)}")
        return cls(**data)


class DepthNet(nn.Module):
    """Monodepth-style encoder-decoder predicting inverse depth at four scales.

    Args:
        config: the architecture; defaults to the paper's (resnet50 encoder).
    """

    def __init__(self, config: DepthNetConfig = DepthNetConfig()) -> None:
        super().__init__()
        if not isinstance(config, DepthNetConfig):
            raise TypeError(f"config: expected a DepthNetConfig, got {type(config).__name__}")
        self.config = config
        self.encoder = build_encoder(config)
        self.decoder = DepthDecoder(self.encoder.skip_channels, config.decoder_base_channels)

    def forward(self, image: Tensor) -> list[Tensor]:
        """Predict inverse depth.

        Args:
            image: (B, 3, H, W) floating image with values in [0, 1] (not checked, to avoid a
                device synchronisation per step); H and W multiples of 64.

        Returns:
            Four tensors (B, 1, H / 2^s, W / 2^s), s = 0..3, with values in (0, 1) (1/m).

        Raises:
            TypeError: ``image`` is not a floating tensor.
            ValueError: its shape is not (B, 3, H, W) with H, W multiples of 64.
        """
        if not isinstance(image, Tensor) or not image.is_floating_point():
            got = image.dtype if isinstance(image, Tensor) else type(image).__name__
            raise TypeError(f"image: expected a floating-point torch.Tensor, got {got}")
        if image.ndim != 4 or image.shape[1] != 3:
            raise ValueError(f"image: expected shape (B, 3, H, W), got {tuple(image.shape)}")
        h, w = image.shape[-2:]
        if h % SIZE_MULTIPLE or w % SIZE_MULTIPLE or h == 0 or w == 0:
            hint_h, hint_w = (max(SIZE_MULTIPLE, round(n / SIZE_MULTIPLE) * SIZE_MULTIPLE) for n in (h, w))
            raise ValueError(
                f"image: H and W must be positive multiples of {SIZE_MULTIPLE} (the network's size rule), "
                f"got H={h}, W={w}; resize or pad, e.g. to {hint_h}x{hint_w}"
            )
        return self.decoder(self.encoder(image))


def build_encoder(config: DepthNetConfig) -> ResidualEncoder | ImageNetResNet:
    """The encoder ``config`` names, untrained (ImageNet weights: :mod:`semidepth.models.imagenet_weights`)."""
    if config.encoder in IMAGENET_ENCODERS:
        return ImageNetResNet(config.encoder, normalise=config.input_normalisation == "imagenet")
    return ResidualEncoder(config.encoder, config.shortcut)


def count_parameters(model: nn.Module) -> int:
    """Number of trainable parameters of a module."""
    return sum(p.numel() for p in model.parameters() if p.requires_grad)
