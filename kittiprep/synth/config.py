"""Configuration of ``kittiprep synth``."""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

from kitbase.console import positive_int
from kitbase.errors import check_choice
from kitbase.options import option
from kittiprep.io.layout import COLOR_CAMS, DEPTH_SUBSETS, GRAY_CAMS, SynthRoot, depth_subset
from kittiprep.io.layout import drive_name as kitti_drive_name
from kittiprep.stage_runner import StageConfig, jobs_option
from kittiprep.synth.annotate import WINDOW
from kittiprep.synth.kitti_calib import DEFAULT_DATE, RECORDING_DATES, check_date

NO_CARS = "a static world: no cars driving"  # --no-moving-vehicles of synth and synth-mirror


@dataclass(frozen=True)
class SynthConfig(StageConfig):
    """What to generate (each field is a flag of ``kittiprep synth``). Annotated maps exist for the
    frames ``map_window`` or more from either end; files are named from ``first_frame`` (timestamp
    files have a line per index from 0, as a drive cut from a longer one). The colour images,
    scans, maps and truth are the same bytes with or without ``gray_cameras``."""

    out: Path = option(help="output root folder (drives already in it stay)")
    frames: int = option(50, read=positive_int, help="frames of the drive (default {default})")
    seed: int = option(0, help="world seed: the same seed gives the same bytes (default {default})")
    date: str = option(
        DEFAULT_DATE,
        choices=RECORDING_DATES,
        help="recording day whose rig (calibration, image size) is used (default {default})",
    )
    drive: str = option("9001", help="four-digit drive number (default {default})")
    first_frame: int = option(0, help="index of the drive's first frame (default {default})")
    subset: str | None = option(
        None,
        choices=DEPTH_SUBSETS,
        help="where the annotated maps go (default: where KITTI's depth release files a drive of this name)",
    )
    map_window: int = option(
        WINDOW, help="scans accumulated on each side of an annotated map (default {default}, KITTI's)"
    )
    jobs: int = jobs_option()
    overwrite: bool = option(False, switch=True, help="replace the drive if it exists")
    moving_vehicles: bool = option(True, name="--no-moving-vehicles", switch=False, help=NO_CARS)
    stereo_check: bool = option(
        True,
        name="--no-stereo-check",
        switch=False,
        help="annotated maps keep every consistent point, also where stereo matching fails",
    )
    gray_cameras: bool = option(
        True,
        name="--no-gray-cameras",
        switch=False,
        help="leave out the greyscale pair image_00/image_01 (nothing here reads them; 45%% less CPU time)",
    )

    def __post_init__(self) -> None:
        object.__setattr__(self, "out", Path(self.out))
        if not 1 <= self.frames <= 100_000:
            raise ValueError(f"frames: expected 1..100000, got {self.frames}")
        if self.seed < 0:
            raise ValueError(f"seed: expected a non-negative integer, got {self.seed}")
        if not re.fullmatch(r"\d{4}", self.drive):
            raise ValueError(f"drive: expected four digits like 0001, got {self.drive!r}")
        check_date(self.date)
        if self.first_frame < 0:
            raise ValueError(f"first_frame: expected a non-negative index, got {self.first_frame}")
        if self.subset is None:
            object.__setattr__(self, "subset", depth_subset(self.drive_name))
        check_choice("subset", self.subset, DEPTH_SUBSETS)
        if not 0 <= self.map_window <= WINDOW:
            raise ValueError(f"map_window: expected 0..{WINDOW} scans on each side, got {self.map_window}")
        self.check_stage()

    @property
    def drive_name(self) -> str:
        return kitti_drive_name(self.date, self.drive)

    @property
    def root(self) -> SynthRoot:
        return SynthRoot(self.out)

    @property
    def cameras(self) -> tuple[int, ...]:
        """The cameras rendered: 0-3, or 2 and 3 without :attr:`gray_cameras`."""
        return GRAY_CAMS + COLOR_CAMS if self.gray_cameras else COLOR_CAMS
