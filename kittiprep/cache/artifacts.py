"""How many of a cache's targets are occlusion artifacts: raw LiDAR points that
``kittiprep audit-occlusions`` flags ``farther`` than the annotated map.

The audit classes points at the original resolution; a target pixel is an artifact when the
cache's value there is what its resize rule gives the map of flagged points alone, i.e. the
rule picked a flagged point (exact for ``nearest``; for ``zbuffer`` up to equal float32 depths).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from kitbase.errors import KittiFormatError
from kitbase.resize import check_target_resize, dense_inverse_depth, resize_sparse, sparse_inverse_depth
from kittiprep.agreement import FARTHER
from kittiprep.cache.file import open_cache
from kittiprep.cache.schema import VIEWS
from kittiprep.io.layout import COLOR_CAMS, VELODYNE_RAW, audit_folder, depth_maps
from kittiprep.io.stage_files import read_flags, read_projected


def artifact_pixels(target_rho: np.ndarray, raw_depth: np.ndarray, classes: np.ndarray, rule: str) -> np.ndarray:
    """(H, W) bool: the targets of (H, W) ``target_rho`` (1/m, 0 = none) that hold a point of the
    (H0, W0) raw map (m) whose audit ``classes`` are ``farther``, under resize ``rule``."""
    check_target_resize(rule)
    target_rho, raw_depth, classes = np.asarray(target_rho), np.asarray(raw_depth), np.asarray(classes)
    if target_rho.ndim != 2 or raw_depth.ndim != 2:
        raise ValueError(
            f"artifact_pixels: expected (H, W) and (H0, W0) maps, got {target_rho.shape} and {raw_depth.shape}"
        )
    if classes.shape != raw_depth.shape:
        raise ValueError(f"artifact_pixels: classes {classes.shape} and raw map {raw_depth.shape} differ in shape")
    flagged = np.where(classes == FARTHER, raw_depth, 0).astype(np.float32)
    small = resize_sparse(flagged, *target_rho.shape, rule)
    kept = (target_rho > 0) & (small > 0)
    # The same float as the cache's rho where the rule picked a flagged point.
    rho = dense_inverse_depth(*sparse_inverse_depth(small), *small.shape)
    return kept & (rho == target_rho.astype(np.float32))


@dataclass(frozen=True)
class ArtifactShare:
    """The artifacts among one cache's targets (both views), and the flagged share of the raw
    maps' points at the original resolution."""

    cache: str
    rule: str
    source: str
    samples: int
    targets: int
    artifacts: int
    raw_points: int
    flagged_points: int

    @property
    def share(self) -> float:
        return self.artifacts / self.targets if self.targets else 0.0

    @property
    def original_share(self) -> float:
        return self.flagged_points / self.raw_points if self.raw_points else 0.0


def cache_artifacts(cache_path: str | Path, projected: str | Path, audits: str | Path) -> ArtifactShare:
    """The audit's artifacts among a cache's targets, from the roots of the raw maps the audit
    classed and of its flags (KittiFormatError: missing or of another size)."""
    targets = artifacts = raw_points = flagged_points = 0
    with open_cache(cache_path) as cache:
        rule, source = cache.attrs.target_resize, cache.attrs.source
        height, width = cache.attrs.resolution
        for i, (_, drive, frame) in enumerate(cache.frame_ids()):
            h0, w0 = (int(x) for x in cache.read(i)["original_size"])
            raw_maps, flags = depth_maps(projected, drive, VELODYNE_RAW), audit_folder(audits, drive)
            for view, cam in zip(VIEWS, COLOR_CAMS):
                raw = read_projected(raw_maps, cam, frame, (w0, h0))
                classes = read_flags(flags, cam, frame, (w0, h0))
                if np.any((classes != 0) & ~(raw > 0)):
                    raise KittiFormatError(
                        flags.path(cam, frame), f"the flags class pixels without a point of {raw_maps.folder}"
                    )
                index, rho = cache.sparse(view, i)
                target = np.zeros(height * width, np.float32)
                target[index] = rho
                found = artifact_pixels(target.reshape(height, width), raw, classes, rule)
                targets += int(index.size)
                artifacts += int(np.count_nonzero(found))
                raw_points += int(np.count_nonzero(raw > 0))
                flagged_points += int(np.count_nonzero(classes == FARTHER))
        samples = len(cache)
    return ArtifactShare(str(cache_path), rule, str(source), samples, targets, artifacts, raw_points, flagged_points)
