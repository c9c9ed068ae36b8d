"""DepthNet: a (B, 3, H, W) image in [0, 1] -> four inverse-depth maps rho in (0, 1) (1/m),
finest first, (B, 1, H / 2^s, W / 2^s); H and W multiples of 64 whatever the encoder.

Encoders (:data:`ENCODER_NAMES`): ``resnet50``, ``resnet18``, the paper's (Monodepth's: biases,
no batch norm, ELUs, to H/64; the default; :mod:`semidepth.models.encoders`), and
``tv-resnet18``, ``tv-resnet50``, torchvision's (monodepth2's: batch norm, ReLUs, to H/32;
:mod:`semidepth.models.imagenet_resnet`), which take ImageNet weights with
``input_normalisation="imagenet"``. Saving and loading: :mod:`semidepth.models.model_file`.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields

from torch import Tensor, nn

from kitbase.errors import check_choice
from semidepth.models.decoder import DepthDecoder
from semidepth.models.encoders import ENCODER_LAYOUTS, SHORTCUTS, ResidualEncoder
from semidepth.models.imagenet_resnet import IMAGENET_LAYOUTS, ImageNetResNet

SIZE_MULTIPLE = 64
PAPER_ENCODERS = tuple(ENCODER_LAYOUTS)  # ("resnet50", "resnet18")
IMAGENET_ENCODERS = tuple(IMAGENET_LAYOUTS)  # ("tv-resnet18", "tv-resnet50")
ENCODER_NAMES = (*PAPER_ENCODERS, *IMAGENET_ENCODERS)
INPUT_NORMALISATIONS = ("none", "imagenet")
# Without a shortcut given: Monodepth's projection in every block; torchvision's for its ResNets.
DEFAULT_SHORTCUT = dict.fromkeys(PAPER_ENCODERS, "projection") | dict.fromkeys(IMAGENET_ENCODERS, "identity")


@dataclass(frozen=True)
class DepthNetConfig:
    """Architecture of a DepthNet: ``encoder`` (:data:`ENCODER_NAMES`), the finest decoder stage's
    width (Monodepth: 16), ``shortcut`` ``"projection"`` (every block, Monodepth's code: ~58M
    parameters for resnet50) or ``"identity"`` (standard ResNet, ~49M; torchvision's encoders'
    only; None: :data:`DEFAULT_SHORTCUT`'s, filled in), ``input_normalisation`` ``"none"`` or
    ``"imagenet"`` (ImageNet's mean and standard deviation, as its weights expect; torchvision's only)."""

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
        check_choice("DepthNetConfig.shortcut", self.shortcut, SHORTCUTS)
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
        """A plain dict (safe for ``torch.load(weights_only=True)``)."""
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> DepthNetConfig:
        """From :meth:`to_dict`'s output: a missing key takes its default, an unknown one is refused."""
        known = {f.name for f in fields(cls)}
        unknown = set(data) - known
        if unknown:
            raise ValueError(f"DepthNetConfig: unknown keys {sorted(unknown)}; expected a subset of {sorted(known)}")
        return cls(**data)


class DepthNet(nn.Module):
    """Monodepth-style encoder-decoder predicting inverse depth at four scales (see the module docstring)."""

    def __init__(self, config: DepthNetConfig = DepthNetConfig()) -> None:
        super().__init__()
        if not isinstance(config, DepthNetConfig):
            raise TypeError(f"config: expected a DepthNetConfig, got {type(config).__name__}")
        self.config = config
        if config.encoder in IMAGENET_ENCODERS:
            self.encoder = ImageNetResNet(config.encoder, normalise=config.input_normalisation == "imagenet")
        else:
            self.encoder = ResidualEncoder(config.encoder, config.shortcut)
        self.decoder = DepthDecoder(self.encoder.skip_channels, config.decoder_base_channels)

    def forward(self, image: Tensor) -> list[Tensor]:
        """Four (B, 1, H / 2^s, W / 2^s) maps of a (B, 3, H, W) floating image (its values are not
        checked: no device synchronisation per step); TypeError or ValueError for another input."""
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


def count_parameters(model: nn.Module) -> int:
    """Number of trainable parameters of a module."""
    return sum(p.numel() for p in model.parameters() if p.requires_grad)
