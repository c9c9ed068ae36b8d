"""``kittiprep audit-occlusions``."""

from __future__ import annotations

import argparse
from dataclasses import dataclass, replace
from pathlib import Path

from kitbase.errors import KittiFormatError
from kitbase.options import given, option
from kittiprep.audit.config import AuditConfig
from kittiprep.commands.common import add_config_options, add_projection_options
from kittiprep.io.layout import VELODYNE_FILTERED, VELODYNE_RAW, audit_folder, find_depth_maps
from kittiprep.lidar_maps import ProjectionSpec

PROJECTED_KINDS = {"raw": VELODYNE_RAW, "filtered": VELODYNE_FILTERED}  # --projected-kind -> folder under proj_depth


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
    """``(spec, the maps' folder or None)`` the audit reads with ``--projected``: the ``kind`` asked for
    (default: the drive's ``velodyne_raw`` maps, else its ``velodyne_filtered`` ones), for filtered
    maps with the occlusion filter their ``meta.json`` records. KittiFormatError: no such maps, or
    filtered maps whose ``meta.json`` records no filter."""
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
        expected = "(expected `kittiprep project --filter-occlusions` output)"
        raise KittiFormatError(maps.meta, f"filtered maps whose meta.json records no occlusion filter {expected}")
    window = {}
    if recorded["method"] == "window":
        window = {f"occlusion_{k}": recorded[k] for k in ("kernel", "threshold", "relative")}
    return replace(spec, occlusion_method=recorded["method"], **window), maps.folder


def run(args: argparse.Namespace) -> int:
    from kittiprep.audit.report import render_summary
    from kittiprep.audit.run import run_audit
    from kittiprep.audit.summary import summarize

    command = AuditCommand(**given(args, AuditCommand))
    fields = given(args, AuditConfig)
    spec = ProjectionSpec(**given(args, ProjectionSpec))
    projection, read = projected_projection(spec, fields["drive"], fields.get("projected"), command.projected_kind)
    cfg = AuditConfig(**fields, projection=projection)
    result = run_audit(cfg, progress=not command.quiet)
    groups = summarize(result.entries)["groups"]
    print(render_summary(groups, result.frames_without_annotation, result.skipped, result.notice))
    folder = audit_folder(cfg.out, cfg.drive.name).folder
    if read is not None:
        method = projection.occlusion_method
        print(f"audited the maps of {read}" + (f" (occlusion filter {method})" if method else ""))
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
