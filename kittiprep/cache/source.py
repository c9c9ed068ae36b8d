"""Where a cache's depth targets come from, built once from ``--source`` and ``--projected``:
``annotated`` (KITTI's maps), ``raw`` (projected LiDAR, or read from ``velodyne_raw``),
``filtered`` (raw minus the occlusion filter's points; ``velodyne_filtered``) or ``audited``
(raw minus the audit's ``farther`` points; needs the annotated root too).
"""

from __future__ import annotations

from dataclasses import dataclass

from kitbase.errors import check_choice
from kittiprep.io.layout import VELODYNE_FILTERED, VELODYNE_RAW

SOURCES = ("annotated", "raw", "filtered", "audited")
LIDAR_SOURCES = ("raw", "filtered", "audited")


@dataclass(frozen=True)
class TargetSource:
    """A cache's target source; ``projected``: its LiDAR maps are read, not projected here."""

    name: str
    projected: bool = False

    def __post_init__(self) -> None:
        check_choice("source", self.name, SOURCES)
        if not isinstance(self.projected, bool):
            raise ValueError(f"source: projected must be a bool, got {self.projected!r}")
        if self.projected and not self.uses_lidar:
            raise ValueError(
                f"projected maps are LiDAR targets: expected a source in {LIDAR_SOURCES}, got {self.name!r}"
            )

    def __str__(self) -> str:
        return self.name

    @property
    def uses_lidar(self) -> bool:
        return self.name in LIDAR_SOURCES

    @property
    def needs_annotated(self) -> bool:
        return self.name in ("annotated", "audited")

    @property
    def filtered(self) -> bool:
        return self.name == "filtered"

    @property
    def audited(self) -> bool:
        return self.name == "audited"

    @property
    def projected_kind(self) -> str:
        """The folder of projected maps this source reads."""
        if not self.projected:
            raise ValueError(f"source {self.name!r} reads no projected maps")
        return VELODYNE_FILTERED if self.filtered else VELODYNE_RAW
