"""``kittiprep selection-mirror``."""

from __future__ import annotations

import argparse
from pathlib import Path


def run(args: argparse.Namespace) -> int:
    from kittiprep.selection_mirror import write_selection_mirror

    result = write_selection_mirror(Path(args.raw), Path(args.annotated), Path(args.out), tuple(args.test_drives or ()))
    print(result.summary())
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    from kittiprep.io.selection import TEST_PREDICTION, VAL_SELECTION

    summary = (
        f"KITTI's depth_selection layouts ({VAL_SELECTION}, {TEST_PREDICTION}) cut from raw drives with annotated maps"
    )
    p = sub.add_parser("selection-mirror", help=summary)
    p.add_argument("--raw", required=True, help="KITTI raw root (images, scans, calibration)")
    annotated_help = "annotated maps' root: every map with its raw image becomes a validation frame"
    p.add_argument("--annotated", required=True, help=annotated_help)
    p.add_argument("--out", required=True, help=f"a new folder: OUT/{VAL_SELECTION}/ and OUT/{TEST_PREDICTION}/")
    test_help = "drives whose left images make the test layout (default: none, an empty test folder)"
    p.add_argument("--test-drives", nargs="+", metavar="DRIVE", default=None, help=test_help)
    p.set_defaults(func=run)
