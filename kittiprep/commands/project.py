"""``kittiprep project``."""

from __future__ import annotations

import argparse


def run(args: argparse.Namespace) -> int:
    from kittiprep.project.config import ProjectConfig
    from kittiprep.project.run import run_projection

    cfg = ProjectConfig(drive=args.drive, out=args.out, cams=tuple(args.cams), deskew=args.deskew, velocity_model=args.velocity_model,
                        jobs=args.jobs, format=args.format, overwrite=args.overwrite, skip_bad=args.skip_bad,
                        filter_occlusions=args.filter_occlusions)
    summary = run_projection(cfg, progress=not args.quiet)
    print(summary.render())
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("project", help="project Velodyne scans into the rectified cameras (KITTI velodyne_raw maps)")
    p.add_argument("--drive", required=True, help="RAW/<date>/<date>_drive_<NNNN>_sync")
    p.add_argument("--out", required=True, help="output root (gets <drive>/proj_depth/velodyne_raw/image_0X/)")
    p.add_argument("--cams", type=int, nargs="+", default=[2, 3])
    g = p.add_mutually_exclusive_group()
    g.add_argument("--deskew", dest="deskew", action="store_true", default=None, help="motion-compensate (default where OXTS exists)")
    g.add_argument("--no-deskew", dest="deskew", action="store_false")
    p.add_argument("--velocity-model", choices=["forward", "full"], default="forward",
                   help="forward: OXTS vf + yaw rate (default, best on the official maps); full: also vl, vu")
    p.add_argument("--jobs", type=int, default=0, help="worker processes (0 = all cores)")
    p.add_argument("--format", choices=["png", "npz"], default="png")
    p.add_argument("--overwrite", action="store_true", help="redo frames whose outputs exist")
    p.add_argument("--skip-bad", action="store_true", help="record bad frames in the summary and go on")
    p.add_argument("--filter-occlusions", action="store_true",
                   help="drop points flagged by the annotation-free occlusion filter; writes proj_depth/velodyne_filtered")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)
