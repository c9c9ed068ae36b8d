"""The model file: a trained DepthNet with everything inference needs to run it.

``RUN_DIR/depth_net.pt`` is one, and a training checkpoint embeds one under ``"model"``. It is
a ``torch.save`` dict of tensors and plain values (read weights-only,
:mod:`semidepth.models.torch_files`): ``format`` ``"semidepth.DepthNet"``, ``version`` 2,
``config`` (:meth:`DepthNetConfig.to_dict`), ``inference`` (training size, depth range, the
output convention :data:`CONVENTION`), ``training`` (recipe, cache, ``initialised_from``; each
may be None) and ``state_dict`` (CPU tensors).
"""

from __future__ import annotations

from dataclasses import dataclass
from os import PathLike
from typing import Any

import torch

from kitbase.atomic import atomic_write
from kitbase.protocol import MAX_DEPTH_M, MIN_DEPTH_M, check_depth_range
from semidepth.models.depth_net import SIZE_MULTIPLE, DepthNet, DepthNetConfig
from semidepth.models.torch_files import CheckpointError, load_torch_file, require_format

FORMAT = "semidepth.DepthNet"
VERSION = 2
EMBED_KEY = "model"  # where a training checkpoint holds its model file
CONVENTION = {
    "output": "inverse depth rho",
    "unit": "1/m",
    "range": "(0, 1)",
    "disparity": "bf * rho, bf = baseline x focal length in pixels at the input width",
}
_INFERENCE_KEYS = ("height", "width", "min_depth", "max_depth")  # the file's "inference" entry, with CONVENTION
_TRAINING_KEYS = ("recipe", "cache", "initialised_from")  # its "training" entry


@dataclass(frozen=True)
class ModelDescription:
    """What inference needs of a trained DepthNet beyond its architecture and weights: the input
    size it was trained at (positive multiples of 64), the range (m) its depth maps are clamped
    to, the training ``recipe`` (name and resolved ingredients), the ``cache`` (``{"path", ...}``
    and the identity it records) and ``initialised_from``: None (from scratch), ``{"encoder":
    "imagenet", "weights": URL}`` or ``{"model": PATH, ...}`` (the file a run started from)."""

    height: int
    width: int
    min_depth: float = MIN_DEPTH_M
    max_depth: float = MAX_DEPTH_M
    recipe: dict | None = None
    cache: dict | None = None
    initialised_from: dict | None = None

    def __post_init__(self) -> None:
        for name in ("height", "width"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1 or value % SIZE_MULTIPLE:
                raise ValueError(
                    f"ModelDescription.{name}: expected a positive multiple of {SIZE_MULTIPLE}, got {value!r}"
                )
        check_depth_range(float(self.min_depth), float(self.max_depth))
        object.__setattr__(self, "min_depth", float(self.min_depth))
        object.__setattr__(self, "max_depth", float(self.max_depth))
        for name in _TRAINING_KEYS:
            value = getattr(self, name)
            if value is not None and not isinstance(value, dict):
                raise ValueError(f"ModelDescription.{name}: expected a dict or None, got {type(value).__name__}")

    @classmethod
    def from_entries(cls, inference: dict, training: dict | None) -> ModelDescription:
        """From a file's ``inference`` and ``training`` entries; ValueError if malformed or of
        another output convention."""
        if not isinstance(inference, dict):
            raise ValueError(f"'inference' entry: expected a dict, got {type(inference).__name__}")
        if inference.get("convention") != CONVENTION:
            raise ValueError(f"output convention {inference.get('convention')!r}, expected {CONVENTION!r}")
        size = int(inference["height"]), int(inference["width"])
        depths = inference["min_depth"], inference["max_depth"]
        return cls(*size, *depths, *((training or {}).get(k) for k in _TRAINING_KEYS))


@dataclass(frozen=True)
class ModelFile:
    """A model file as read: the network and its description."""

    net: DepthNet
    description: ModelDescription
    version: int


def model_payload(net: DepthNet, description: ModelDescription) -> dict[str, Any]:
    """The file's dict; the weights are copied to the CPU."""
    if not isinstance(net, DepthNet):
        raise TypeError(f"model: expected a DepthNet, got {type(net).__name__}")
    if not isinstance(description, ModelDescription):
        raise TypeError(f"description: expected a ModelDescription, got {type(description).__name__}")
    d = description
    return {
        "format": FORMAT,
        "version": VERSION,
        "config": net.config.to_dict(),
        "inference": {**{k: getattr(d, k) for k in _INFERENCE_KEYS}, "convention": dict(CONVENTION)},
        "training": {k: getattr(d, k) for k in _TRAINING_KEYS},
        "state_dict": {k: v.detach().cpu() for k, v in net.state_dict().items()},
    }


def save_depth_net(path: str | PathLike, net: DepthNet, description: ModelDescription, durable: bool = False) -> None:
    """Write :func:`model_payload` to ``path`` atomically (``durable``: flushed before the rename)."""
    payload = model_payload(net, description)
    with atomic_write(path, "wb", durable=durable) as f:
        torch.save(payload, f)


def read_model_file(path: str | PathLike, map_location: str | torch.device = "cpu") -> ModelFile:
    """The network (eval mode, on ``map_location``), description and version of a model file or
    of the one a training checkpoint holds. FileNotFoundError: no such file; CheckpointError: not
    such a file of this version, or its entries missing or not fitting."""
    entry = load_torch_file(path, map_location)
    if isinstance(entry, dict) and entry.get("format") != FORMAT and isinstance(entry.get(EMBED_KEY), dict):
        entry = entry[EMBED_KEY]  # a training checkpoint's model file
    entry = require_format(path, entry, FORMAT, VERSION, " or a training checkpoint holding one")
    try:
        net = DepthNet(DepthNetConfig.from_dict(entry["config"]))
        net.load_state_dict(entry["state_dict"])
    except (KeyError, TypeError, ValueError, RuntimeError, AttributeError) as exc:
        raise CheckpointError(
            path, f"its DepthNet config or weights are missing or do not fit ({type(exc).__name__})"
        ) from None
    try:
        description = ModelDescription.from_entries(entry.get("inference"), entry.get("training"))
    except (KeyError, TypeError, ValueError) as exc:
        raise CheckpointError(path, f"its description of the network is malformed ({exc})") from None
    return ModelFile(net.to(map_location).eval(), description, int(entry["version"]))


def load_depth_net(path: str | PathLike, map_location: str | torch.device = "cpu") -> DepthNet:
    """The network of :func:`read_model_file`."""
    return read_model_file(path, map_location).net
