"""A trained DepthNet for inference: loading it from a checkpoint, running it on images of any size."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import torch

from semidepth.models import DepthNet
from semidepth.models.depth_net import CHECKPOINT_FORMAT as MODEL_FORMAT
from semidepth.models.depth_net import CHECKPOINT_VERSION as MODEL_VERSION
from semidepth.models.depth_net import depth_net_from_payload
from semidepth.models.torch_files import load_torch_file, require_format
from semidepth.train.checkpoint import FORMAT as TRAIN_FORMAT
from semidepth.train.distributed import resolve_device


@dataclass(frozen=True)
class InferenceModel:
    """A network in eval mode, the input size it was trained at, and the device it is on."""

    model: DepthNet
    height: int
    width: int
    device: torch.device = torch.device("cpu")


def load_inference_model(path: str | Path, height: int | None = None, width: int | None = None,
                         device: str | torch.device = "auto") -> InferenceModel:
    """Load ``path``: a ``semidepth train`` checkpoint (``RUN_DIR/checkpoint.pt``), or a
    file written by :func:`semidepth.models.save_depth_net`. Only ``torch.load(weights_only=True)``.

    Args:
        height, width: input size; default: the training resolution recorded in a
            checkpoint, else 256 x 512.
        device: ``"auto"`` (CUDA when available), ``"cpu"``, ``"cuda"`` or a torch device.

    Raises:
        FileNotFoundError: no such file.
        CheckpointError: neither a training checkpoint nor a DepthNet file, or damaged.
    """
    path = Path(path)
    payload = load_torch_file(path, "cpu")
    config = {}
    if isinstance(payload, dict) and payload.get("format") == TRAIN_FORMAT:
        config = payload.get("config", {}) or {}
        payload = payload.get("model")
    payload = require_format(path, payload, MODEL_FORMAT, MODEL_VERSION)
    model = depth_net_from_payload(path, payload)
    where = resolve_device(device) if isinstance(device, str) and device in ("auto", "cpu", "cuda") else torch.device(device)
    model.to(where).eval()
    return InferenceModel(model, int(height or config.get("height", 256)), int(width or config.get("width", 512)), where)


@torch.no_grad()
def predict_inverse_depth(model: DepthNet, rgb: np.ndarray, height: int, width: int, device: str | torch.device = "cpu") -> np.ndarray:
    """Inverse depth of one image at its own resolution.

    The image is resized to the network's input (``height`` x ``width``, area
    interpolation), the full-resolution output is resized back bilinearly.

    Args:
        model: a trained network (eval mode is set here).
        rgb: (H0, W0, 3) uint8 RGB.

    Returns:
        (H0, W0) float32 inverse depth in 1/m, in (0, 1).
    """
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise ValueError(f"rgb: expected (H, W, 3) uint8, got {rgb.shape} {rgb.dtype}")
    h0, w0 = rgb.shape[:2]
    model.eval()
    small = cv2.resize(rgb, (width, height), interpolation=cv2.INTER_AREA)
    x = torch.from_numpy(small).permute(2, 0, 1)[None].float().div_(255.0).to(device)
    rho = model(x)[0][0, 0].float().cpu().numpy()
    return cv2.resize(rho, (w0, h0), interpolation=cv2.INTER_LINEAR)


def depth_from_inverse(rho: np.ndarray, min_depth: float = 1e-3, max_depth: float = 80.0) -> np.ndarray:
    """Metric depth 1 / rho clamped to ``[min_depth, max_depth]`` (stereo scale: no median scaling)."""
    return np.clip(1.0 / np.maximum(rho, 1e-12), min_depth, max_depth).astype(np.float32)
