"""Where a cache's depth targets come from: one type, built once from ``--source`` (and
whether ``--projected`` maps are read), validated, and asked by every part of the build.

=============  ===========================================  =====================  ==============
source         targets                                      needs                  ``--projected``
=============  ===========================================  =====================  ==============
``annotated``  KITTI's annotated maps                       the annotated root     no
``raw``        the raw LiDAR projected into cams 2 and 3    scans (or maps)        ``velodyne_raw``
``filtered``   raw minus the occlusion filter's points      scans (or maps)        ``velodyne_filtered``
``audited``    raw minus the audit's ``farther`` points     scans (or maps) and    ``velodyne_raw``
                                                            the annotated root
=============  ===========================================  =====================  ==============
"""

from __future__ import annotations

from dataclasses import dataclass

from kittiprep.io.layout import VELODYNE_FILTERED, VELODYNE_RAW

SOURCES = ("annotated", "raw", "filtered", "audited")
LIDAR_SOURCES = ("raw", "filtered", "audited")


@dataclass(frozen=True)
class TargetSource:
    """A cache's target source.

    Attributes:
        name: one of :data:`SOURCES`.
        projected: the LiDAR maps are read from earlier projected maps (``--projected``)
            instead of projecting the scans here (LiDAR sources only).
    """

    name: str
    projected: bool = False

    def __post_init__(self) -> None:
        if self.name not in SOURCES:
            raise ValueError(f"source: expected one of {SOURCES}, got {self.name!r}")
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
        """Targets made from LiDAR (``raw``, ``filtered``, ``audited``)."""
        return self.name in LIDAR_SOURCES

    @property
    def needs_annotated(self) -> bool:
        """Reads KITTI's annotated maps (``annotated``; ``audited`` classes LiDAR against them)."""
        return self.name in ("annotated", "audited")

    @property
    def filtered(self) -> bool:
        """The occlusion filter empties pixels (``filtered``)."""
        return self.name == "filtered"

    @property
    def audited(self) -> bool:
        """The audit's ``farther`` pixels are dropped (``audited``)."""
        return self.name == "audited"

    @property
    def projected_kind(self) -> str:
        """The folder of projected maps this source reads (``velodyne_filtered`` for ``filtered``,
        else ``velodyne_raw``); for a source with ``projected`` only."""
        if not self.projected:
            raise ValueError(f"source {self.name!r} reads no projected maps")
        return VELODYNE_FILTERED if self.filtered else VELODYNE_RAW
