"""``semidepth export-gt``: a protocol's truth as monodepth2's ``gt_depths.npz``."""

from __future__ import annotations

import argparse
from pathlib import Path


def run(args: argparse.Namespace) -> int:
    from semidepth.evaluation.gt_export import export_gt_depths

    result = export_gt_depths(
        Path(args.split),
        Path(args.raw) if args.raw else None,
        Path(args.annotated) if args.annotated else None,
        args.protocol,
        Path(args.out),
        progress=not args.quiet,
    )
    print(result.summary())
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    from semidepth.evaluation.protocol import PROTOCOLS

    p = sub.add_parser("export-gt", help="write a protocol's truth of a split's lines as monodepth2's gt_depths.npz")
    p.add_argument(
        "--protocol",
        required=True,
        choices=tuple(PROTOCOLS),
        help="; ".join(f"{name}: {p.truth.line()}" for name, p in PROTOCOLS.items()),
    )
    p.add_argument(
        "--split", required=True, help="split file (monodepth2 or SemiDepth format): one map per line, in its order"
    )
    p.add_argument("--raw", default=None, help="KITTI raw root: the scans and calibration (eigen)")
    p.add_argument("--annotated", default=None, help="annotated depth root (semidepth, eigen_benchmark)")
    p.add_argument(
        "--out",
        required=True,
        metavar="FILE.npz",
        help="the file: monodepth2's 'data' (one map per line) and the protocol, truth and lines it was made for; "
        "semidepth evaluate --gt-depths reads them",
    )
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=run)
