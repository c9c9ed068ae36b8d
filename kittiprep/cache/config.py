"""Configuration of ``kittiprep cache``: what to cache, from where, at which size."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from kittiprep.geometry.occlusion import DEFAULT_KERNEL, DEFAULT_RELATIVE, DEFAULT_THRESHOLD, scan_filter_meta
from kittiprep.cache.resize import TARGET_RESIZES
from kittiprep.project.frame import VELOCITY_MODELS

SOURCES = ("annotated", "raw", "filtered")
OCCLUSION_METHODS = ("scan", "window")
MAX_SIDE = 4096
# Points nearer than this are dropped by the projection (kittiprep.geometry.projection).
MIN_DEPTH = 0.1


@dataclass(frozen=True)
class CacheConfig:
    """What ``kittiprep cache`` builds.

    Attributes:
        raw: KITTI raw root (``RAW/<date>/<date>_drive_<NNNN>_sync/``, calibration in ``RAW/<date>/``).
        out: the cache file to write (``.h5``).
        annotated: depth-benchmark root with ``{train,val}/<drive>/proj_depth/groundtruth/``;
            required for the ``annotated`` source.
        split: a split file (monodepth2 lines or the SemiDepth 4-column lists), or None.
        drives: drive folder names (``2011_09_26_drive_0001_sync``) to cache whole; empty with
            no split = every drive under ``raw``.
        source: ``annotated`` (KITTI's annotated maps), ``raw`` (projected raw LiDAR) or
            ``filtered`` (raw minus the points the occlusion filter flags).
        height, width: cache resolution in pixels.
        target_resize: how sparse maps reach that resolution: ``zbuffer`` (every source
            point kept, nearest per pixel) or ``nearest`` (nearest-neighbour sampling, the
            released SemiDepth code's); see :mod:`kittiprep.cache.resize`.
        jobs: worker processes (0 = all cores).
        overwrite: replace an existing cache file.
        deskew: motion-compensate raw scans (None = where OXTS data exists); raw/filtered only.
        velocity_model: OXTS velocity model of the motion compensation (see ``sweep_motion``).
        occlusion_method: the ``filtered`` source's filter: ``scan`` (the default of
            ``kittiprep project --filter-occlusions``: camera rays cast against the scan's own
            surface, :func:`~kittiprep.geometry.occlusion.filter_occluded_scan_maps`) or
            ``window`` (map only, :func:`~kittiprep.geometry.occlusion.filter_occluded`).
        occlusion_kernel, occlusion_threshold, occlusion_relative: the ``window`` method's
            parameters (its defaults).
    """

    raw: Path
    out: Path
    annotated: Path | None = None
    split: Path | None = None
    drives: tuple[str, ...] = ()
    source: str = "annotated"
    height: int = 256
    width: int = 512
    target_resize: str = "zbuffer"
    jobs: int = 0
    overwrite: bool = False
    deskew: bool | None = None
    velocity_model: str = "forward"
    occlusion_method: str = "scan"
    occlusion_kernel: int = DEFAULT_KERNEL
    occlusion_threshold: float = DEFAULT_THRESHOLD
    occlusion_relative: float = DEFAULT_RELATIVE

    def __post_init__(self) -> None:
        object.__setattr__(self, "raw", Path(self.raw))
        object.__setattr__(self, "out", Path(self.out))
        if self.annotated is not None:
            object.__setattr__(self, "annotated", Path(self.annotated))
        if self.split is not None:
            object.__setattr__(self, "split", Path(self.split))
        object.__setattr__(self, "drives", tuple(str(d) for d in self.drives))
        if self.source not in SOURCES:
            raise ValueError(f"source: expected one of {SOURCES}, got {self.source!r}")
        if self.source == "annotated" and self.annotated is None:
            raise ValueError("source 'annotated' needs the annotated maps' root (--annotated ANNOT_ROOT)")
        if self.split is not None and self.drives:
            raise ValueError("give either a split file or a list of drives, not both")
        for name in ("height", "width"):
            value = getattr(self, name)
            if not isinstance(value, int) or not 1 <= value <= MAX_SIDE:
                raise ValueError(f"{name}: expected an integer in 1..{MAX_SIDE}, got {value!r}")
        if self.target_resize not in TARGET_RESIZES:
            raise ValueError(f"target_resize: expected one of {TARGET_RESIZES}, got {self.target_resize!r}")
        if self.jobs < 0:
            raise ValueError(f"jobs: expected 0 (all cores) or a positive count, got {self.jobs}")
        if self.velocity_model not in VELOCITY_MODELS:
            raise ValueError(f"velocity_model: expected one of {VELOCITY_MODELS}, got {self.velocity_model!r}")
        if self.occlusion_method not in OCCLUSION_METHODS:
            raise ValueError(f"occlusion_method: expected one of {OCCLUSION_METHODS}, got {self.occlusion_method!r}")
        if self.occlusion_kernel < 1 or self.occlusion_kernel % 2 == 0:
            raise ValueError(f"occlusion_kernel: expected an odd size >= 1, got {self.occlusion_kernel}")
        if self.occlusion_threshold < 0 or self.occlusion_relative < 0:
            raise ValueError("occlusion_threshold and occlusion_relative must be >= 0")
        if self.out.name.endswith(".partial"):
            raise ValueError(f"out: names ending in .partial are the builder's temporary files, got {str(self.out)!r}")

    @property
    def n_jobs(self) -> int:
        return self.jobs or os.cpu_count() or 1

    @property
    def uses_lidar(self) -> bool:
        return self.source in ("raw", "filtered")

    def occlusion_filter(self) -> dict:
        """The ``filtered`` source's filter and its parameters (JSON-ready)."""
        if self.occlusion_method == "scan":
            return scan_filter_meta()
        return {"method": "window", "kernel": self.occlusion_kernel, "threshold": self.occlusion_threshold,
                "relative": self.occlusion_relative}

    def content(self) -> dict:
        """The settings that decide the bytes of the datasets (no paths, no job count)."""
        content = {"source": self.source, "height": self.height, "width": self.width, "target_resize": self.target_resize}
        if self.uses_lidar:
            content.update(deskew=self.deskew, velocity_model=self.velocity_model, min_depth=MIN_DEPTH)
        if self.source == "filtered":
            content["occlusion_filter"] = self.occlusion_filter()
        return content

    def resolved(self) -> dict:
        """The full configuration with absolute paths and the job count resolved (JSON-ready)."""
        def path(p: Path | None) -> str | None:
            return None if p is None else str(p.resolve())
        return {
            "raw": path(self.raw), "out": path(self.out), "annotated": path(self.annotated), "split": path(self.split),
            "drives": list(self.drives), "jobs": self.n_jobs, "overwrite": self.overwrite,
            "deskew": self.deskew, "velocity_model": self.velocity_model,
            "occlusion_filter": self.occlusion_filter(),
            **self.content(),
        }
