"""A trained DepthNet for inference: loading it from a model file, running it on images of any size.

The model file (:mod:`semidepth.models.model_file`: ``RUN_DIR/depth_net.pt``, or the one a
training checkpoint embeds) says at which size the network was trained and to which depth
range its maps are clamped; inference runs it at that size unless told otherwise.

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

import numpy as np
import torch

from kitbase.protocol import MAX_DEPTH_M, MIN_DEPTH_M, kb_cut, kb_paste
from kitbase.resize import resize_dense, resize_rgb
from semidepth.data.sample import to_float
from semidepth.device import resolve_device
from semidepth.models import DepthNet, ModelDescription, read_model_file
from semidepth.models.model_file import require_description

# Monodepth's blend: the outer 5% of the width from one prediction alone, a linear ramp to
# the mean over the next 5%.
POST_PROCESS_BORDER = 0.05


@dataclass(frozen=True)
class InferenceModel:
    """A network in eval mode, the input size it runs at, the device it is on, whether its
    predictions are post-processed (:func:`post_process_inverse_depth`), and its model
    file's description (None for a version-1 file run at a size given by hand)."""

    model: DepthNet
    height: int
    width: int
    device: torch.device = torch.device("cpu")
    post_process: bool = False
    description: ModelDescription | None = None

    @property
    def depth_range(self) -> tuple[float, float]:
        """(min, max) metres its depth maps are clamped to: the model file's, else the protocol's."""
        if self.description is None:
            return MIN_DEPTH_M, MAX_DEPTH_M
        return self.description.min_depth, self.description.max_depth

    def describe(self) -> dict:
        """What a report records of how the predictions were made (and of the network)."""
        out: dict = {
            "height": self.height,
            "width": self.width,
            "post_process": self.post_process,
            "encoder": self.model.config.encoder,
        }
        if self.description is not None:
            d = self.description
            out["model"] = {
                "trained_at": [d.height, d.width],
                "depth_range": [d.min_depth, d.max_depth],
                "recipe": d.recipe,
                "cache": d.cache,
            }
        return out


def load_inference_model(
    path: str | Path,
    height: int | None = None,
    width: int | None = None,
    device: str | torch.device = "auto",
    post_process: bool = False,
) -> InferenceModel:
    """Load a model file (``RUN_DIR/depth_net.pt``) or a training checkpoint
    (``RUN_DIR/checkpoint.pt``, which embeds the same model file); both give the same
    network at the same size. Only ``torch.load(weights_only=True)``.

    Args:
        height, width: input size; default: the size it was trained at (the model file's).
        device: ``"auto"`` (CUDA when available), ``"cpu"``, ``"cuda"`` or a torch device.
        post_process: blend with the mirrored image's prediction (:func:`post_process_inverse_depth`).

    Raises:
        FileNotFoundError: no such file.
        CheckpointError: neither a model file nor a training checkpoint, or damaged.
        OldModelFileError: a version-1 model file (it does not record its training size)
            without both ``height`` and ``width``.
        DeviceUnavailableError: ``"cuda"`` without a GPU.
    """
    path = Path(path)
    where = resolve_device(device)
    model_file = read_model_file(path, "cpu")
    description = model_file.description
    if description is None and (height is None or width is None):
        require_description(path, model_file)
    height = int(height or description.height)
    width = int(width or description.width)
    return InferenceModel(model_file.net.to(where).eval(), height, width, where, post_process, description)


def post_process_inverse_depth(
    rho: torch.Tensor, rho_of_mirrored: torch.Tensor, border: float = POST_PROCESS_BORDER
) -> torch.Tensor:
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


@torch.no_grad()
def predict_inverse_depth(
    model: DepthNet,
    rgb: np.ndarray,
    height: int,
    width: int,
    device: str | torch.device = "cpu",
    post_process: bool = False,
) -> np.ndarray:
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
    """:func:`predict_inverse_depth` at the network's own size: (height, width) float32, 1/m."""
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
    """``(at the network's size, at the image's size)``: one prediction's inverse depth (1/m) both ways.

    With ``kb_crop`` the network sees the image's KB window alone (:func:`kitbase.protocol.kb_window`);
    the full-size map holds its prediction there and 0 (no prediction) elsewhere.

    Raises:
        ValueError: with ``kb_crop``, an image smaller than the window.
    """
    if not kb_crop:
        small = network_inverse_depth(net.model, rgb, net.height, net.width, net.device, net.post_process)
        return small, resize_dense(small, *rgb.shape[:2])
    small, window = predict_both(net, np.ascontiguousarray(kb_cut(rgb)))
    return small, kb_paste(window, *rgb.shape[:2], fill=0.0)


def depth_unclamped(rho: np.ndarray) -> np.ndarray:
    """Metric depth 1 / rho of a predicted inverse depth (rho below 1e-12 taken as 1e-12), not
    clamped: what a protocol scales, then clamps (:func:`semidepth.evaluation.protocol.score`)."""
    return 1.0 / np.maximum(rho, 1e-12)


def depth_from_inverse(rho: np.ndarray, min_depth: float = MIN_DEPTH_M, max_depth: float = MAX_DEPTH_M) -> np.ndarray:
    """Metric depth 1 / rho clamped to ``[min_depth, max_depth]`` (stereo scale: no median scaling)."""
    return np.clip(depth_unclamped(rho), min_depth, max_depth).astype(np.float32)


def depth_or_none(rho: np.ndarray, min_depth: float = MIN_DEPTH_M, max_depth: float = MAX_DEPTH_M) -> np.ndarray:
    """(H, W) float32 :func:`depth_from_inverse` where ``rho`` > 0, and 0 (KITTI's "no
    estimate") elsewhere (outside the KB window with ``kb_crop``)."""
    return np.where(rho > 0, depth_from_inverse(rho, min_depth, max_depth), 0.0).astype(np.float32)
