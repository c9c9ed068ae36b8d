"""Configuration of ``kittiprep cache``: what to cache, from where, at which size."""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

from kitbase.console import positive_int
from kitbase.errors import check_choice
from kitbase.options import option
from kitbase.resize import DEFAULT_TARGET_RESIZE, PAPER_SIZE, TARGET_RESIZES
from kittiprep import agreement
from kittiprep.cache.source import SOURCES, TargetSource
from kittiprep.io.layout import image_ext_option
from kittiprep.lidar_maps import DEFAULT_OCCLUSION_METHOD, MIN_DEPTH, ProjectionSpec
from kittiprep.stage_runner import StageConfig, jobs_option

__all__ = ["CacheConfig", "MAX_SIDE", "MIN_DEPTH", "SOURCES"]

MAX_SIDE = 4096
DEFAULT_SOURCE = "annotated"
SELECTION = "split or drives"  # the group of --split and --drives, which exclude each other


@dataclass(frozen=True)
class CacheConfig(StageConfig):
    """What ``kittiprep cache`` builds (each field's ``help`` says what it is). ``source`` is given
    by name and held as a :class:`~kittiprep.cache.source.TargetSource`; only the ``filtered``
    source filters its maps (``projection.occlusion_method``, default ``scan``)."""

    raw: Path = option(help="KITTI raw root (RAW/<date>/<date>_drive_<NNNN>_sync, calibration in RAW/<date>)")
    out: Path = option(help="cache file to write, e.g. data.h5 (its folder is created if missing)")
    annotated: Path | None = option(
        None,
        help="annotated maps' root ({train,val}/<drive>/proj_depth/groundtruth); needed by --source annotated and audited",
    )
    split: Path | None = option(
        None,
        group=SELECTION,
        help="split file: monodepth2 lines '<date>/<drive> <frame> <l|r>' or SemiDepth's 4-column lists",
    )
    drives: tuple[str, ...] = option(
        (), group=SELECTION, metavar="DRIVE", help="drive names (2011_09_26_drive_0001_sync); default: all under --raw"
    )
    source: TargetSource | str = option(
        DEFAULT_SOURCE,
        read=str,
        choices=SOURCES,
        help="targets: KITTI's annotated maps, projected raw LiDAR, raw minus the occlusion filter's points, "
        f"or raw minus the audit's 'farther' pixels (the annotated frames); default: {DEFAULT_SOURCE}",
    )
    projected: Path | None = option(
        None,
        metavar="ROOT",
        help="read the LiDAR maps from ROOT/[train|val/]<drive>/proj_depth/velodyne_raw (`kittiprep project` output or "
        "KITTI's data_depth_velodyne) instead of projecting the scans",
    )
    flags: tuple[Path, ...] = option(
        (),
        metavar="ROOT",
        help="--source audited: `audit-occlusions` outputs with <drive>/proj_depth/occlusion_flags "
        "(default: audit on the fly)",
    )
    height: int = option(PAPER_SIZE[0], read=positive_int, help=f"cache height in pixels (default {PAPER_SIZE[0]})")
    width: int = option(PAPER_SIZE[1], read=positive_int, help=f"cache width in pixels (default {PAPER_SIZE[1]})")
    target_resize: str = option(
        DEFAULT_TARGET_RESIZE,
        choices=TARGET_RESIZES,
        help="sparse maps to cache size: keep every point, nearest per pixel (zbuffer), or nearest-neighbour "
        f"sampling as the released SemiDepth code (nearest: the source's density); default: {DEFAULT_TARGET_RESIZE}",
    )
    jobs: int = jobs_option()
    image_ext: str = image_ext_option()
    overwrite: bool = option(False, switch=True, help="replace an existing cache")
    projection: ProjectionSpec = ProjectionSpec()  # its own flags: kittiprep.commands.common.add_projection_options

    def __post_init__(self) -> None:
        object.__setattr__(self, "raw", Path(self.raw))
        object.__setattr__(self, "out", Path(self.out))
        for name in ("annotated", "split", "projected"):
            if getattr(self, name) is not None:
                object.__setattr__(self, name, Path(getattr(self, name)))
        object.__setattr__(self, "drives", tuple(str(d) for d in self.drives))
        name = self.source.name if isinstance(self.source, TargetSource) else self.source
        source = TargetSource(name, projected=self.projected is not None)  # built once, here
        object.__setattr__(self, "source", source)
        object.__setattr__(self, "flags", tuple(Path(p) for p in self.flags))
        if source.needs_annotated and self.annotated is None:
            raise ValueError(f"source '{source}' needs the annotated maps' root (--annotated ANNOT_ROOT)")
        if source.filtered and self.projection.occlusion_method is None:
            object.__setattr__(self, "projection", replace(self.projection, occlusion_method=DEFAULT_OCCLUSION_METHOD))
        if not source.filtered and self.projection.occlusion_method is not None:
            raise ValueError(
                f"occlusion_method: only the 'filtered' source filters its maps, got source {source.name!r}"
            )
        if self.flags and not source.audited:
            raise ValueError(f"occlusion flags are for the 'audited' source, got source {source.name!r}")
        if self.split is not None and self.drives:
            raise ValueError("give either a split file or a list of drives, not both")
        for name in ("height", "width"):
            value = getattr(self, name)
            if not isinstance(value, int) or not 1 <= value <= MAX_SIDE:
                raise ValueError(f"{name}: expected an integer in 1..{MAX_SIDE}, got {value!r}")
        check_choice("target_resize", self.target_resize, TARGET_RESIZES)
        self.check_stage()
        if self.out.name.endswith(".partial"):
            raise ValueError(f"out: names ending in .partial are the builder's temporary files, got {str(self.out)!r}")

    def content(self) -> dict:
        """The settings that decide the bytes of the datasets (no paths, no job count)."""
        content = {"source": self.source.name, "height": self.height, "width": self.width}
        content["target_resize"] = self.target_resize
        if self.source.uses_lidar:
            content.update(self.projection.meta())
            content["lidar_maps"] = "projected here" if self.projected is None else "read from the projected maps"
        if self.source.audited:
            defaults = {"threshold": agreement.THRESHOLD, "min_depth": agreement.MIN_DEPTH}
            defaults["max_depth"] = agreement.MAX_DEPTH
            content["audit"] = "flags read from the audit's output" if self.flags else defaults
        return content

    def resolved(self) -> dict:
        """The full configuration, paths absolute and the job count resolved (JSON-ready)."""
        paths = {name: getattr(self, name) for name in ("raw", "out", "annotated", "split", "projected")}
        return {
            **{name: None if p is None else str(p.resolve()) for name, p in paths.items()},
            "flags": [str(p.resolve()) for p in self.flags],
            "drives": list(self.drives),
            "jobs": self.n_jobs,
            "overwrite": self.overwrite,
            "image_ext": self.image_ext,
            **self.projection.meta(),
            **self.content(),
        }
