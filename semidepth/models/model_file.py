"""The model file: a trained DepthNet with everything inference needs to run it.

``RUN_DIR/depth_net.pt`` is one, and every training checkpoint (``RUN_DIR/checkpoint.pt``)
embeds one under its ``"model"`` key, so the two describe the network identically. It is
a ``torch.save`` dictionary of tensors and plain values, read with
``torch.load(weights_only=True)`` (:mod:`semidepth.models.torch_files`):

================ ======================================================================
key              value
================ ======================================================================
``format``       ``"semidepth.DepthNet"``
``version``      2
``config``       the architecture, :meth:`DepthNetConfig.to_dict` (encoder, decoder width,
                 shortcuts, input normalisation; a file without the last is ``"none"``)
``inference``    :meth:`ModelDescription.to_dict`: the input size it was trained at, the
                 depth range its depth maps are clamped to, the output convention
``training``     how it was trained: the recipe (its name and resolved ingredients), the
                 cache (path and the identity the cache records) and where its weights
                 started (``initialised_from``: None from scratch, ImageNet weights, or
                 another model file), each or all None
``state_dict``   the weights (CPU tensors)
================ ======================================================================

The output convention: the network predicts inverse depth rho in (0, 1), in 1/m; the
disparity in pixels of a rectified pair at the input width is ``bf * rho``, with ``bf``
the baseline times the focal length in pixels at that width.
"""

from __future__ import annotations

from dataclasses import dataclass
from os import PathLike
from typing import Any

import torch

from kitbase.atomic import atomic_write
from kitbase.protocol import MAX_DEPTH_M, MIN_DEPTH_M, check_depth_range
from semidepth.models.depth_net import SIZE_MULTIPLE, DepthNet, DepthNetConfig
from semidepth.models.torch_files import CheckpointError, load_torch_file

FORMAT = "semidepth.DepthNet"
VERSION = 2
EMBED_KEY = "model"  # where a training checkpoint holds its model file
CONVENTION = {
    "output": "inverse depth rho",
    "unit": "1/m",
    "range": "(0, 1)",
    "disparity": "bf * rho, bf = baseline x focal length in pixels at the input width",
}


@dataclass(frozen=True)
class ModelDescription:
    """What inference needs of a trained DepthNet beyond its architecture and weights.

    Attributes:
        height, width: the input size it was trained at (positive multiples of 64); images
            are resized to it before the network sees them.
        min_depth, max_depth: the depth range (m) its depth maps are clamped to (the
            evaluation protocol's, :mod:`kitbase.protocol`, unless the trainer says otherwise).
        recipe: the training recipe's name and resolved ingredients (JSON values), or None.
        cache: the cache it was trained on: ``{"path", ...}`` plus what the cache records of
            its identity (build key, sample count, checksums digest), or None.
        initialised_from: where its weights started (JSON values), or None (from scratch):
            ``{"encoder": "imagenet", "weights": URL}`` for torchvision's ImageNet weights
            (:func:`~semidepth.models.imagenet_weights.load_imagenet_weights`), or the model
            file or checkpoint a run started from (``{"model": PATH, ...}``).
    """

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
        for name in ("recipe", "cache", "initialised_from"):
            if getattr(self, name) is not None and not isinstance(getattr(self, name), dict):
                raise ValueError(
                    f"ModelDescription.{name}: expected a dict or None, got {type(getattr(self, name)).__name__}"
                )

    def inference_dict(self) -> dict[str, Any]:
        """The ``inference`` entry of the file."""
        return {
            "height": self.height,
            "width": self.width,
            "min_depth": self.min_depth,
            "max_depth": self.max_depth,
            "convention": dict(CONVENTION),
        }

    def training_dict(self) -> dict[str, Any]:
        """The ``training`` entry of the file."""
        return {"recipe": self.recipe, "cache": self.cache, "initialised_from": self.initialised_from}

    @classmethod
    def from_entries(cls, inference: dict, training: dict | None) -> ModelDescription:
        """Rebuild from a file's ``inference`` and ``training`` entries.

        Raises:
            ValueError: an entry is missing, malformed, or states another output convention.
        """
        if not isinstance(inference, dict):
            raise ValueError(f"'inference' entry: expected a dict, got {type(inference).__name__}")
        if inference.get("convention") != CONVENTION:
            raise ValueError(f"output convention {inference.get('convention')!r}, expected {CONVENTION!r}")
        training = training or {}
        return cls(
            int(inference["height"]),
            int(inference["width"]),
            inference["min_depth"],
            inference["max_depth"],
            training.get("recipe"),
            training.get("cache"),
            training.get("initialised_from"),
        )


@dataclass(frozen=True)
class ModelFile:
    """A model file as read: the network and its description."""

    net: DepthNet
    description: ModelDescription
    version: int


def model_payload(net: DepthNet, description: ModelDescription) -> dict[str, Any]:
    """The file's dictionary (see the module docstring); the weights are copied to the CPU."""
    if not isinstance(net, DepthNet):
        raise TypeError(f"model: expected a DepthNet, got {type(net).__name__}")
    if not isinstance(description, ModelDescription):
        raise TypeError(f"description: expected a ModelDescription, got {type(description).__name__}")
    return {
        "format": FORMAT,
        "version": VERSION,
        "config": net.config.to_dict(),
        "inference": description.inference_dict(),
        "training": description.training_dict(),
        "state_dict": {k: v.detach().cpu() for k, v in net.state_dict().items()},
    }


def save_depth_net(path: str | PathLike, net: DepthNet, description: ModelDescription, durable: bool = False) -> None:
    """Write :func:`model_payload` to ``path`` atomically (a temporary sibling renamed over it);
    ``durable``: flushed to disk before the rename (the trainer's files)."""
    payload = model_payload(net, description)
    with atomic_write(path, "wb", durable=durable) as f:
        torch.save(payload, f)


def model_entry(path: str | PathLike, payload: Any) -> dict:
    """The model file's dictionary in ``payload``: ``payload`` itself, or the one a training
    checkpoint embeds under ``"model"``.

    Raises:
        CheckpointError: neither (names the format found).
    """
    if isinstance(payload, dict) and payload.get("format") != FORMAT and isinstance(payload.get(EMBED_KEY), dict):
        payload = payload[EMBED_KEY]
    if not isinstance(payload, dict):
        raise CheckpointError(path, f"holds a {type(payload).__name__}, expected a {FORMAT} dict")
    if payload.get("format") != FORMAT:
        raise CheckpointError(
            path, f"format {payload.get('format')!r}, expected {FORMAT!r} or a training checkpoint holding one"
        )
    if payload.get("version") != VERSION:
        raise CheckpointError(path, f"{FORMAT} version {payload.get('version')!r}, expected {VERSION}")
    return payload


def read_model_file(path: str | PathLike, map_location: str | torch.device = "cpu") -> ModelFile:
    """Read a model file, or the model file inside a training checkpoint.

    Returns:
        The network (in eval mode, on ``map_location``), its description and the file's version.

    Raises:
        FileNotFoundError: no such file.
        CheckpointError: not a model file (nor a checkpoint holding one) of this version, or
            one whose entries are missing or do not fit together.
    """
    entry = model_entry(path, load_torch_file(path, map_location))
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
    """The network of a model file or training checkpoint, in eval mode (:func:`read_model_file`)."""
    return read_model_file(path, map_location).net


def require_description(path: str | PathLike, model_file: ModelFile) -> ModelDescription:
    """The description of ``model_file`` (read from ``path``): every readable file has one."""
    return model_file.description
