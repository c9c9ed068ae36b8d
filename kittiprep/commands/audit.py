"""``kittiprep audit-occlusions``."""

from __future__ import annotations

import argparse
from dataclasses import replace

from kittiprep.commands.common import (
    add_cams_option,
    add_image_ext_option,
    add_jobs_option,
    add_projection_options,
    projection_spec,
)
from kittiprep.io.layout import VELODYNE_FILTERED, VELODYNE_RAW

PROJECTED_KINDS = {
    "raw": VELODYNE_RAW,
    "filtered": VELODYNE_FILTERED,
}  # --projected-kind -> the folder under proj_depth


def projected_projection(args: argparse.Namespace):
    """The projection the audit reads with ``--projected``: ``--projected-kind`` (default: the
    drive's ``velodyne_raw`` maps, else its ``velodyne_filtered`` ones), and for filtered maps
    the occlusion filter their ``meta.json`` records (``project --filter-occlusions``).

    Returns:
        ``(ProjectionSpec, the maps' folder)``; the folder is None without ``--projected``.

    Raises:
        KittiFormatError: the drive has no maps of the kind asked for (or of either kind), or the
            filtered maps' ``meta.json`` records no filter.
    """
    from pathlib import Path

    from kitbase.errors import KittiFormatError
    from kittiprep.io.layout import find_depth_maps
    from kittiprep.io.stage_files import locate, read_meta

    spec = projection_spec(args)
    if args.projected is None:
        if args.projected_kind is not None:
            raise ValueError("--projected-kind: give --projected ROOT too (the maps to read)")
        return spec, None
    drive = Path(args.drive).name
    kinds = (
        [args.projected_kind]
        if args.projected_kind
        else [k for k in PROJECTED_KINDS if find_depth_maps(args.projected, drive, PROJECTED_KINDS[k])]
    )
    maps = locate(args.projected, drive, PROJECTED_KINDS[(kinds or ["raw"])[0]], "projected maps")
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
    from kittiprep.audit.config import AuditConfig
    from kittiprep.audit.report import render_summary
    from kittiprep.audit.run import run_audit
    from kittiprep.audit.summary import summarize
    from kittiprep.io.layout import audit_folder

    projection, read = projected_projection(args)
    cfg = AuditConfig(
        drive=args.drive,
        annotated=args.annotated,
        out=args.out,
        cams=tuple(args.cams),
        projected=args.projected,
        projection=projection,
        threshold=args.threshold,
        max_depth=args.max_depth,
        figures=args.figures,
        jobs=args.jobs,
        overwrite=args.overwrite,
        image_ext=args.image_ext,
    )
    result = run_audit(cfg, progress=not args.quiet)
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
    from kittiprep.audit.config import AuditConfig

    p = sub.add_parser(
        "audit-occlusions", help="measure and flag occlusion artifacts of projected raw LiDAR against annotated maps"
    )
    p.add_argument("--drive", required=True, help="RAW/<date>/<date>_drive_<NNNN>_sync")
    p.add_argument("--annotated", required=True, help="annotated root with {train,val}/<drive>/proj_depth/groundtruth")
    p.add_argument(
        "--out",
        required=True,
        help="root of the audits, created if missing (one for every drive): the drive's flags and report go to "
        "OUT/<drive>/proj_depth/occlusion_flags/; `cache --flags OUT` reads them",
    )
    add_cams_option(p, AuditConfig.cams, "cameras to audit")
    p.add_argument(
        "--projected",
        default=None,
        help="projected maps' root: `kittiprep project` output or KITTI's data_depth_velodyne (default: project here, with and without deskew)",
    )
    p.add_argument(
        "--projected-kind",
        choices=list(PROJECTED_KINDS),
        default=None,
        help="with --projected: audit proj_depth/velodyne_raw (raw) or velodyne_filtered (filtered: `project --filter-occlusions`' "
        "maps, with the filter their meta.json records); default: the drive's velodyne_raw, else velodyne_filtered",
    )
    add_projection_options(p, filter_option=False)
    p.add_argument(
        "--threshold",
        type=float,
        default=AuditConfig.threshold,
        help=f"relative tolerance of agreement (default {AuditConfig.threshold})",
    )
    p.add_argument(
        "--max-depth",
        type=float,
        default=AuditConfig.max_depth,
        help=f"farthest depth scored, in metres (default {AuditConfig.max_depth})",
    )
    p.add_argument(
        "--figures",
        type=int,
        default=AuditConfig.figures,
        help=f"frames with an overlay picture (default {AuditConfig.figures})",
    )
    add_image_ext_option(p)
    add_jobs_option(p, AuditConfig.jobs)
    p.add_argument("--overwrite", action="store_true")
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=run)
