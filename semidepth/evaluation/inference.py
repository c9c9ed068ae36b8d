"""A trained DepthNet for inference: loaded from a model file, run on images of any size at
the size it was trained at (the model file's) unless told otherwise, optionally with
Monodepth's post-processing (:func:`post_process_inverse_depth`, a second forward pass).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from kitbase.protocol import MAX_DEPTH_M, MIN_DEPTH_M, kb_cut, kb_paste
from kitbase.resize import resize_dense, resize_rgb
from semidepth.data.sample import to_float
from semidepth.device import resolve_device
from semidepth.models import DepthNet, ModelDescription, read_model_file

# Monodepth's blend: the outer 5% of the width from one prediction, a ramp to the mean over the next 5%.
POST_PROCESS_BORDER = 0.05


@dataclass(frozen=True)
class InferenceModel:
    """A network in eval mode, the input size and device it runs at, whether its predictions are
    post-processed, and its model file's description."""

    model: DepthNet
    height: int
    width: int
    description: ModelDescription
    device: torch.device = torch.device("cpu")
    post_process: bool = False

    @property
    def depth_range(self) -> tuple[float, float]:
        """(min, max) metres its depth maps are clamped to."""
        return self.description.min_depth, self.description.max_depth

    def describe(self) -> dict:
        """What a report records of how the predictions were made."""
        d = self.description
        return {
            "height": self.height,
            "width": self.width,
            "post_process": self.post_process,
            "encoder": self.model.config.encoder,
            "model": {
                "trained_at": [d.height, d.width],
                "depth_range": [d.min_depth, d.max_depth],
                "recipe": d.recipe,
                "cache": d.cache,
            },
        }


def load_inference_model(
    path: str | Path,
    height: int | None = None,
    width: int | None = None,
    device: str | torch.device = "auto",
    post_process: bool = False,
) -> InferenceModel:
    """The network of a model file or training checkpoint (:func:`read_model_file`), at
    ``height`` x ``width`` (default: its training size) on ``device`` (``auto``: CUDA when present).
    FileNotFoundError, CheckpointError, DeviceUnavailableError (``cuda`` without a GPU)."""
    where = resolve_device(device)
    model_file = read_model_file(Path(path), "cpu")
    d = model_file.description
    return InferenceModel(
        model_file.net.to(where).eval(), int(height or d.height), int(width or d.width), d, where, post_process
    )


def post_process_inverse_depth(
    rho: torch.Tensor, rho_of_mirrored: torch.Tensor, border: float = POST_PROCESS_BORDER
) -> torch.Tensor:
    """Monodepth's blend (Godard et al. 2017, section 4) of a (..., H, W) prediction with the
    prediction of the mirrored image (as predicted, not mirrored back), which has the stereo
    disocclusion ramps on the other side: with ``m`` the latter mirrored back, x in [0, 1] the
    column and ``a(x) = 1 - clip((x - border) / border, 0, 1)``, ``a(x) m + a(1 - x) rho +
    (1 - a(x) - a(1 - x)) (rho + m) / 2``; ``border`` in (0, 0.5)."""
    if rho.shape != rho_of_mirrored.shape or rho.ndim < 2:
        raise ValueError(
            "post-processing: expected two (..., H, W) maps of one shape, "
            f"got {tuple(rho.shape)} and {tuple(rho_of_mirrored.shape)}"
        )
    if not 0 < border < 0.5:
        raise ValueError(f"post-processing border: expected a fraction in (0, 0.5), got {border}")
    mirrored = rho_of_mirrored.flip(-1)
    x = torch.linspace(0.0, 1.0, rho.shape[-1], dtype=rho.dtype, device=rho.device)
    left = 1.0 - torch.clamp((x - border) / border, 0.0, 1.0)  # the mirrored prediction's weight
    right = left.flip(-1)  # the plain prediction's weight
    return left * mirrored + right * rho + (1.0 - left - right) * 0.5 * (rho + mirrored)


def predict_inverse_depth(
    model: DepthNet,
    rgb: np.ndarray,
    height: int,
    width: int,
    device: str | torch.device = "cpu",
    post_process: bool = False,
) -> np.ndarray:
    """(H0, W0) float32 inverse depth (1/m) of an (H0, W0, 3) uint8 RGB image: the image resized
    to ``height`` x ``width`` (area), the network's output resized back (bilinear)."""
    return resize_dense(network_inverse_depth(model, rgb, height, width, device, post_process), *rgb.shape[:2])


@torch.no_grad()
def network_inverse_depth(
    model: DepthNet,
    rgb: np.ndarray,
    height: int,
    width: int,
    device: str | torch.device = "cpu",
    post_process: bool = False,
) -> np.ndarray:
    """:func:`predict_inverse_depth` at the network's size (eval mode is set here)."""
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise ValueError(f"rgb: expected (H, W, 3) uint8, got {rgb.shape} {rgb.dtype}")
    model.eval()
    small = resize_rgb(rgb, height, width)
    x = to_float(torch.from_numpy(small).permute(2, 0, 1)[None]).to(device)  # as training reads its images
    if post_process:
        both = model(torch.cat([x, x.flip(-1)]))[0][:, 0].float()
        rho_t = post_process_inverse_depth(both[0], both[1])
    else:
        rho_t = model(x)[0][0, 0].float()
    return rho_t.cpu().numpy()


def predict_with(net: InferenceModel, rgb: np.ndarray) -> np.ndarray:
    """:func:`predict_inverse_depth` with ``net``'s size, device and post-processing."""
    return predict_both(net, rgb)[1]


def predict_both(net: InferenceModel, rgb: np.ndarray, kb_crop: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """One prediction's inverse depth (1/m) at the network's size and at the image's. With
    ``kb_crop`` the network sees the KB window alone; the full-size map is 0 elsewhere."""
    if not kb_crop:
        small = network_inverse_depth(net.model, rgb, net.height, net.width, net.device, net.post_process)
        return small, resize_dense(small, *rgb.shape[:2])
    small, window = predict_both(net, np.ascontiguousarray(kb_cut(rgb)))
    return small, kb_paste(window, *rgb.shape[:2], fill=0.0)


def depth_unclamped(rho: np.ndarray) -> np.ndarray:
    """Depth 1 / max(rho, 1e-12), not clamped: what a protocol scales, then clamps."""
    return 1.0 / np.maximum(rho, 1e-12)


def depth_from_inverse(rho: np.ndarray, min_depth: float = MIN_DEPTH_M, max_depth: float = MAX_DEPTH_M) -> np.ndarray:
    """float32 depth 1 / rho clamped to ``[min_depth, max_depth]``."""
    return np.clip(depth_unclamped(rho), min_depth, max_depth).astype(np.float32)


def depth_or_none(rho: np.ndarray, min_depth: float = MIN_DEPTH_M, max_depth: float = MAX_DEPTH_M) -> np.ndarray:
    """:func:`depth_from_inverse` where ``rho`` > 0, else 0 (KITTI's "no estimate")."""
    return np.where(rho > 0, depth_from_inverse(rho, min_depth, max_depth), 0.0).astype(np.float32)
