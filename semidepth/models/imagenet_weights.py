"""torchvision's published ImageNet weights for the ImageNet ResNet encoders, fetched with torch alone.

The files are torchvision's ``IMAGENET1K_V1`` weights of ResNet-18 and ResNet-50 (the
weights monodepth2's ``--weights_init pretrained`` starts from), at the addresses
torchvision publishes; the hex part of each name is the start of the file's SHA-256,
which the download checks. They are fetched with ``torch.hub.load_state_dict_from_url``
into torch's cache, ``$TORCH_HOME/hub/checkpoints/`` (``~/.cache/torch/hub/checkpoints/``
by default), once per machine; a file already there is used as it is, so a machine
without network takes a file placed there by hand. They are read weights-only (tensors,
no Python objects), and the classifier (``fc.*``) is dropped: an encoder has none.

Every failure (no network, a failed or corrupted download, a file there that is not
these weights) is one :class:`PretrainedWeightsError` line naming the address and where
the file goes.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from torch import Tensor

from semidepth.models.depth_net import DepthNet, DepthNetConfig
from semidepth.models.imagenet_resnet import ImageNetResNet

CLASSIFIER_PREFIX = "fc."
# Batch-norm step counters: in a model's state_dict, absent from files saved before torch
# had them; they count training steps and play no part in the weights, so a missing one is 0.
STEP_COUNTER_SUFFIX = "num_batches_tracked"


@dataclass(frozen=True)
class PublishedWeights:
    """One published weights file.

    Attributes:
        url: where torchvision publishes it.
    """

    url: str

    @property
    def file_name(self) -> str:
        """The file's name (``resnet18-f37072fd.pth``), also its name in torch's cache."""
        return self.url.rsplit("/", 1)[-1]

    def cache_path(self) -> Path:
        """Where torch keeps it: ``torch.hub.get_dir()/checkpoints/NAME`` (read at each call, so ``TORCH_HOME`` counts)."""
        return Path(torch.hub.get_dir()) / "checkpoints" / self.file_name


IMAGENET_WEIGHTS: dict[str, PublishedWeights] = {
    "tv-resnet18": PublishedWeights("https://download.pytorch.org/models/resnet18-f37072fd.pth"),
    "tv-resnet50": PublishedWeights("https://download.pytorch.org/models/resnet50-0676ba61.pth"),
}


class PretrainedWeightsError(ValueError):
    """The ImageNet weights could not be fetched or do not fit; the message says where to put the file.

    Args:
        encoder: the encoder they are for.
        cause: what went wrong, in a few words.
    """

    def __init__(self, encoder: str, cause: str) -> None:
        self.encoder, self.cause = encoder, cause
        weights = IMAGENET_WEIGHTS[encoder]
        super().__init__(
            f"ImageNet weights for {encoder}: {cause}; fetch {weights.url} on a machine with network "
            f"and place it at {weights.cache_path()} (torch's cache, under $TORCH_HOME)"
        )


def _cause(exc: BaseException) -> str:
    reason = getattr(exc, "reason", None)  # urllib's URLError: the socket's own words
    text = str(reason if reason is not None else exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0] if text else ''}".rstrip(": ")


def fetch_imagenet_state_dict(encoder: str, progress: bool = True) -> dict[str, Tensor]:
    """torchvision's ImageNet weights for ``encoder``, without the classifier, as CPU tensors.

    Downloaded into torch's cache the first time (checked against the SHA-256 prefix in
    the name), read from there afterwards.

    Args:
        encoder: ``"tv-resnet18"`` or ``"tv-resnet50"``.
        progress: show the download's progress bar.

    Returns:
        The ``state_dict`` of an :class:`~semidepth.models.imagenet_resnet.ImageNetResNet`.

    Raises:
        ValueError: ``encoder`` has no published weights.
        PretrainedWeightsError: the download failed, or the file does not load.
    """
    if encoder not in IMAGENET_WEIGHTS:
        raise ValueError(f"encoder: ImageNet weights exist for {sorted(IMAGENET_WEIGHTS)}, got {encoder!r}")
    weights = IMAGENET_WEIGHTS[encoder]
    had_file = weights.cache_path().is_file()
    try:
        state: Any = torch.hub.load_state_dict_from_url(
            weights.url, map_location="cpu", progress=progress, check_hash=True, weights_only=True
        )
    except Exception as exc:  # noqa: BLE001 - network, hash, disk or unpickling: the same one line
        where = f"{weights.cache_path()} does not load" if had_file else "download failed"
        raise PretrainedWeightsError(encoder, f"{where} ({_cause(exc)})") from None
    if not isinstance(state, dict) or not all(isinstance(v, Tensor) for v in state.values()):
        raise PretrainedWeightsError(encoder, f"{weights.cache_path()} holds no state_dict of tensors")
    return {k: v for k, v in state.items() if not k.startswith(CLASSIFIER_PREFIX)}


def imagenet_encoder_state(encoder: str, progress: bool = True) -> dict[str, Tensor]:
    """torchvision's ImageNet weights for ``encoder``, checked to be an
    :class:`~semidepth.models.imagenet_resnet.ImageNetResNet`'s ``state_dict`` key for key
    and shape (batch-norm step counters a file lacks are 0).

    Raises:
        ValueError: ``encoder`` has no published weights.
        PretrainedWeightsError: they cannot be fetched, or their keys or shapes do not fit.
    """
    state = fetch_imagenet_state_dict(encoder, progress)
    with torch.device("meta"):  # shapes only, no memory, no initialisation cost
        own = ImageNetResNet(encoder).state_dict()
    state.update(
        {
            k: torch.zeros((), dtype=v.dtype)
            for k, v in own.items()
            if k.endswith(STEP_COUNTER_SUFFIX) and k not in state
        }
    )
    missing, extra = sorted(set(own) - set(state)), sorted(set(state) - set(own))
    wrong = [k for k in own if k in state and tuple(state[k].shape) != tuple(own[k].shape)]
    if missing or extra or wrong:
        detail = "; ".join(
            f"{what} {keys[:3]}{' ...' if len(keys) > 3 else ''}"
            for what, keys in (("missing", missing), ("unexpected", extra), ("other shapes", wrong))
            if keys
        )
        raise PretrainedWeightsError(
            encoder, f"{IMAGENET_WEIGHTS[encoder].cache_path()} is not {encoder}'s weights ({detail})"
        )
    return state


def imagenet_origin(encoder: str) -> dict[str, str]:
    """What a model file records of an encoder started from ImageNet weights (``initialised_from``)."""
    if encoder not in IMAGENET_WEIGHTS:
        raise ValueError(f"encoder: ImageNet weights exist for {sorted(IMAGENET_WEIGHTS)}, got {encoder!r}")
    return {"encoder": "imagenet", "weights": IMAGENET_WEIGHTS[encoder].url}


def check_imagenet_config(config: DepthNetConfig) -> None:
    """A network that can take ImageNet weights: an ImageNet encoder with ImageNet-normalised input.

    Raises:
        ValueError: a paper encoder, or input not normalised as the weights expect.
    """
    if config.encoder not in IMAGENET_WEIGHTS:
        raise ValueError(
            f"ImageNet weights exist for the encoders {sorted(IMAGENET_WEIGHTS)}, not {config.encoder!r} "
            "(the paper's encoder has biases and no batch norm; choose tv-resnet18 or tv-resnet50)"
        )
    if config.input_normalisation != "imagenet":
        raise ValueError(
            f"ImageNet weights expect ImageNet-normalised input: input_normalisation 'imagenet', "
            f"got {config.input_normalisation!r}"
        )


def load_imagenet_weights(net: DepthNet, progress: bool = True) -> dict[str, str]:
    """Put torchvision's ImageNet weights into ``net``'s encoder (its decoder stays as it is).

    Args:
        net: a DepthNet with an ImageNet encoder and ``input_normalisation="imagenet"``.
        progress: show a download's progress bar.

    Returns:
        Where the encoder was initialised from, for the model file (:func:`imagenet_origin`):
        ``{"encoder": "imagenet", "weights": URL}``.

    Raises:
        ValueError: ``net`` cannot take them (:func:`check_imagenet_config`).
        PretrainedWeightsError: the weights cannot be fetched, or do not fit the encoder.
    """
    check_imagenet_config(net.config)
    net.encoder.load_state_dict(imagenet_encoder_state(net.config.encoder, progress))
    return imagenet_origin(net.config.encoder)
