"""How many of a cache's targets are occlusion artifacts: the share of target pixels whose
value is a raw LiDAR point that ``kittiprep audit-occlusions`` flags ``farther`` than the
annotated map (the LiDAR saw a surface the camera cannot; :mod:`kittiprep.agreement`).

The audit classes points at the original resolution; a cache holds its targets at its own
resolution, brought there by the cache's rule (:func:`kitbase.resize.resize_sparse`). Which
artifacts survive depends on that rule: the ``zbuffer`` rule keeps the nearest point of each
target pixel, so a background point that shows through a foreground object loses to it,
while ``nearest`` sampling keeps whatever point the sampled pixel holds. The measure is the
same for every source: a target pixel is an artifact when the cache's value there is the
value the same rule gives the map of flagged points alone, i.e. when the rule picked a
flagged point. With ``nearest`` that is exact; with ``zbuffer`` it is exact up to a flagged
and an unflagged point at the same float32 depth in one target pixel.

- ``raw``: the flagged points the rule keeps.
- ``audited``: none (the audit's points are removed before resizing).
- ``filtered``: those the annotation-free filter missed (its maps are the raw maps with
  the filter's pixels emptied, so the audit's classes of the raw maps apply to them).
- ``annotated``: none by construction (a flagged point differs from the annotated depth
  there by more than the audit's threshold).

Pure arithmetic in :func:`artifact_pixels`; :func:`cache_artifacts` reads the files.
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
    """Which of a cache map's target pixels hold a point the audit flags ``farther``.

    Args:
        target_rho: (H, W) the cache's inverse depth (1/m), 0 = no target.
        raw_depth: (H0, W0) the raw LiDAR map (m) the audit classed, 0 = no point.
        classes: (H0, W0) uint8 the audit's classes of ``raw_depth``'s points.
        rule: the cache's target resize (``zbuffer`` or ``nearest``).

    Returns:
        (H, W) bool: a target whose value is a flagged point's.

    Raises:
        ValueError: shapes that do not agree, or an unknown rule.
    """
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
    # The cache stores the resized map's rho as kitbase.resize.sparse_inverse_depth makes it;
    # the same function of the flagged map gives the same float where the rule picked that point.
    rho = dense_inverse_depth(*sparse_inverse_depth(small), *small.shape)
    return kept & (rho == target_rho.astype(np.float32))


@dataclass(frozen=True)
class ArtifactShare:
    """The artifacts among one cache's targets.

    Attributes:
        cache: the file; rule: its target resize; source: its target source.
        targets: target pixels (both views, every sample).
        artifacts: those holding a ``farther`` point (:func:`artifact_pixels`).
        raw_points, flagged_points: the raw maps' points at the original resolution and
            the audit's ``farther`` ones among them (the share before any resize).
    """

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
        """Artifacts per target pixel (0 without targets)."""
        return self.artifacts / self.targets if self.targets else 0.0

    @property
    def original_share(self) -> float:
        """Flagged per raw point at the original resolution."""
        return self.flagged_points / self.raw_points if self.raw_points else 0.0


def cache_artifacts(cache_path: str | Path, projected: str | Path, audits: str | Path) -> ArtifactShare:
    """Count the audit's artifacts among a cache's targets (see the module docstring).

    Args:
        cache_path: a finished cache.
        projected: the root of the raw maps the audit classed (``ROOT/<drive>/proj_depth/velodyne_raw``).
        audits: ``audit-occlusions --out``'s root (``ROOT/<drive>/proj_depth/occlusion_flags``).

    Raises:
        KittiFormatError: a sample's raw map or flags are missing or of another size.
    """
    targets = artifacts = raw_points = flagged_points = 0
    with open_cache(cache_path) as cache:
        rule, source = cache.attrs.target_resize, cache.attrs.source
        height, width = cache.attrs.resolution
        for i, (_, drive, frame) in enumerate(cache.frame_ids()):
            h0, w0 = (int(x) for x in cache.read(i)["original_size"])
            for view, cam in zip(VIEWS, COLOR_CAMS):
                raw = read_projected(depth_maps(projected, drive, VELODYNE_RAW), cam, frame, (w0, h0))
                classes = read_flags(audit_folder(audits, drive), cam, frame, (w0, h0))
                if np.any((classes != 0) & ~(raw > 0)):
                    raise KittiFormatError(
                        audit_folder(audits, drive).path(cam, frame),
                        f"the flags class pixels without a point of {depth_maps(projected, drive, VELODYNE_RAW).folder}",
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
