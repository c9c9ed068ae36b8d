"""The evaluation protocol: crops, depth range, scoring predicted depth against sparse ground
truth and, where it exists, dense truth."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kitbase.metrics import DEFAULT_METRIC_SET, DepthMetrics, MetricSet, depth_metrics, metric_set
from kitbase.protocol import (
    CROPS,
    DEFAULT_CROP,
    DEFAULT_TRUTH_RANGE,
    MAX_DEPTH_M,
    MIN_DEPTH_M,
    TRUTH_RANGES,
    WINDOW_CROP_FRACTIONS,
    check_depth_range,
    crop_mask,
    kb_mask,
)

__all__ = [
    "CROPS",
    "SCALINGS",
    "EvalSettings",
    "Fit",
    "Scaling",
    "beyond_lidar_region",
    "crop_mask",
    "evaluate_image",
    "evaluate_scaled",
    "format_table",
    "scored_mask",
    "scored_pixels",
]

# The SemiDepth paper's Table 1 (semi-supervised, 652 Eigen test frames, annotated maps, Garg crop, 80 m).
PAPER_IMAGES = 652  # the Eigen test frames with an annotated map, scored there
PAPER_TABLE1 = {
    "abs_rel": 0.078,
    "sq_rel": 0.417,
    "rmse": 3.464,
    "rmse_log": 0.126,
    "a1": 0.923,
    "a2": 0.984,
    "a3": 0.995,
}


@dataclass(frozen=True)
class EvalSettings:
    """The protocol's pixels: crop, depth range, which truth counts (the paper: Garg crop, truth
    within 1e-3..80 m; :mod:`kitbase.protocol`). Predictions are clamped to the depth range
    whatever ``truth_range`` says; ``positive`` scores every pixel with truth (monodepth2's
    ``eigen_benchmark``), ``depth_range`` only truth inside the range. ``kb_crop``: the input
    is cut to the KB window before inference (:func:`kitbase.protocol.kb_window`) and only the
    window's pixels are scored; the crop stays the full frame's (BTS's offline eval: the
    prediction pasted back into the frame, the rest filled with the minimum depth; the Garg crop
    lies inside the window at every KITTI size, so the two agree). AdaBins' ``evaluate.py`` and
    BTS-derived online evals take the Garg fractions of the window's shape instead: other
    pixels (:mod:`kitbase.protocol`)."""

    crop: str = DEFAULT_CROP
    min_depth: float = MIN_DEPTH_M
    max_depth: float = MAX_DEPTH_M
    truth_range: str = DEFAULT_TRUTH_RANGE
    kb_crop: bool = False

    def __post_init__(self) -> None:
        if self.crop not in CROPS:
            raise ValueError(f"crop: expected one of {CROPS}, got {self.crop!r}")
        if self.truth_range not in TRUTH_RANGES:
            raise ValueError(f"truth range: expected one of {TRUTH_RANGES}, got {self.truth_range!r}")
        check_depth_range(self.min_depth, self.max_depth)
        if self.crop in WINDOW_CROP_FRACTIONS and not self.kb_crop:
            raise ValueError(f"crop {self.crop!r} is of the KB window: it goes with the KB crop")

    def truth_words(self) -> str:
        """Which truth is scored, in a few words."""
        if self.truth_range == "positive":
            return "every pixel with truth"
        return f"truth within {self.min_depth:g}-{self.max_depth:g} m"


def scored_pixels(
    pred: np.ndarray, gt: np.ndarray, settings: EvalSettings, region: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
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
    if settings.kb_crop:
        mask &= kb_mask(*gt.shape)
    return mask & region if region is not None else mask


def evaluate_image(
    pred: np.ndarray, gt: np.ndarray, settings: EvalSettings, region: np.ndarray | None = None
) -> DepthMetrics:
    """Metrics of one predicted depth map against its ground truth, over :func:`scored_pixels`."""
    return depth_metrics(*scored_pixels(pred, gt, settings, region))


@dataclass(frozen=True)
class Scaling:
    """How a prediction is scaled before scoring.

    ``none``: metric predictions, as this project's networks make (the default); ``median``:
    each image's prediction times median(truth) / median(prediction) over its scored pixels
    (monodepth2's default, for monocular methods); ``fixed``: times ``factor`` (monodepth2's
    ``--eval_stereo`` uses 5.4 for its stereo models, trained with a 0.1-unit baseline);
    ``affine-inverse``: per image, the least-squares scale s and shift t of the prediction's
    inverse depth x to the truth's over the scored pixels (MiDaS's and Depth Anything's
    relative models), depth = 1 / (s x + t) where s x + t is at least 1 / max depth, else the
    max depth (MiDaS's disparity cap: an aligned inverse depth that is not positive, or below
    the cap, becomes the cap). The scale applies to the scored pixels before the clamp to the
    depth range, as there.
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

    @property
    def needs_truth(self) -> bool:
        """Whether each image's scale is taken from its truth (median, affine-inverse)."""
        return self.kind in ("median", AFFINE_INVERSE)

    def describe(self) -> dict:
        return {"scaling": self.kind, "scale_factor": self.factor}

    def words(self) -> str:
        """The scaling in a few words, for the printed protocol line."""
        return {
            "none": "no scaling",
            "median": "per-image median scaling",
            "fixed": f"scaled by {self.factor:g}",
            AFFINE_INVERSE: "per-image least-squares scale and shift of inverse depth",
        }[self.kind]


