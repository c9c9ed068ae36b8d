"""torchvision's ImageNet weights (``IMAGENET1K_V1``, monodepth2's ``--weights_init pretrained``)
for the ImageNet ResNet encoders, fetched with ``torch.hub.load_state_dict_from_url`` into
torch's cache (``$TORCH_HOME/hub/checkpoints/``), checked against the SHA-256 prefix of the
name; a file already there (placed by hand on a machine without network) is used as it is.
Read weights-only, the classifier (``fc.*``) dropped. Every failure is one
:class:`PretrainedWeightsError` line naming the address and where the file goes.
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
# Batch-norm step counters, absent from files older than them; no part of the weights: 0.
STEP_COUNTER_SUFFIX = "num_batches_tracked"


@dataclass(frozen=True)
class PublishedWeights:
    """One published weights file, at ``url``."""

    url: str

    def cache_path(self) -> Path:
        """``torch.hub.get_dir()/checkpoints/`` and the address's file name (``resnet18-f37072fd.pth``), read at
        each call (``TORCH_HOME`` counts)."""
        return Path(torch.hub.get_dir()) / "checkpoints" / self.url.rsplit("/", 1)[-1]


IMAGENET_WEIGHTS: dict[str, PublishedWeights] = {
    "tv-resnet18": PublishedWeights("https://download.pytorch.org/models/resnet18-f37072fd.pth"),
    "tv-resnet50": PublishedWeights("https://download.pytorch.org/models/resnet50-0676ba61.pth"),
}


class PretrainedWeightsError(ValueError):
    """The ImageNet weights of ``encoder`` could not be fetched or do not fit (``cause``); the
    message says where to put the file."""

    def __init__(self, encoder: str, cause: str) -> None:
        self.encoder, self.cause = encoder, cause
        weights = IMAGENET_WEIGHTS[encoder]
        super().__init__(
            f"ImageNet weights for {encoder}: {cause}; fetch {weights.url} on a machine with network "
            f"and place it at {weights.cache_path()} (torch's cache, under $TORCH_HOME)"
        )


def _published(encoder: str) -> PublishedWeights:
    if encoder not in IMAGENET_WEIGHTS:
        raise ValueError(f"encoder: ImageNet weights exist for {sorted(IMAGENET_WEIGHTS)}, got {encoder!r}")
    return IMAGENET_WEIGHTS[encoder]


def _cause(exc: BaseException) -> str:
    reason = getattr(exc, "reason", None)  # urllib's URLError: the socket's own words
    text = str(reason if reason is not None else exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0] if text else ''}".rstrip(": ")


def fetch_imagenet_state_dict(encoder: str, progress: bool = True) -> dict[str, Tensor]:
    """The weights of ``encoder`` without the classifier, CPU tensors (downloaded the first time).
    ValueError: no published weights. PretrainedWeightsError: the download or the file failed."""
    weights = _published(encoder)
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
    """:func:`fetch_imagenet_state_dict`, checked to be an ImageNetResNet's ``state_dict`` key for
    key and shape (a PretrainedWeightsError otherwise)."""
    state = fetch_imagenet_state_dict(encoder, progress)
    with torch.device("meta"):  # shapes only, no memory, no initialisation cost
        own = ImageNetResNet(encoder).state_dict()
    counters = [k for k in own if k.endswith(STEP_COUNTER_SUFFIX) and k not in state]
    state.update({k: torch.zeros((), dtype=own[k].dtype) for k in counters})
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
    return {"encoder": "imagenet", "weights": _published(encoder).url}


def check_imagenet_config(config: DepthNetConfig) -> None:
    """Raise a ValueError unless ``config`` is an ImageNet encoder with ImageNet-normalised input."""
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
    """Put the ImageNet weights into ``net``'s encoder (:func:`check_imagenet_config`); returns
    :func:`imagenet_origin`, for the model file."""
    check_imagenet_config(net.config)
    net.encoder.load_state_dict(imagenet_encoder_state(net.config.encoder, progress))
    return imagenet_origin(net.config.encoder)
