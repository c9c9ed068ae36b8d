"""``kittiprep audit-occlusions``."""

from __future__ import annotations

import argparse
from dataclasses import dataclass, replace
from pathlib import Path

from kitbase.options import given, option
from kittiprep.audit.config import AuditConfig
from kittiprep.commands.common import add_config_options, add_projection_options
from kittiprep.io.layout import VELODYNE_FILTERED, VELODYNE_RAW
from kittiprep.lidar_maps import ProjectionSpec

PROJECTED_KINDS = {
    "raw": VELODYNE_RAW,
    "filtered": VELODYNE_FILTERED,
}  # --projected-kind -> the folder under proj_depth


@dataclass(frozen=True)
class AuditCommand:
    """The flags of ``kittiprep audit-occlusions`` that are no field of its configuration."""

    projected_kind: str | None = option(
        None,
        choices=tuple(PROJECTED_KINDS),
        help="with --projected: audit proj_depth/velodyne_raw (raw) or velodyne_filtered (filtered: `project "
        "--filter-occlusions`' maps, with the filter their meta.json records); default: the drive's velodyne_raw, "
        "else velodyne_filtered",
    )
    quiet: bool = option(False, switch=True, help="no progress bar")


def projected_projection(spec: ProjectionSpec, drive: Path, projected: Path | None, kind: str | None):
    """The projection the audit reads with ``--projected``: ``--projected-kind`` (default: the
    drive's ``velodyne_raw`` maps, else its ``velodyne_filtered`` ones), and for filtered maps
    the occlusion filter their ``meta.json`` records (``project --filter-occlusions``).

    Returns:
        ``(ProjectionSpec, the maps' folder)``; the folder is None without ``--projected``.

    Raises:
        KittiFormatError: the drive has no maps of the kind asked for (or of either kind), or the
            filtered maps' ``meta.json`` records no filter.
    """
    from kitbase.errors import KittiFormatError
    from kittiprep.io.layout import find_depth_maps
    from kittiprep.io.stage_files import locate, read_meta

    if projected is None:
        if kind is not None:
            raise ValueError("--projected-kind: give --projected ROOT too (the maps to read)")
        return spec, None
    drive = Path(drive).name
    kinds = [kind] if kind else [k for k in PROJECTED_KINDS if find_depth_maps(projected, drive, PROJECTED_KINDS[k])]
    maps = locate(projected, drive, PROJECTED_KINDS[(kinds or ["raw"])[0]], "projected maps")
    if maps.folder.name != PROJECTED_KINDS["filtered"]:
        return spec, maps.folder
    recorded = read_meta(maps).get("occlusion_filter")
    if not recorded:
        raise KittiFormatError(
            maps.meta,
            "filtered maps whose meta.json records no occlusion filter (expected `kittiprep project "
            "--filter-occlusions` output)",
        )
    window = (
        {f"occlusion_{k}": recorded[k] for k in ("kernel", "threshold", "relative")}
        if recorded["method"] == "window"
        else {}
    )
    return replace(spec, occlusion_method=recorded["method"], **window), maps.folder


def run(args: argparse.Namespace) -> int:
    from kittiprep.audit.report import render_summary
    from kittiprep.audit.run import run_audit
    from kittiprep.audit.summary import summarize
    from kittiprep.io.layout import audit_folder

    command = AuditCommand(**given(args, AuditCommand))
    fields = given(args, AuditConfig)
    projection, read = projected_projection(
        ProjectionSpec(**given(args, ProjectionSpec)), fields["drive"], fields.get("projected"), command.projected_kind
    )
    cfg = AuditConfig(**fields, projection=projection)
    result = run_audit(cfg, progress=not command.quiet)
    print(
        render_summary(
            summarize(result.entries)["groups"], result.frames_without_annotation, result.skipped, result.notice
        )
    )
    folder = audit_folder(cfg.out, cfg.drive.name).folder
    if read is not None:
        print(
            f"audited the maps of {read}"
            + (f" (occlusion filter {projection.occlusion_method})" if projection.occlusion_method else "")
        )
    print(
        f"audit: {folder} (flags image_0X/, meta.json; report.json, report.csv, summary.txt, figures/) in {result.seconds:.1f} s"
    )
    print(f"cache with these flags: kittiprep cache --source audited --flags {cfg.out} ...")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "audit-occlusions", help="measure and flag occlusion artifacts of projected raw LiDAR against annotated maps"
    )
    add_config_options(p, AuditConfig)
    add_projection_options(p)
    add_config_options(p, AuditCommand)
    p.set_defaults(func=run)
