"""Configuration of ``kittiprep project``."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from kittiprep.project.frame import VELOCITY_MODELS

FORMATS = ("png", "npz")


@dataclass(frozen=True)
class ProjectConfig:
    """What to project and where.

    Attributes:
        drive: ``RAW/<date>/<date>_drive_<NNNN>_sync``.
        out: output root; maps go to ``out/<drive>/proj_depth/velodyne_raw/image_0X/``.
        cams: rectified cameras to project into.
        deskew: motion-compensate (None = where OXTS data exists).
        velocity_model: ``forward`` (default) or ``full``, see :func:`sweep_motion`.
        jobs: worker processes (0 = all cores).
        format: ``png`` (uint16, depth * 256) or ``npz`` (float32).
        overwrite: redo frames whose outputs exist.
        skip_bad: record bad frames and go on instead of stopping.
        filter_occlusions: drop the points the annotation-free occlusion filter flags
            (:func:`kittiprep.geometry.occlusion.filter_occluded_scan_maps`, its defaults).
        kind: output folder under ``proj_depth`` (None: ``velodyne_raw``, or
            ``velodyne_filtered`` when filtering).
    """

    drive: Path
    out: Path
    cams: tuple[int, ...] = (2, 3)
    deskew: bool | None = None
    velocity_model: str = "forward"
    jobs: int = 0
    format: str = "png"
    overwrite: bool = False
    skip_bad: bool = False
    filter_occlusions: bool = False
    kind: str | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "drive", Path(self.drive))
        object.__setattr__(self, "out", Path(self.out))
        object.__setattr__(self, "cams", tuple(int(c) for c in self.cams))
        if not self.cams or any(c not in (0, 1, 2, 3) for c in self.cams) or len(set(self.cams)) != len(self.cams):
            raise ValueError(f"cams: expected distinct camera indices from 0-3, got {self.cams}")
        if self.format not in FORMATS:
            raise ValueError(f"format: expected one of {FORMATS}, got {self.format!r}")
        if self.velocity_model not in VELOCITY_MODELS:
            raise ValueError(f"velocity_model: expected one of {VELOCITY_MODELS}, got {self.velocity_model!r}")
        if self.jobs < 0:
            raise ValueError(f"jobs: expected 0 (all cores) or a positive count, got {self.jobs}")
        if self.kind is None:
            object.__setattr__(self, "kind", "velodyne_filtered" if self.filter_occlusions else "velodyne_raw")

    @property
    def n_jobs(self) -> int:
        return self.jobs or os.cpu_count() or 1
