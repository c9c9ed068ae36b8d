"""Per-pixel agreement of a projected raw LiDAR map with an annotated map.

The audit (``kittiprep audit-occlusions``) writes these classes as its occlusion flags
and the cache's ``audited`` source drops the ``FARTHER`` ones. Each raw point (a filled
pixel of the z-buffered map within the depth range) gets one class, stored as a uint8 code:

- ``AGREES``: an annotation exists and ``|raw - annotated| <= threshold * annotated``;
- ``FARTHER``: farther than that: an occlusion artifact, the LiDAR saw a surface the
  camera cannot see at that pixel;
- ``NEARER``: nearer than that;
- ``UNSUPPORTED``: no annotation at the pixel;

and ``EMPTY`` (0) is a pixel without a raw point in the depth range.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kitbase.metrics import DepthMetrics, depth_metrics
from kitbase.protocol import MAX_DEPTH_M as MAX_DEPTH
from kitbase.protocol import MIN_DEPTH_M as MIN_DEPTH

EMPTY, AGREES, FARTHER, NEARER, UNSUPPORTED = 0, 1, 2, 3, 4
CLASS_NAMES = {AGREES: "agrees", FARTHER: "farther", NEARER: "nearer", UNSUPPORTED: "unsupported"}
CODES = {
    "0": "no raw point (within the depth range)",
    "1": "agrees",
    "2": "farther = occlusion artifact",
    "3": "nearer",
    "4": "unsupported (no annotation)",
}
# Defaults of the comparison (the depth range is the evaluation protocol's: kitbase.protocol).
THRESHOLD = 0.05


def classify(raw: np.ndarray, annotated: np.ndarray, threshold: float = THRESHOLD) -> np.ndarray:
    """Class of every pixel (no depth range).

    Args:
        raw, annotated: (H, W) depth in metres, 0 = empty.
        threshold: relative tolerance.

    Returns:
        (H, W) uint8 class codes (``EMPTY`` where there is no raw point).
    """
    return compare_maps(raw, annotated, threshold, 0.0, np.inf)[1]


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


def compare_maps(
    raw: np.ndarray,
    annotated: np.ndarray,
    threshold: float = THRESHOLD,
    min_depth: float = MIN_DEPTH,
    max_depth: float = MAX_DEPTH,
) -> tuple[MapComparison, np.ndarray]:
    """Compare one raw map with its annotated map (both restricted to ``(min, max)`` depth).

    Works on the raw map's filled pixels only (a few percent of the image).

    Returns:
        ``(comparison, classes)`` with the (H, W) class map of :func:`classify`.
    """
    if raw.shape != annotated.shape:
        raise ValueError(f"raw and annotated maps: expected the same shape, got {raw.shape} and {annotated.shape}")
    if not threshold > 0:
        raise ValueError(f"threshold: expected > 0, got {threshold}")
    flat_raw, flat_ann = raw.ravel(), annotated.ravel()
    idx = np.flatnonzero((flat_raw > min_depth) & (flat_raw < max_depth))
    r, a = flat_raw[idx].astype(np.float64), flat_ann[idx].astype(np.float64)
    a = np.where((a > min_depth) & (a < max_depth), a, 0.0)
    codes = np.full(idx.size, UNSUPPORTED, dtype=np.uint8)
    both = a > 0
    diff, tol = r - a, threshold * a
    codes[both & (np.abs(diff) <= tol)] = AGREES
    codes[both & (diff > tol)] = FARTHER
    codes[both & (diff < -tol)] = NEARER
    classes = np.zeros(raw.size, dtype=np.uint8)
    classes[idx] = codes
    counts = {name: int(np.count_nonzero(codes == code)) for code, name in CLASS_NAMES.items()}
    comparison = MapComparison(
        n_points=int(idx.size),
        n_overlap=int(np.count_nonzero(both)),
        counts=counts,
        metrics=depth_metrics(r[both], a[both]),
    )
    return comparison, classes.reshape(raw.shape)
