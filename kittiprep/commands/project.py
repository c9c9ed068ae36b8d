"""``kittiprep project``."""

from __future__ import annotations

import argparse

from kittiprep.commands.common import (
    add_cams_option,
    add_image_ext_option,
    add_jobs_option,
    add_projection_options,
    projection_spec,
)


def run(args: argparse.Namespace) -> int:
    from kittiprep.lidar_maps import DEFAULT_OCCLUSION_METHOD
    from kittiprep.project.config import ProjectConfig
    from kittiprep.project.run import run_projection

    spec = projection_spec(args, DEFAULT_OCCLUSION_METHOD if args.filter_occlusions else None)
    cfg = ProjectConfig(
        drive=args.drive,
        out=args.out,
        cams=tuple(args.cams),
        projection=spec,
        jobs=args.jobs,
        format=args.format,
        overwrite=args.overwrite,
        skip_bad=args.skip_bad,
        image_ext=args.image_ext,
    )
    summary = run_projection(cfg, progress=not args.quiet)
    print(summary.render())
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    from kittiprep.project.config import FORMATS, ProjectConfig

    p = sub.add_parser("project", help="project Velodyne scans into the rectified cameras (KITTI velodyne_raw maps)")
    p.add_argument("--drive", required=True, help="RAW/<date>/<date>_drive_<NNNN>_sync")
    p.add_argument(
        "--out", required=True, help="output root, created if missing (gets <drive>/proj_depth/velodyne_raw/image_0X/)"
    )
    add_cams_option(p, ProjectConfig.cams, "rectified cameras to project into")
    add_projection_options(p, filter_option=True)
    add_image_ext_option(p)
    add_jobs_option(p, ProjectConfig.jobs)
    p.add_argument(
        "--format",
        choices=FORMATS,
        default=ProjectConfig.format,
        help=f"png: uint16, depth x 256 (KITTI's); npz: float32 (default {ProjectConfig.format})",
    )
    p.add_argument("--overwrite", action="store_true", help="redo frames whose outputs exist")
    p.add_argument(
        "--skip-bad",
        action="store_true",
        help="record malformed frames in the summary and go on (missing inputs are always skipped and listed)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)
