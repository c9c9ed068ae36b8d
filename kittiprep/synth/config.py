"""Configuration of ``kittiprep synth``."""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class SynthConfig:
    """What to generate.

    Attributes:
        out: output root (gets ``raw/``, ``data_depth_annotated/``, ``truth/``).
        frames: number of frames (annotated maps exist for frames 5 .. frames-6).
        seed: world seed; the same seed gives the same bytes.
        drive: four-digit drive number.
        date: recording day (its real KITTI calibration is used).
        jobs: worker processes (0 = all cores).
        overwrite: replace an existing drive of the same name.
        moving_vehicles: cars driving ahead of and towards the ego car (off: a static world).
        stereo_check: annotated maps keep only what stereo matching of the pair recovers, as
            KITTI's (off: every point consistent with the true surface is kept).
    """

    out: Path
    frames: int = 50
    seed: int = 0
    drive: str = "9001"
    date: str = "2011_09_26"
    jobs: int = 0
    overwrite: bool = False
    moving_vehicles: bool = True
    stereo_check: bool = True

    def __post_init__(self) -> None:
        object.__setattr__(self, "out", Path(self.out))
        if not 1 <= self.frames <= 100_000:
            raise ValueError(f"frames: expected 1..100000, got {self.frames}")
        if self.seed < 0:
            raise ValueError(f"seed: expected a non-negative integer, got {self.seed}")
        if not re.fullmatch(r"\d{4}", self.drive):
            raise ValueError(f"drive: expected four digits like 0001, got {self.drive!r}")
        if self.date != "2011_09_26":
            raise ValueError(f"date: only 2011_09_26 (whose calibration is built in) is supported, got {self.date!r}")
        if self.jobs < 0:
            raise ValueError(f"jobs: expected 0 (all cores) or a positive count, got {self.jobs}")

    @property
    def drive_name(self) -> str:
        return f"{self.date}_drive_{self.drive}_sync"

    @property
    def n_jobs(self) -> int:
        return self.jobs or os.cpu_count() or 1
