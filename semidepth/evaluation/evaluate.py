"""The evaluation protocol: crops, depth range, scoring predicted depth against sparse ground
truth and, where it exists, dense truth."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kitbase.metrics import METRIC_NAMES, DepthMetrics, depth_metrics
from kitbase.protocol import CROPS, DEFAULT_CROP, DEFAULT_TRUTH_RANGE, MAX_DEPTH_M, MIN_DEPTH_M, TRUTH_RANGES, check_depth_range, crop_mask

__all__ = ["CROPS", "SCALINGS", "EvalSettings", "Scaling", "beyond_lidar_region", "crop_mask", "evaluate_image", "evaluate_scaled",
           "format_table", "scored_mask", "scored_pixels"]

# The SemiDepth paper's Table 1 (semi-supervised, 652 Eigen test frames, annotated maps, Garg crop, 80 m).
PAPER_TABLE1 = {"abs_rel": 0.078, "sq_rel": 0.417, "rmse": 3.464, "rmse_log": 0.126, "a1": 0.923, "a2": 0.984, "a3": 0.995}


@dataclass(frozen=True)
class EvalSettings:
    """The protocol's pixels: crop, depth range, which truth counts (the paper: Garg crop, truth
    within 1e-3..80 m; :mod:`kitbase.protocol`). Predictions are clamped to the depth range
    whatever ``truth_range`` says; ``positive`` scores every pixel with truth (monodepth2's
    ``eigen_benchmark``), ``depth_range`` only truth inside the range."""

    crop: str = DEFAULT_CROP
    min_depth: float = MIN_DEPTH_M
    max_depth: float = MAX_DEPTH_M
    truth_range: str = DEFAULT_TRUTH_RANGE

    def __post_init__(self) -> None:
        if self.crop not in CROPS:
            raise ValueError(f"crop: expected one of {CROPS}, got {self.crop!r}")
        if self.truth_range not in TRUTH_RANGES:
            raise ValueError(f"truth range: expected one of {TRUTH_RANGES}, got {self.truth_range!r}")
        check_depth_range(self.min_depth, self.max_depth)

    def truth_words(self) -> str:
        """Which truth is scored, in a few words."""
        if self.truth_range == "positive":
            return "every pixel with truth"
        return f"truth within {self.min_depth:g}-{self.max_depth:g} m"


def scored_pixels(pred: np.ndarray, gt: np.ndarray, settings: EvalSettings, region: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The pixels the protocol scores: (predicted, true) depth pairs.

    Args:
        pred: (H, W) predicted depth in metres, already at the ground truth's size.
        gt: (H, W) ground truth depth, 0 = none.
        region: optional (H, W) bool restricting the pixels further.

    Returns:
        (N,) prediction clamped to ``[min, max]`` and (N,) ``gt``, over :func:`scored_mask`'s
        pixels, in row-major order.
    """
    if pred.shape != gt.shape:
        raise ValueError(f"pred and gt: expected the same shape, got {pred.shape} and {gt.shape}")
    mask = scored_mask(gt, settings, region)
    return np.clip(pred[mask], settings.min_depth, settings.max_depth), gt[mask]


def scored_mask(gt: np.ndarray, settings: EvalSettings, region: np.ndarray | None = None) -> np.ndarray:
    """(H, W) bool: the pixels with truth in ``(min, max)`` (``truth_range`` ``positive``: with
    truth > 0) within the crop (and ``region``)."""
    if settings.truth_range == "positive":
        valid = gt > 0
    else:
        valid = (gt > settings.min_depth) & (gt < settings.max_depth)
    mask = valid & crop_mask(*gt.shape, settings.crop)
    return mask & region if region is not None else mask


def evaluate_image(pred: np.ndarray, gt: np.ndarray, settings: EvalSettings, region: np.ndarray | None = None) -> DepthMetrics:
    """Metrics of one predicted depth map against its ground truth, over :func:`scored_pixels`."""
    return depth_metrics(*scored_pixels(pred, gt, settings, region))


@dataclass(frozen=True)
class Scaling:
    """How a prediction is scaled before scoring (monodepth2's choices).

    ``none``: metric predictions, as this project's networks make (the default); ``median``:
    each image's prediction times median(truth) / median(prediction) over its scored pixels
    (monodepth2's default, for monocular methods); ``fixed``: times ``factor`` (monodepth2's
    ``--eval_stereo`` uses 5.4 for its stereo models, trained with a 0.1-unit baseline). The
    scale applies to the scored pixels before the clamp to the depth range, as there.
    """

    kind: str = "none"
    factor: float = 1.0

    def __post_init__(self) -> None:
        if self.kind not in SCALINGS:
            raise ValueError(f"scaling: expected one of {SCALINGS}, got {self.kind!r}")
        if not (np.isfinite(self.factor) and self.factor > 0):
            raise ValueError(f"scale factor: expected a positive number, got {self.factor!r}")
        if self.kind != "fixed" and self.factor != 1.0:
            raise ValueError(f"scale factor {self.factor} given with scaling {self.kind!r}: it applies to 'fixed' only")

    def describe(self) -> dict:
        return {"scaling": self.kind, "scale_factor": self.factor}


SCALINGS = ("none", "median", "fixed")
# monodepth2's STEREO_SCALE_FACTOR: its stereo models' disparities to metres.
MONODEPTH2_STEREO_FACTOR = 5.4


def evaluate_scaled(pred: np.ndarray, gt: np.ndarray, settings: EvalSettings, scaling: Scaling) -> tuple[DepthMetrics, float]:
    """Metrics of a prediction scaled by ``scaling`` over the scored pixels, and the factor used.

    Args:
        pred: (H, W) predicted depth at the truth's size, not clamped.
        gt: (H, W) truth, 0 = none.

    Returns:
        ``(metrics, ratio)``: ``ratio`` is the median ratio (``median``; NaN for an image with
        no scored pixel), the factor (``fixed``) or 1 (``none``).
    """
    if pred.shape != gt.shape:
        raise ValueError(f"pred and gt: expected the same shape, got {pred.shape} and {gt.shape}")
    mask = scored_mask(gt, settings)
    p, g = pred[mask].astype(np.float64), gt[mask]
    if scaling.kind == "fixed":
        ratio = scaling.factor
    elif scaling.kind == "median":
        ratio = float(np.median(g) / np.median(p)) if p.size else float("nan")
    else:
        ratio = 1.0
    return depth_metrics(np.clip(p * ratio, settings.min_depth, settings.max_depth), g), ratio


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
