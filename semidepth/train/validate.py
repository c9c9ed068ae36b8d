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
from dataclasses import dataclass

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


@dataclass
class Validator:
    """The loop's ``after_step`` hook: scores ``dataset`` every ``every`` steps and at ``total_steps``,
    logging each result (:meth:`semidepth.train.loop.RunLogger.log_validation`)."""

    model: nn.Module
    dataset: Dataset
    device: torch.device
    logger: object
    every: int
    total_steps: int
    batch_size: int = 8
    protocol: str = ""

    def validate(self, step: int) -> dict:
        """Score now and log (and return) the record of step ``step``."""
        t0 = time.perf_counter()
        metrics, images = score(self.model, self.dataset, self.device, self.batch_size)
        values = {**metrics.as_dict(), "images": images, "seconds": time.perf_counter() - t0, "protocol": self.protocol}
        record: dict[str, float | int | str] = {"step": step} | {PREFIX + k: v for k, v in values.items()}
        self.logger.log_validation(record)
        return record

    def __call__(self, pos: Position) -> None:
        if pos.step % self.every == 0 or pos.step == self.total_steps:
            self.validate(pos.step)


def validation_protocol(height: int, width: int, cache: str, settings: EvalSettings = EvalSettings()) -> str:
    """What validation during training measures, said so that no one compares it with ``semidepth evaluate``."""
    return (
        f"validation: {cache}'s targets at the training size {height}x{width}, {settings.crop} crop, "
        f"{settings.min_depth:g}-{settings.max_depth:g} m; not semidepth evaluate's protocol (full resolution, "
        f"annotated maps or raw LiDAR)"
    )


def make_validator(
    config, model: nn.Module, device: torch.device, logger, total_steps: int, start_step: int
) -> Validator | None:
    """The run's validator (None without ``config.val_cache``); it scores the untrained network at
    once when the run starts at step 0, so the curve begins where training does.

    Raises:
        FileNotFoundError: ``val_cache`` does not exist.
    """
    if config.val_cache is None:
        return None
    if not config.val_cache.is_file():
        raise FileNotFoundError(f"--val-cache {config.val_cache}: no such file")
    from semidepth.data.dataset import CacheDataset
    from semidepth.train.data import ResizedDataset

    dataset: Dataset = CacheDataset(config.val_cache)
    if tuple(dataset[0]["left"].shape[-2:]) != (config.height, config.width):
        dataset = ResizedDataset(dataset, config.height, config.width)
    protocol = validation_protocol(config.height, config.width, config.val_cache.name)
    validator = Validator(model, dataset, device, logger, config.val_every, total_steps, config.batch_size, protocol)
    if start_step == 0:
        validator.validate(0)
    return validator


__all__ = ["Validator", "make_validator", "score", "validation_protocol"]
