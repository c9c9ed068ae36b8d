"""Validation during training: the network scored on held-out samples every N steps.

``semidepth train --val-cache VAL.h5 [--val-every N]`` reads a second ``kittiprep cache``
(frames the run does not train on) and, before the first step of a new run, every
``val_every`` steps and after the last, predicts the left view's inverse depth of every
sample of it and scores the depth ``1 / rho`` against that cache's targets with the
evaluation's metric functions (:func:`semidepth.evaluation.protocol.evaluate_image`: the
Garg crop, targets and predictions within (1e-3, 80] m, no median scaling, per image
then the mean over images), as monodepth2's validation logging does. Everything is
written where the training losses go:

* ``metrics.jsonl``: one line per validation, ``{"step", "val_abs_rel", "val_sq_rel",
  "val_rmse", "val_rmse_log", "val_a1", "val_a2", "val_a3", "val_images", "val_seconds",
  "val_protocol"}`` (the last a sentence saying what these numbers measure)
  (training-step lines carry ``total``; validation lines do not);
* TensorBoard: ``val/abs_rel``, ``val/rmse``, ``val/a1`` (delta < 1.25) and the other four.

The scores are against the cache's own targets at the cache's resolution (brought to the
training resolution first when it differs, as the training samples are), not against the
full-resolution ground truth of ``semidepth evaluate``: a curve to watch learning by, not
the protocol's figure. Only the main process validates, with the network outside DDP,
in eval mode and without gradients; it is put back in train mode afterwards.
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
TENSORBOARD_METRICS = ("abs_rel", "rmse", "a1", "sq_rel", "rmse_log", "a2", "a3")


def _left_and_target(sample: dict[str, torch.Tensor]) -> tuple[torch.Tensor, np.ndarray]:
    """(3, H, W) float image in [0, 1] and (H, W) target depth in m (0 = none) of a sample.

    Accepts float images with explicit masks and 8-bit images with ``rho = 0`` meaning no
    target, so either form of the sample contract validates.
    """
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
    """Mean metrics of ``model``'s left-view depth over every sample of ``dataset``.

    Args:
        model: maps (B, 3, H, W) images in [0, 1] to per-scale inverse depths, finest first.
        dataset: samples of the contract (:mod:`semidepth.data.sample`) at the network's size.
        device: where ``model`` is.
        batch_size: images per forward pass.
        settings: crop and depth range (the evaluation's defaults: Garg, 80 m).

    Returns:
        ``(mean metrics over the images, number of images with a target in the crop)``.
    """
    was_training = model.training
    model.eval()
    per_image: list[DepthMetrics] = []
    try:
        for first in range(0, len(dataset), batch_size):
            pairs = [_left_and_target(dataset[i]) for i in range(first, min(first + batch_size, len(dataset)))]
            images = torch.stack([p[0] for p in pairs]).to(device)
            rho = model(images)[0][:, 0].float().cpu().numpy()
            for pred_rho, (_, gt) in zip(rho, pairs):
                metrics = evaluate_image(
                    depth_from_inverse(pred_rho, settings.min_depth, settings.max_depth), gt, settings
                )
                if not np.isnan(metrics.abs_rel):
                    per_image.append(metrics)
    finally:
        model.train(was_training)
    return DepthMetrics.mean(per_image), len(per_image)


@dataclass
class Validator:
    """Scores ``dataset`` at step 0 (via :func:`make_validator`), every ``every`` steps and
    at ``total_steps``; the training loop's ``after_step`` hook.

    Attributes:
        model: the network (outside DDP).
        dataset: the held-out samples at the training resolution.
        device: where the network is.
        logger: receives each result (:meth:`semidepth.train.loop.RunLogger.log_validation`).
        every: the period in steps.
        total_steps: the run's last step (always validated).
        batch_size: images per forward pass.
    """

    model: nn.Module
    dataset: Dataset
    device: torch.device
    logger: object
    every: int
    total_steps: int
    batch_size: int = 8
    protocol: str = ""

    def validate(self, step: int) -> dict:
        """Score now and log the result as step ``step``; returns the logged record (with
        ``val_protocol``, the line saying what the numbers measure)."""
        t0 = time.perf_counter()
        metrics, images = score(self.model, self.dataset, self.device, self.batch_size)
        record: dict[str, float | int | str] = {"step": step}
        record.update({PREFIX + k: v for k, v in metrics.as_dict().items()})
        record.update(
            {
                PREFIX + "images": images,
                PREFIX + "seconds": time.perf_counter() - t0,
                PREFIX + "protocol": self.protocol,
            }
        )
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
    """The run's validator (None without ``config.val_cache``); scores the untrained network
    at once when the run starts at step 0, so the curve begins where training does.

    Args:
        config: the run's TrainConfig (``val_cache``, ``val_every``, ``height``, ``width``,
            ``batch_size``).
        model: the network, outside DDP.
        device: where it is.
        logger: the run's logger.
        total_steps: the run's length.
        start_step: 0, or the step a resumed run continues from.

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
    validator = Validator(
        model,
        dataset,
        device,
        logger,
        config.val_every,
        total_steps,
        config.batch_size,
        validation_protocol(config.height, config.width, config.val_cache.name),
    )
    if start_step == 0:
        validator.validate(0)
    return validator


__all__ = ["TENSORBOARD_METRICS", "Validator", "make_validator", "score", "validation_protocol"]
