"""``kittiprep`` command line. The one place that builds configurations from arguments."""

from __future__ import annotations

import argparse
import sys

from kittiprep import __version__
from kittiprep.errors import KittiFormatError


def _synth(args: argparse.Namespace) -> int:
    from kittiprep.synth.config import SynthConfig
    from kittiprep.synth.drive import generate

    cfg = SynthConfig(out=args.out, frames=args.frames, seed=args.seed, drive=args.drive, jobs=args.jobs, overwrite=args.overwrite)
    summary = generate(cfg, progress=not args.quiet)
    print(f"synthetic drive written: {summary['drive']}")
    print(f"  frames {summary['frames']}, {summary['points_per_scan']:.0f} points/scan, "
          f"{summary['annotated_frames']} annotated frames ({100 * summary['annotated_density']:.1f}% of pixels), "
          f"{100 * summary['occluded_fraction']:.1f}% of in-image points occluded, {summary['seconds']:.1f} s")
    print(f"  annotated maps: {cfg.out / 'data_depth_annotated'}  ground truth: {cfg.out / 'truth' / cfg.drive_name}")
    return 0


def _project(args: argparse.Namespace) -> int:
    from kittiprep.project.config import ProjectConfig
    from kittiprep.project.run import run_projection

    cfg = ProjectConfig(drive=args.drive, out=args.out, cams=tuple(args.cams), deskew=args.deskew, velocity_model=args.velocity_model,
                        jobs=args.jobs, format=args.format, overwrite=args.overwrite, skip_bad=args.skip_bad)
    summary = run_projection(cfg, progress=not args.quiet)
    print(summary.render())
    return 0


def _positive(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text}")
    return value


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="kittiprep", description="Prepare KITTI-style stereo + LiDAR data.")
    parser.add_argument("--version", action="version", version=f"kittiprep {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("synth", help="write a synthetic drive in KITTI's formats, with ground truth")
    p.add_argument("--out", required=True, help="output root folder")
    p.add_argument("--frames", type=_positive, default=50)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--drive", default="9001", help="four-digit drive number (default 9001)")
    p.add_argument("--jobs", type=int, default=0, help="worker processes (0 = all cores)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing drive")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_synth)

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
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_project)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except (KittiFormatError, ValueError, FileExistsError, FileNotFoundError, NotADirectoryError) as exc:
        print(f"kittiprep {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
