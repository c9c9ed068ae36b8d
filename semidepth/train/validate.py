"""Validation during training: the network scored on held-out samples every N steps.

``--val-cache VAL.h5 [--val-every N]``: before the first step of a new run, every ``val_every``
steps and after the last, the left view's depth ``1 / rho`` of every sample is scored against that
cache's targets with the evaluation's metrics (Garg crop, (1e-3, 80] m, no median scaling, mean
over images). Results go to ``metrics.jsonl`` (``step`` and ``val_*`` keys, ``val_protocol`` the
sentence saying what they measure) and TensorBoard ``val/*``. The scores are at the training
resolution against the cache's targets, a curve to watch learning by, not ``semidepth evaluate``'s
figure. Only rank 0 validates, with the network outside DDP, in eval mode, without gradients.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np
import torch
from torch import nn
from torch.utils.data import Dataset

from kitbase.metrics import DepthMetrics
from semidepth.data.sample import to_float
from semidepth.evaluation.inference import depth_from_inverse
from semidepth.evaluation.protocol import EvalSettings, evaluate_image
from semidepth.train.checkpoint import Position

PREFIX = "val_"


def _left_and_target(sample: dict[str, torch.Tensor]) -> tuple[torch.Tensor, np.ndarray]:
    """(3, H, W) float image in [0, 1] and (H, W) target depth in m (0 = none) of a sample, with
    float or 8-bit images and with or without masks."""
    image = sample["left"]
    image = to_float(image) if image.dtype == torch.uint8 else image.float()
    rho = sample["rho_left"][0].float()
    mask = sample["mask_left"][0] if "mask_left" in sample else rho > 0
    valid = mask & (rho > 0)
    depth = torch.where(valid, 1.0 / rho.clamp(min=1e-12), torch.zeros_like(rho))
    return image, depth.numpy()


@torch.no_grad()
def score(
    model: nn.Module,
    dataset: Dataset,
    device: torch.device,
    batch_size: int = 8,
    settings: EvalSettings = EvalSettings(),
) -> tuple[DepthMetrics, int]:
    """``(mean metrics, images with a target in the crop)`` of ``model``'s left-view depth over every
    sample of ``dataset`` (at the network's size), ``batch_size`` images per forward pass."""
    was_training = model.training
    model.eval()
    per_image: list[DepthMetrics] = []
    try:
        for first in range(0, len(dataset), batch_size):
            pairs = [_left_and_target(dataset[i]) for i in range(first, min(first + batch_size, len(dataset)))]
            images = torch.stack([p[0] for p in pairs]).to(device)
            rho = model(images)[0][:, 0].float().cpu().numpy()
            for pred_rho, (_, gt) in zip(rho, pairs):
                depth = depth_from_inverse(pred_rho, settings.min_depth, settings.max_depth)
                metrics = evaluate_image(depth, gt, settings)
                if not np.isnan(metrics.abs_rel):
                    per_image.append(metrics)
    finally:
        model.train(was_training)
    return DepthMetrics.mean(per_image), len(per_image)


def make_validator(
    config, model: nn.Module, device: torch.device, logger, total_steps: int, start_step: int
) -> Callable[[Position], None] | None:
    """The loop's ``after_step`` hook (None without ``config.val_cache``, FileNotFoundError for a missing
    one), logging to ``logger.log_validation``; at step 0 it scores the untrained network at once."""
    if config.val_cache is None:
        return None
    if not config.val_cache.is_file():
        raise FileNotFoundError(f"--val-cache {config.val_cache}: no such file")
    from semidepth.data.dataset import CacheDataset
    from semidepth.train.data import ResizedDataset

    dataset: Dataset = CacheDataset(config.val_cache)
    if tuple(dataset[0]["left"].shape[-2:]) != (config.height, config.width):
        dataset = ResizedDataset(dataset, config.height, config.width)
    e = EvalSettings()  # said in every record, so that no one compares it with `semidepth evaluate`
    protocol = (
        f"validation: {config.val_cache.name}'s targets at the training size {config.height}x{config.width}, "
        f"{e.crop} crop, {e.min_depth:g}-{e.max_depth:g} m; not semidepth evaluate's protocol (full resolution, "
        f"annotated maps or raw LiDAR)"
    )

    def validate(step: int) -> None:
        t0 = time.perf_counter()
        metrics, images = score(model, dataset, device, config.batch_size)
        values = {**metrics.as_dict(), "images": images, "seconds": time.perf_counter() - t0, "protocol": protocol}
        logger.log_validation({"step": step} | {PREFIX + k: v for k, v in values.items()})

    def after_step(pos: Position) -> None:
        if pos.step % config.val_every == 0 or pos.step == total_steps:
            validate(pos.step)

    if start_step == 0:
        validate(0)
    return after_step


__all__ = ["make_validator", "score"]
