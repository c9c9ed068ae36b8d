"""Per-pixel comparison of a projected raw LiDAR map with an annotated map.

Each raw point (a filled pixel of the z-buffered map) gets one class:

- ``AGREES``: an annotation exists and ``|raw - annotated| <= threshold * annotated``;
- ``FARTHER``: farther than that: an occlusion artifact, the LiDAR saw a surface the
  camera cannot see at that pixel;
- ``NEARER``: nearer than that;
- ``UNSUPPORTED``: no annotation at the pixel.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kittiprep.metrics import DepthMetrics, depth_metrics

EMPTY, AGREES, FARTHER, NEARER, UNSUPPORTED = 0, 1, 2, 3, 4
CLASS_NAMES = {AGREES: "agrees", FARTHER: "farther", NEARER: "nearer", UNSUPPORTED: "unsupported"}


def classify(raw: np.ndarray, annotated: np.ndarray, threshold: float = 0.05) -> np.ndarray:
    """Class of every pixel.

    Args:
        raw, annotated: (H, W) depth in metres, 0 = empty.
        threshold: relative tolerance.

    Returns:
        (H, W) uint8 class codes (``EMPTY`` where there is no raw point).
    """
    if raw.shape != annotated.shape:
        raise ValueError(f"raw and annotated maps: expected the same shape, got {raw.shape} and {annotated.shape}")
    if not threshold > 0:
        raise ValueError(f"threshold: expected > 0, got {threshold}")
    out = np.zeros(raw.shape, dtype=np.uint8)
    has_raw = raw > 0
    has_ann = annotated > 0
    both = has_raw & has_ann
    out[has_raw & ~has_ann] = UNSUPPORTED
    diff = raw - annotated
    tol = threshold * annotated
    out[both & (np.abs(diff) <= tol)] = AGREES
    out[both & (diff > tol)] = FARTHER
    out[both & (diff < -tol)] = NEARER
    return out


@dataclass(frozen=True)
class MapComparison:
    """Audit of one raw map against one annotated map.

    Attributes:
        n_points: raw points (filled pixels) within the depth range.
        n_overlap: of those, with an annotation at their pixel.
        counts: points per class name.
        metrics: Table 1 metrics of raw against annotated over the overlap.
    """

    n_points: int
    n_overlap: int
    counts: dict[str, int]
    metrics: DepthMetrics

    @property
    def overlap_fraction(self) -> float:
        return self.n_overlap / self.n_points if self.n_points else float("nan")

    @property
    def artifact_fraction(self) -> float:
        """Occlusion artifacts (``farther``) among the points that have an annotation."""
        return self.counts["farther"] / self.n_overlap if self.n_overlap else float("nan")


def compare_maps(raw: np.ndarray, annotated: np.ndarray, threshold: float = 0.05, min_depth: float = 1e-3, max_depth: float = 80.0) -> tuple[MapComparison, np.ndarray]:
    """Compare one raw map with its annotated map (both restricted to ``(min, max)`` depth).

    Returns:
        ``(comparison, classes)`` with the (H, W) class map of :func:`classify`.
    """
    in_range = lambda d: np.where((d > min_depth) & (d < max_depth), d, 0.0)  # noqa: E731
    raw, annotated = in_range(raw), in_range(annotated)
    classes = classify(raw, annotated, threshold)
    both = (raw > 0) & (annotated > 0)
    counts = {name: int(np.count_nonzero(classes == code)) for code, name in CLASS_NAMES.items()}
    comparison = MapComparison(
        n_points=int(np.count_nonzero(raw)),
        n_overlap=int(np.count_nonzero(both)),
        counts=counts,
        metrics=depth_metrics(raw[both], annotated[both]),
    )
    return comparison, classes
