"""``kittiprep audit-occlusions``."""

from __future__ import annotations

import argparse

from kittiprep.commands.common import add_image_ext_option, add_projection_options, projection_spec


def run(args: argparse.Namespace) -> int:
    from kittiprep.audit.config import AuditConfig
    from kittiprep.audit.report import render_summary
    from kittiprep.audit.run import run_audit
    from kittiprep.audit.summary import summarize
    from kittiprep.io.layout import audit_folder

    cfg = AuditConfig(drive=args.drive, annotated=args.annotated, out=args.out, cams=tuple(args.cams), projected=args.projected,
                      projection=projection_spec(args), threshold=args.threshold, max_depth=args.max_depth, figures=args.figures,
                      jobs=args.jobs, overwrite=args.overwrite, image_ext=args.image_ext)
    result = run_audit(cfg, progress=not args.quiet)
    print(render_summary(summarize(result.entries)["groups"], result.frames_without_annotation, result.skipped, result.notice))
    folder = audit_folder(cfg.out, cfg.drive.name).folder
    print(f"audit: {folder} (flags image_0X/, meta.json; report.json, report.csv, summary.txt, figures/) in {result.seconds:.1f} s")
    print(f"cache with these flags: kittiprep cache --source audited --flags {cfg.out} ...")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    from kittiprep.agreement import MAX_DEPTH, THRESHOLD

    p = sub.add_parser("audit-occlusions", help="measure and flag occlusion artifacts of projected raw LiDAR against annotated maps")
    p.add_argument("--drive", required=True, help="RAW/<date>/<date>_drive_<NNNN>_sync")
    p.add_argument("--annotated", required=True, help="annotated root with {train,val}/<drive>/proj_depth/groundtruth")
    p.add_argument("--out", required=True, help="root of the audits, created if missing (one for every drive): the drive's flags and report go to "
                        "OUT/<drive>/proj_depth/occlusion_flags/; `cache --flags OUT` reads them")
    p.add_argument("--cams", type=int, nargs="+", default=[2, 3])
    p.add_argument("--projected", default=None,
                   help="projected maps' root: `kittiprep project` output or KITTI's data_depth_velodyne (default: project here, with and without deskew)")
    add_projection_options(p, filter_option=False)
    p.add_argument("--threshold", type=float, default=THRESHOLD, help=f"relative tolerance of agreement (default {THRESHOLD})")
    p.add_argument("--max-depth", type=float, default=MAX_DEPTH)
    p.add_argument("--figures", type=int, default=3, help="frames with an overlay picture")
    add_image_ext_option(p)
    p.add_argument("--jobs", type=int, default=0)
    p.add_argument("--overwrite", action="store_true")
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=run)
