"""Paths of KITTI's raw-data and depth-benchmark layouts."""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

from kittiprep.errors import KittiFormatError

_DRIVE_RE = re.compile(r"^(\d{4}_\d{2}_\d{2})_drive_(\d{4})_sync$")


@dataclass(frozen=True)
class DrivePaths:
    """Files of one raw drive ``RAW/<date>/<date>_drive_<NNNN>_sync``."""

    root: Path

    @classmethod
    def from_folder(cls, folder: str | Path) -> "DrivePaths":
        """Validate that ``folder`` is a KITTI raw drive folder.

        Raises:
            KittiFormatError: not a folder, a name not like ``<date>_drive_<NNNN>_sync``,
                or no ``velodyne_points/data`` inside.
        """
        folder = Path(folder)
        if not folder.is_dir():
            raise KittiFormatError(folder, "drive folder does not exist")
        if not _DRIVE_RE.match(folder.name):
            raise KittiFormatError(folder, "not a drive folder: expected a name like 2011_09_26_drive_0001_sync")
        if not (folder / "velodyne_points" / "data").is_dir():
            raise KittiFormatError(folder, "not a drive folder: velodyne_points/data is missing")
        return cls(folder)

    @property
    def name(self) -> str:
        return self.root.name

    @property
    def date(self) -> str:
        return self.root.name[:10]

    @property
    def drive(self) -> str:
        """The four-digit drive number, as pykitti takes it."""
        return self.root.name[17:21]

    @property
    def date_dir(self) -> Path:
        return self.root.parent

    def scan(self, frame: int) -> Path:
        return self.root / "velodyne_points" / "data" / f"{frame:010d}.bin"

    def image(self, cam: int, frame: int) -> Path:
        return self.root / f"image_0{cam}" / "data" / f"{frame:010d}.png"

    def oxts(self, frame: int) -> Path:
        return self.root / "oxts" / "data" / f"{frame:010d}.txt"

    def timestamps(self, sensor: str, which: str = "") -> Path:
        suffix = f"_{which}" if which else ""
        return self.root / sensor / f"timestamps{suffix}.txt"

    def frames(self) -> list[int]:
        """Frame indices that have a Velodyne scan, sorted."""
        return sorted(int(p.stem) for p in (self.root / "velodyne_points" / "data").glob("*.bin"))


def depth_map_path(root: str | Path, drive_name: str, kind: str, cam: int, frame: int, split: str | None = None) -> Path:
    """``root/[split/]<drive>/proj_depth/<kind>/image_0X/%010d.png`` (kind: groundtruth or velodyne_raw)."""
    base = Path(root) / split if split else Path(root)
    return base / drive_name / "proj_depth" / kind / f"image_0{cam}" / f"{frame:010d}.png"
