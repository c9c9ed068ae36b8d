"""``semidepth export-gt``: a protocol's truth as monodepth2's ``gt_depths.npz``; every option
declared once (:mod:`kitbase.options`) on :class:`Options` (``--quiet``:
:class:`~semidepth.evaluation.report.Running`'s)."""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path

from kitbase.options import given, option
from semidepth.commands import add_in_order
from semidepth.evaluation.protocol import PROTOCOL_NAMES, PROTOCOLS
from semidepth.evaluation.report import Running


@dataclass(frozen=True)
class Options:
    """The command's options (``protocol``, ``split`` and ``out`` required)."""

    protocol: str = option(
        help="; ".join(f"{name}: {p.truth.line()}" for name, p in PROTOCOLS.items()), choices=PROTOCOL_NAMES
    )
    split: Path = option(help="split file (monodepth2 or SemiDepth format): one map per line, in its order")
    out: Path = option(
        help="the file: monodepth2's 'data' (one map per line) and the protocol, truth and lines it was made for; "
        "semidepth evaluate --gt-depths reads them",
        metavar="FILE.npz",
    )
    raw: Path | None = option(None, help="KITTI raw root: the scans and calibration (eigen)")
    annotated: Path | None = option(None, help="annotated depth root (semidepth, eigen_benchmark)")


# Where each option field's flag is listed in --help: every field of the option classes once.
HELP_ORDER = ((Options, ("protocol", "split", "raw", "annotated", "out")), (Running, ("progress",)))


def run(args: argparse.Namespace) -> int:
    from semidepth.evaluation.frames import export_gt_depths

    o, running = Options(**given(args, Options)), Running(**given(args, Running))
    result = export_gt_depths(o.split, o.raw, o.annotated, o.protocol, o.out, progress=running.progress)
    print(result.summary())
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("export-gt", help="write a protocol's truth of a split's lines as monodepth2's gt_depths.npz")
    add_in_order(p, HELP_ORDER)
    p.set_defaults(func=run)
