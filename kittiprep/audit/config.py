"""Configuration of ``kittiprep audit-occlusions``."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from kitbase.options import option
from kittiprep.agreement import MAX_DEPTH, MIN_DEPTH, THRESHOLD
from kittiprep.io.layout import COLOR_CAMS, image_ext_option
from kittiprep.lidar_maps import ProjectionSpec
from kittiprep.stage_runner import StageConfig, jobs_option


@dataclass(frozen=True)
class AuditConfig(StageConfig):
    """What to audit (the fields' help says what each is). ``projection``: how to project here
    (deskew None: with and without motion compensation, the flags from the compensated maps where
    OXTS exists); with ``projected``, what the maps' ``meta.json`` must agree with."""

    drive: Path = option(help="RAW/<date>/<date>_drive_<NNNN>_sync")
    annotated: Path = option(help="annotated root with {train,val}/<drive>/proj_depth/groundtruth")
    out: Path = option(
        help="root of the audits, created if missing (one for every drive): the drive's flags and report go to "
        "OUT/<drive>/proj_depth/occlusion_flags/; `cache --flags OUT` reads them"
    )
    cams: tuple[int, ...] = option(COLOR_CAMS, help=f"cameras to audit (default {' '.join(map(str, COLOR_CAMS))})")
    projected: Path | None = option(
        None,
        help="projected maps' root: `kittiprep project` output or KITTI's data_depth_velodyne (default: project "
        "here, with and without deskew)",
    )
    threshold: float = option(THRESHOLD, help=f"relative tolerance of agreement (default {THRESHOLD})")
    min_depth: float = MIN_DEPTH
    max_depth: float = option(MAX_DEPTH, help=f"farthest depth scored, in metres (default {MAX_DEPTH})")
    figures: int = option(3, help="frames with an overlay picture (default 3)")
    image_ext: str = image_ext_option()
    jobs: int = jobs_option()
    overwrite: bool = option(False, switch=True, help="replace the drive's existing audit folder")
    projection: ProjectionSpec = ProjectionSpec()  # its own flags: kittiprep.commands.common.add_projection_options

    def __post_init__(self) -> None:
        for name in ("drive", "annotated", "out"):
            object.__setattr__(self, name, Path(getattr(self, name)))
        if self.projected is not None:
            object.__setattr__(self, "projected", Path(self.projected))
        object.__setattr__(self, "cams", tuple(int(c) for c in self.cams))
        if not self.cams or any(c not in COLOR_CAMS for c in self.cams) or len(set(self.cams)) != len(self.cams):
            raise ValueError(f"cams: expected distinct colour cameras (2, 3), got {self.cams}")
        if not 0 < self.threshold < 1:
            raise ValueError(f"threshold: expected a relative tolerance in (0, 1), got {self.threshold}")
        if not 0 <= self.min_depth < self.max_depth:
            raise ValueError(f"depth range: expected 0 <= min < max, got {self.min_depth} .. {self.max_depth}")
        if self.figures < 0 or self.jobs < 0:
            raise ValueError(f"figures and jobs: expected non-negative, got {self.figures} and {self.jobs}")
        self.check_stage()
