"""``kittiprep audit-occlusions``."""

from __future__ import annotations

import argparse


def run(args: argparse.Namespace) -> int:
    from kittiprep.audit.config import AuditConfig
    from kittiprep.audit.report import render_summary
    from kittiprep.audit.run import run_audit, summarize

    cfg = AuditConfig(drive=args.drive, annotated=args.annotated, out=args.out, cams=tuple(args.cams), projected=args.projected,
                      threshold=args.threshold, max_depth=args.max_depth, figures=args.figures, jobs=args.jobs, overwrite=args.overwrite)
    result = run_audit(cfg, progress=not args.quiet)
    print(render_summary(summarize(result.entries)["groups"], result.frames_without_annotation))
    print(f"report: {cfg.out / 'report.json'} (and report.csv, summary.txt, figures/) in {result.seconds:.1f} s")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("audit-occlusions", help="measure and flag occlusion artifacts of projected raw LiDAR against annotated maps")
    p.add_argument("--drive", required=True, help="RAW/<date>/<date>_drive_<NNNN>_sync")
    p.add_argument("--annotated", required=True, help="annotated root with {train,val}/<drive>/proj_depth/groundtruth")
    p.add_argument("--out", required=True, help="report folder")
    p.add_argument("--cams", type=int, nargs="+", default=[2, 3])
    p.add_argument("--projected", default=None, help="existing `kittiprep project` output root (default: project here, with and without deskew)")
    p.add_argument("--threshold", type=float, default=0.05, help="relative tolerance of agreement (default 0.05)")
    p.add_argument("--max-depth", type=float, default=80.0)
    p.add_argument("--figures", type=int, default=3, help="frames with an overlay picture")
    p.add_argument("--jobs", type=int, default=0)
    p.add_argument("--overwrite", action="store_true")
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=run)
