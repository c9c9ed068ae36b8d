"""Configuration of ``kittiprep synth``."""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path

from kittiprep.io.layout import COLOR_CAMS, DEPTH_SUBSETS, GRAY_CAMS, SynthRoot, depth_subset
from kittiprep.io.layout import drive_name as kitti_drive_name
from kittiprep.synth.annotate import WINDOW
from kittiprep.synth.kitti_calib import DEFAULT_DATE, check_date


@dataclass(frozen=True)
class SynthConfig:
    """What to generate (the fields are ``kittiprep synth``'s flags). Annotated maps exist for the
    frames ``map_window`` or more from either end; files are named from ``first_frame`` (timestamp
    files have a line per index from 0, as a drive cut from a longer one). The colour images,
    scans, maps and truth are the same bytes with or without ``gray_cameras``."""

    out: Path
    frames: int = 50
    seed: int = 0
    drive: str = "9001"
    date: str = DEFAULT_DATE
    jobs: int = 0
    overwrite: bool = False
    moving_vehicles: bool = True
    stereo_check: bool = True
    gray_cameras: bool = True
    first_frame: int = 0
    subset: str | None = None
    map_window: int = WINDOW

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
        if self.subset not in DEPTH_SUBSETS:
            raise ValueError(f"subset: expected one of {DEPTH_SUBSETS}, got {self.subset!r}")
        if not 0 <= self.map_window <= WINDOW:
            raise ValueError(f"map_window: expected 0..{WINDOW} scans on each side, got {self.map_window}")
        if self.jobs < 0:
            raise ValueError(f"jobs: expected 0 (all cores) or a positive count, got {self.jobs}")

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

    @property
    def n_jobs(self) -> int:
        return self.jobs or os.cpu_count() or 1
