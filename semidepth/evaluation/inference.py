"""A trained DepthNet for inference: loading it from a checkpoint, running it on images of any size.

Optionally with Monodepth's post-processing (Godard et al., CVPR 2017, section 4): the network
also sees the mirrored image, and its prediction, mirrored back, is blended with the plain
one (:func:`post_process_inverse_depth`). The plain prediction of a left view carries the
stereo disocclusion ramps on the left of objects and along the image's left border; the
mirrored one has them on the right. The blend takes the mirrored prediction at the left
border, the plain one at the right border, and their mean elsewhere. It costs a second
forward pass.
"""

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


# Monodepth's blend: the outer 5% of the width from one prediction alone, a linear ramp to
# the mean over the next 5%.
POST_PROCESS_BORDER = 0.05


@dataclass(frozen=True)
class InferenceModel:
    """A network in eval mode, the input size it was trained at, the device it is on, and
    whether its predictions are post-processed (:func:`post_process_inverse_depth`)."""

    model: DepthNet
    height: int
    width: int
    device: torch.device = torch.device("cpu")
    post_process: bool = False

    def describe(self) -> dict:
        """What a report records of how the predictions were made."""
        return {"height": self.height, "width": self.width, "post_process": self.post_process}


def load_inference_model(path: str | Path, height: int | None = None, width: int | None = None,
                         device: str | torch.device = "auto", post_process: bool = False) -> InferenceModel:
    """Load ``path``: a ``semidepth train`` checkpoint (``RUN_DIR/checkpoint.pt``), or a
    file written by :func:`semidepth.models.save_depth_net`. Only ``torch.load(weights_only=True)``.

    Args:
        height, width: input size; default: the training resolution recorded in a
            checkpoint, else 256 x 512.
        device: ``"auto"`` (CUDA when available), ``"cpu"``, ``"cuda"`` or a torch device.
        post_process: blend with the mirrored image's prediction (:func:`post_process_inverse_depth`).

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
    return InferenceModel(model, int(height or config.get("height", 256)), int(width or config.get("width", 512)), where,
                          post_process)


def post_process_inverse_depth(rho: torch.Tensor, rho_of_mirrored: torch.Tensor, border: float = POST_PROCESS_BORDER) -> torch.Tensor:
    """Monodepth's post-processing of a prediction with the prediction of the mirrored image.

    With ``m`` = ``rho_of_mirrored`` mirrored back, x in [0, 1] the column's position
    (``linspace`` over the width) and ``a(x) = 1 - clip((x - border) / border, 0, 1)``
    (1 up to ``border``, 0 from ``2 * border``): ``a(x) * m + a(1 - x) * rho +
    (1 - a(x) - a(1 - x)) * (rho + m) / 2``.

    Args:
        rho: (..., H, W) inverse depth of the image.
        rho_of_mirrored: (..., H, W) inverse depth predicted for the horizontally mirrored
            image, as predicted (not mirrored back).
        border: the width fraction taken from one prediction alone, in (0, 0.5).

    Returns:
        (..., H, W) the blend.
    """
    if rho.shape != rho_of_mirrored.shape or rho.ndim < 2:
        raise ValueError(f"post-processing: expected two (..., H, W) maps of one shape, got {tuple(rho.shape)} and {tuple(rho_of_mirrored.shape)}")
    if not 0 < border < 0.5:
        raise ValueError(f"post-processing border: expected a fraction in (0, 0.5), got {border}")
    mirrored = rho_of_mirrored.flip(-1)
    x = torch.linspace(0.0, 1.0, rho.shape[-1], dtype=rho.dtype, device=rho.device)
    left = 1.0 - torch.clamp((x - border) / border, 0.0, 1.0)  # the mirrored prediction's weight
    right = left.flip(-1)  # the plain prediction's weight
    return left * mirrored + right * rho + (1.0 - left - right) * 0.5 * (rho + mirrored)


@torch.no_grad()
def predict_inverse_depth(model: DepthNet, rgb: np.ndarray, height: int, width: int, device: str | torch.device = "cpu",
                          post_process: bool = False) -> np.ndarray:
    """Inverse depth of one image at its own resolution.

    The image is resized to the network's input (``height`` x ``width``, area
    interpolation), the full-resolution output is resized back bilinearly.

    Args:
        model: a trained network (eval mode is set here).
        rgb: (H0, W0, 3) uint8 RGB.
        post_process: also predict the mirrored image and blend
            (:func:`post_process_inverse_depth`; one batch of two).

    Returns:
        (H0, W0) float32 inverse depth in 1/m, in (0, 1).
    """
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise ValueError(f"rgb: expected (H, W, 3) uint8, got {rgb.shape} {rgb.dtype}")
    h0, w0 = rgb.shape[:2]
    model.eval()
    small = cv2.resize(rgb, (width, height), interpolation=cv2.INTER_AREA)
    x = torch.from_numpy(small).permute(2, 0, 1)[None].float().div_(255.0).to(device)
    if post_process:
        both = model(torch.cat([x, x.flip(-1)]))[0][:, 0].float()
        rho_t = post_process_inverse_depth(both[0], both[1])
    else:
        rho_t = model(x)[0][0, 0].float()
    return cv2.resize(rho_t.cpu().numpy(), (w0, h0), interpolation=cv2.INTER_LINEAR)


def predict_with(net: InferenceModel, rgb: np.ndarray) -> np.ndarray:
    """:func:`predict_inverse_depth` with ``net``'s size, device and post-processing."""
    return predict_inverse_depth(net.model, rgb, net.height, net.width, net.device, net.post_process)


def depth_from_inverse(rho: np.ndarray, min_depth: float = 1e-3, max_depth: float = 80.0) -> np.ndarray:
    """Metric depth 1 / rho clamped to ``[min_depth, max_depth]`` (stereo scale: no median scaling)."""
    return np.clip(1.0 / np.maximum(rho, 1e-12), min_depth, max_depth).astype(np.float32)
