"""Loading a network for inference from a training checkpoint or a model file."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import torch

from semidepth.models import DepthNet, DepthNetConfig
from semidepth.models.depth_net import CHECKPOINT_FORMAT as MODEL_FORMAT


@dataclass(frozen=True)
class InferenceModel:
    """A network in eval mode and the input size it was trained at."""

    model: DepthNet
    height: int
    width: int


def load_inference_model(path: str | Path, height: int | None = None, width: int | None = None) -> InferenceModel:
    """Load ``path``: a ``semidepth train`` checkpoint (``RUN_DIR/checkpoint.pt``), or a
    file written by :func:`semidepth.models.save_depth_net`. Only ``torch.load(weights_only=True)``.

    Args:
        height, width: input size; default: the training resolution recorded in a
            checkpoint, else 256 x 512.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: checkpoint not found")
    payload = torch.load(path, map_location="cpu", weights_only=True)
    if not isinstance(payload, dict):
        raise ValueError(f"{path}: not a semidepth checkpoint")
    config = {}
    if payload.get("format") != MODEL_FORMAT and isinstance(payload.get("model"), dict):
        config = payload.get("config", {}) or {}
        payload = payload["model"]
    if payload.get("format") != MODEL_FORMAT:
        raise ValueError(f"{path}: neither a training checkpoint nor a DepthNet file (format {payload.get('format')!r})")
    model = DepthNet(DepthNetConfig.from_dict(payload["config"]))
    model.load_state_dict(payload["state_dict"])
    model.eval()
    return InferenceModel(model, int(height or config.get("height", 256)), int(width or config.get("width", 512)))
