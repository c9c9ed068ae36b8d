"""The evaluation protocol: crops, depth range, scoring predicted depth against sparse ground
truth and, where it exists, dense truth."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kitbase.metrics import METRIC_NAMES, DepthMetrics, depth_metrics
from kitbase.protocol import CROPS, DEFAULT_CROP, MAX_DEPTH_M, MIN_DEPTH_M, check_depth_range, crop_mask

__all__ = ["CROPS", "EvalSettings", "beyond_lidar_region", "crop_mask", "evaluate_image", "format_table", "scored_pixels"]

PAPER_TABLE1 = {"abs_rel": 0.078, "sq_rel": 0.417, "rmse": 3.464, "rmse_log": 0.126, "a1": 0.923, "a2": 0.984, "a3": 0.995}


@dataclass(frozen=True)
class EvalSettings:
    """The protocol: crop, depth range (the paper: Garg crop, 80 m cap; :mod:`kitbase.protocol`)."""

    crop: str = DEFAULT_CROP
    min_depth: float = MIN_DEPTH_M
    max_depth: float = MAX_DEPTH_M

    def __post_init__(self) -> None:
        if self.crop not in CROPS:
            raise ValueError(f"crop: expected one of {CROPS}, got {self.crop!r}")
        check_depth_range(self.min_depth, self.max_depth)


def scored_pixels(pred: np.ndarray, gt: np.ndarray, settings: EvalSettings, region: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The pixels the protocol scores: (predicted, true) depth pairs.

    Args:
        pred: (H, W) predicted depth in metres, already at the ground truth's size.
        gt: (H, W) ground truth depth, 0 = none.
        region: optional (H, W) bool restricting the pixels further.

    Returns:
        (N,) prediction clamped to ``[min, max]`` and (N,) ``gt``, over the pixels with ``gt``
        in ``(min, max)`` within the crop (and region), in row-major order.
    """
    if pred.shape != gt.shape:
        raise ValueError(f"pred and gt: expected the same shape, got {pred.shape} and {gt.shape}")
    mask = (gt > settings.min_depth) & (gt < settings.max_depth) & crop_mask(*gt.shape, settings.crop)
    if region is not None:
        mask &= region
    return np.clip(pred[mask], settings.min_depth, settings.max_depth), gt[mask]


def evaluate_image(pred: np.ndarray, gt: np.ndarray, settings: EvalSettings, region: np.ndarray | None = None) -> DepthMetrics:
    """Metrics of one predicted depth map against its ground truth, over :func:`scored_pixels`."""
    return depth_metrics(*scored_pixels(pred, gt, settings, region))


def beyond_lidar_region(sparse: np.ndarray, halfwidth: int = 10) -> np.ndarray:
    """(H, W) bool: pixels above the LiDAR's coverage (the paper's Figure 1 argument).

    A pixel is beyond the LiDAR when it lies above the highest LiDAR target in the
    columns within ``halfwidth`` of it.
    """
    height, width = sparse.shape
    rows = np.where(sparse > 0, np.arange(height)[:, None], height)
    top = rows.min(axis=0)
    pad = np.pad(top, halfwidth, mode="edge")
    top = np.min(np.lib.stride_tricks.sliding_window_view(pad, 2 * halfwidth + 1), axis=1)
    return np.arange(height)[:, None] < top[None, :]


def format_table(rows: dict[str, DepthMetrics], with_paper: bool = True) -> str:
    """The metrics in the paper's column order, one row per label."""
    head = f"{'':<24}" + "".join(f"{n:>10}" for n in METRIC_NAMES)
    lines = [head]
    for label, m in rows.items():
        lines.append(f"{label:<24}" + "".join(f"{getattr(m, n):>10.4f}" for n in METRIC_NAMES))
    if with_paper:
        lines.append(f"{'paper (Table 1, semi)':<24}" + "".join(f"{PAPER_TABLE1[n]:>10.3f}" for n in METRIC_NAMES))
    return "\n".join(lines)
