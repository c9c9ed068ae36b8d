"""Per-pixel agreement of a projected raw LiDAR map with an annotated map.

The audit (``kittiprep audit-occlusions``) writes these classes as its occlusion flags; the
cache's ``audited`` source drops the ``FARTHER`` ones. Each raw point (a filled pixel within the
depth range) gets a uint8 code: ``AGREES`` (``|raw - annotated| <= threshold * annotated``),
``FARTHER`` (an occlusion artifact: the LiDAR saw a surface the camera cannot see there),
``NEARER``, ``UNSUPPORTED`` (no annotation); ``EMPTY`` (0) is a pixel without a raw point.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kitbase.metrics import DepthMetrics, depth_metrics
from kitbase.protocol import MAX_DEPTH_M as MAX_DEPTH
from kitbase.protocol import MIN_DEPTH_M as MIN_DEPTH

EMPTY, AGREES, FARTHER, NEARER, UNSUPPORTED = 0, 1, 2, 3, 4
CLASS_NAMES = {AGREES: "agrees", FARTHER: "farther", NEARER: "nearer", UNSUPPORTED: "unsupported"}
CODES = {"0": "no raw point (within the depth range)", "1": "agrees", "2": "farther = occlusion artifact"}
CODES |= {"3": "nearer", "4": "unsupported (no annotation)"}
THRESHOLD = 0.05  # the depth range is the evaluation protocol's (kitbase.protocol)


def classify(raw: np.ndarray, annotated: np.ndarray, threshold: float = THRESHOLD) -> np.ndarray:
    """(H, W) uint8 class of every pixel of (H, W) depth maps in metres (0 = empty), no depth range."""
    return compare_maps(raw, annotated, threshold, 0.0, np.inf)[1]


@dataclass(frozen=True)
class MapComparison:
    """One raw map against its annotated map: ``n_points`` raw points within the depth range,
    ``n_overlap`` of them with an annotation, ``counts`` per class name, ``metrics`` (Table 1) over the overlap."""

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
    """``(comparison, (H, W) classes)`` of one raw map and its annotated map, both restricted to
    ``(min, max)`` depth. Works on the raw map's filled pixels only (a few percent of the image)."""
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
    comparison = MapComparison(int(idx.size), int(np.count_nonzero(both)), counts, depth_metrics(r[both], a[both]))
    return comparison, classes.reshape(raw.shape)
