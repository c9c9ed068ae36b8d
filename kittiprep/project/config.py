"""Configuration of ``kittiprep project``."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from kitbase.errors import check_choice
from kitbase.options import option
from kittiprep.io.layout import COLOR_CAMS, VELODYNE_FILTERED, VELODYNE_RAW, image_ext_option
from kittiprep.io.stage_files import MAP_FORMATS as FORMATS
from kittiprep.lidar_maps import ProjectionSpec
from kittiprep.stage_runner import StageConfig, jobs_option


@dataclass(frozen=True)
class ProjectConfig(StageConfig):
    """What to project and where (each field's ``help`` says what it is). ``kind``: the folder under
    ``proj_depth`` (None: ``velodyne_raw``, or ``velodyne_filtered`` with an occlusion filter)."""

    drive: Path = option(help="RAW/<date>/<date>_drive_<NNNN>_sync")
    out: Path = option(help="output root, created if missing (gets <drive>/proj_depth/velodyne_raw/image_0X/)")
    cams: tuple[int, ...] = option(
        COLOR_CAMS, help=f"rectified cameras to project into (default {' '.join(map(str, COLOR_CAMS))})"
    )
    image_ext: str = image_ext_option()
    jobs: int = jobs_option()
    format: str = option("png", choices=FORMATS, help="png: uint16, depth x 256 (KITTI's); npz: float32 (default png)")
    overwrite: bool = option(False, switch=True, help="redo frames whose outputs exist")
    skip_bad: bool = option(
        False,
        switch=True,
        help="record malformed frames in the summary and go on (missing inputs are always skipped and listed)",
    )
    projection: ProjectionSpec = ProjectionSpec()  # its own flags: kittiprep.commands.common.add_projection_options
    kind: str | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "drive", Path(self.drive))
        object.__setattr__(self, "out", Path(self.out))
        object.__setattr__(self, "cams", tuple(int(c) for c in self.cams))
        if not self.cams or any(c not in (0, 1, 2, 3) for c in self.cams) or len(set(self.cams)) != len(self.cams):
            raise ValueError(f"cams: expected distinct camera indices from 0-3, got {self.cams}")
        check_choice("format", self.format, FORMATS)
        self.check_stage()
        if self.kind is None:
            kind = VELODYNE_RAW if self.projection.occlusion_method is None else VELODYNE_FILTERED
            object.__setattr__(self, "kind", kind)