AFFINE_INVERSE = "affine-inverse"
SCALINGS = ("none", "median", "fixed", AFFINE_INVERSE)
# monodepth2's STEREO_SCALE_FACTOR: its stereo models' disparities to metres.
MONODEPTH2_STEREO_FACTOR = 5.4


@dataclass(frozen=True)
class Fit:
    """One image's scaling: ``scale`` (the median ratio, the factor, 1, or s of the inverse
    depth), ``shift`` (t, 1/m; 0 but for ``affine-inverse``), ``kind`` and, for
    ``affine-inverse``, ``nonpositive``: the scored pixels whose aligned inverse depth was not
    positive (set to the cap)."""

    kind: str
    scale: float
    shift: float = 0.0
    nonpositive: int = 0

    @property
    def degenerate(self) -> bool:
        """Whether no finite scale (and shift) was fitted: the image cannot be scaled."""
        return not (np.isfinite(self.scale) and np.isfinite(self.shift))

    def depth(self, pred: np.ndarray, max_depth: float) -> np.ndarray:
        """(...) depth of ``pred`` (metres, not clamped) under this fit, not clamped to the range
        (but for the affine fit's cap at ``max_depth``)."""
        if self.kind != AFFINE_INVERSE:
            return pred * self.scale
        with np.errstate(divide="ignore"):
            aligned = self.scale / pred + self.shift
        return 1.0 / np.maximum(aligned, 1.0 / max_depth)


def fit_scaling(pred: np.ndarray, gt: np.ndarray, scaling: Scaling, max_depth: float) -> Fit:
    """The scaling of one image from its scored pixels.

    Args:
        pred: (N,) predicted depth (m, not clamped, > 0) at the scored pixels.
        gt: (N,) their truth (m, > 0).
        scaling: the kind.
        max_depth: the cap of an affine fit's inverse depth (its 1 / max_depth).

    Returns:
        The :class:`Fit`; NaN scale (and shift) for a truth-taken scale with no pixel (or,
        affine, fewer than two pixels whose inverse depth is finite and positive, or all of
        theirs equal): :attr:`Fit.degenerate`. The affine fit uses those pixels alone (a
        depth of 0 or below, or not finite, has no inverse depth to fit).
    """
    if scaling.kind == "fixed":
        return Fit("fixed", scaling.factor)
    if scaling.kind == "none":
        return Fit("none", 1.0)
    if scaling.kind == "median":
        return Fit("median", float(np.median(gt) / np.median(pred)) if pred.size else float("nan"))
    with np.errstate(divide="ignore", invalid="ignore"):
        x, y = 1.0 / pred.astype(np.float64), 1.0 / gt.astype(np.float64)
    usable = np.isfinite(x) & (x > 0)
    x, y = x[usable], y[usable]
    if x.size < 2 or np.ptp(x) == 0:
        return Fit(AFFINE_INVERSE, float("nan"), float("nan"))
    design = np.stack([x, np.ones_like(x)], axis=1)
    (s, t), *_ = np.linalg.lstsq(design, y, rcond=None)
    return Fit(AFFINE_INVERSE, float(s), float(t), int(np.count_nonzero(s * x + t <= 0)))


def evaluate_scaled(
    pred: np.ndarray, gt: np.ndarray, settings: EvalSettings, scaling: Scaling
) -> tuple[DepthMetrics | None, Fit]:
    """Metrics of a prediction scaled by ``scaling`` over the scored pixels, and the fit used.

    Args:
        pred: (H, W) predicted depth at the truth's size, not clamped.
        gt: (H, W) truth, 0 = none.

    Returns:
        ``(metrics, fit)`` (:func:`fit_scaling`); metrics None when the fit is degenerate
        (:attr:`Fit.degenerate`: the image cannot be scaled, so it is not scored).
    """
    if pred.shape != gt.shape:
        raise ValueError(f"pred and gt: expected the same shape, got {pred.shape} and {gt.shape}")
    mask = scored_mask(gt, settings)
    p, g = pred[mask].astype(np.float64), gt[mask]
    fit = fit_scaling(p, g, scaling, settings.max_depth)
    if fit.degenerate:
        return None, fit
    return depth_metrics(np.clip(fit.depth(p, settings.max_depth), settings.min_depth, settings.max_depth), g), fit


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


def format_table(rows: dict[str, DepthMetrics], with_paper: bool = False, metrics: MetricSet | None = None) -> str:
    """The metrics of ``metrics`` (default: the paper's set) in its column order, one row per
    label; ``with_paper``: the paper's Table 1 row below (the caller's rule,
    :meth:`semidepth.evaluation.run.EvalReport.paper_comparable`; the paper's set only).

    Raises:
        ValueError: ``with_paper`` with another metric set.
    """
    metrics = metrics or metric_set(DEFAULT_METRIC_SET)
    width = max(10, *(len(k) + 2 for k in metrics.keys()))
    lines = [f"{'':<24}" + "".join(f"{k:>{width}}" for k in metrics.keys())]
    for label, m in rows.items():
        lines.append(f"{label:<24}" + "".join(f"{v:>{width}.4f}" for v in metrics.values(m).values()))
    if with_paper and metrics.name != DEFAULT_METRIC_SET:
        raise ValueError(f"the paper's Table 1 row holds the {DEFAULT_METRIC_SET} set, not {metrics.name}")
    if with_paper:
        lines.append(
            f"{'paper (Table 1, semi)':<24}" + "".join(f"{PAPER_TABLE1[k]:>{width}.3f}" for k in metrics.keys())
        )
    return "\n".join(lines)
