"""The standard depth metrics (Eigen et al.; as in the SemiDepth paper's Table 1).

All take matched arrays of predicted and ground-truth depths (metres) over the pixels
to score; averaging over images is the caller's business (per image, then the mean).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

METRIC_NAMES = ("abs_rel", "sq_rel", "rmse", "rmse_log", "a1", "a2", "a3")


@dataclass(frozen=True)
class DepthMetrics:
    """Abs Rel, Sq Rel, RMSE (m), RMSE log, and the fractions with max(p/g, g/p) < 1.25^k."""

    abs_rel: float
    sq_rel: float
    rmse: float
    rmse_log: float
    a1: float
    a2: float
    a3: float

    def as_dict(self) -> dict[str, float]:
        return asdict(self)

    @classmethod
    def mean(cls, items: list["DepthMetrics"]) -> "DepthMetrics":
        """Mean over images (NaN entries, from images with no pixel, are ignored)."""
        values = np.array([[getattr(m, k) for k in METRIC_NAMES] for m in items], dtype=np.float64)
        if values.size == 0:
            return cls(*([float("nan")] * len(METRIC_NAMES)))
        with np.errstate(invalid="ignore"):
            return cls(*(float(v) for v in np.nanmean(values, axis=0)))


def depth_metrics(pred: np.ndarray, gt: np.ndarray) -> DepthMetrics:
    """Metrics of ``pred`` against ``gt``.

    Args:
        pred, gt: (N,) positive depths in metres at the same pixels.

    Returns:
        :class:`DepthMetrics`; all NaN when N = 0.
    """
    pred = np.asarray(pred, dtype=np.float64).ravel()
    gt = np.asarray(gt, dtype=np.float64).ravel()
    if pred.shape != gt.shape:
        raise ValueError(f"pred and gt: expected the same shape, got {pred.shape} and {gt.shape}")
    if pred.size == 0:
        return DepthMetrics(*([float("nan")] * len(METRIC_NAMES)))
    if not (np.all(pred > 0) and np.all(gt > 0)):
        raise ValueError("pred and gt: expected positive depths")
    ratio = np.maximum(pred / gt, gt / pred)
    diff = pred - gt
    return DepthMetrics(
        abs_rel=float(np.mean(np.abs(diff) / gt)),
        sq_rel=float(np.mean(diff**2 / gt)),
        rmse=float(np.sqrt(np.mean(diff**2))),
        rmse_log=float(np.sqrt(np.mean((np.log(pred) - np.log(gt)) ** 2))),
        a1=float(np.mean(ratio < 1.25)),
        a2=float(np.mean(ratio < 1.25**2)),
        a3=float(np.mean(ratio < 1.25**3)),
    )
