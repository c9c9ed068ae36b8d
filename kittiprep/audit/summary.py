"""The audit's results: one entry per frame, camera and motion compensation; the drive summary."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from kitbase.metrics import METRIC_NAMES, DepthMetrics

DISTANCE_EDGES = (0.0, 5.0, 10.0, 15.0, 20.0, 30.0, 40.0, 60.0, 80.0)


def distance_bins(max_depth: float) -> np.ndarray:
    """Bin edges (m) of the artifacts by annotated depth: ``DISTANCE_EDGES`` below ``max_depth``, then
    ``max_depth``; ValueError unless it is above the first edge."""
    if not max_depth > DISTANCE_EDGES[0]:
        raise ValueError(f"max_depth: expected above {DISTANCE_EDGES[0]}, got {max_depth!r}")
    return np.array([e for e in DISTANCE_EDGES if e < max_depth] + [float(max_depth)], dtype=np.float64)


@dataclass(frozen=True)
class FrameEntry:
    """One row of the report."""

    frame: int
    cam: int
    deskew: bool | None
    n_points: int
    n_overlap: int
    overlap_fraction: float
    metrics: DepthMetrics
    artifact_fraction: float
    counts: dict[str, int]
    overlap_by_distance: tuple[int, ...]
    artifacts_by_distance: tuple[int, ...]

    def row(self) -> dict:
        row = {k: getattr(self, k) for k in ("frame", "cam", "deskew", "n_points", "n_overlap", "overlap_fraction")}
        row |= self.metrics.as_dict() | {"artifact_fraction": self.artifact_fraction}
        return row | {f"n_{k}": v for k, v in self.counts.items()}


@dataclass(frozen=True)
class AuditResult:
    entries: list[FrameEntry]
    frames_without_annotation: dict[int, list[int]]  # per camera
    deskew_variants: tuple[bool | None, ...]
    seconds: float
    skipped: dict[int, str] = field(default_factory=dict)  # annotated frames left out: frame -> missing input
    notice: str = ""  # the drive's notice (no usable OXTS)


def summarize(entries: list[FrameEntry]) -> dict:
    """Drive summary per (camera, deskew): metrics averaged per frame; fractions pooled."""
    groups: dict[tuple, list[FrameEntry]] = {}
    for e in entries:
        groups.setdefault((e.cam, e.deskew), []).append(e)
    out = []
    for (cam, deskew), group in sorted(groups.items(), key=lambda kv: (kv[0][0], str(kv[0][1]))):
        n_points = sum(e.n_points for e in group)
        n_overlap = sum(e.n_overlap for e in group)
        n_far = sum(e.counts["farther"] for e in group)
        row = {"frame": "all", "cam": cam, "deskew": deskew, "frames": len(group), "n_points": n_points}
        row["overlap_fraction"] = n_overlap / n_points if n_points else float("nan")
        row |= DepthMetrics.mean([e.metrics for e in group]).as_dict()
        out.append(row | {"artifact_fraction": n_far / n_overlap if n_overlap else float("nan")})
    return {"groups": out, "metric_names": list(METRIC_NAMES)}
