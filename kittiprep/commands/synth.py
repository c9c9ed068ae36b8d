"""``kittiprep synth``."""

from __future__ import annotations

import argparse

from kittiprep.commands.common import positive_int


def run(args: argparse.Namespace) -> int:
    from kittiprep.synth.config import SynthConfig
    from kittiprep.synth.drive import generate

    cfg = SynthConfig(out=args.out, frames=args.frames, seed=args.seed, drive=args.drive, jobs=args.jobs, overwrite=args.overwrite,
                      moving_vehicles=args.moving_vehicles, stereo_check=args.stereo_check)
    summary = generate(cfg, progress=not args.quiet)
    print(f"synthetic drive written: {summary['drive']}")
    print(f"  frames {summary['frames']}, {summary['points_per_scan']:.0f} points/scan, "
          f"{summary['annotated_frames']} annotated frames ({100 * summary['annotated_density']:.1f}% of pixels), "
          f"{100 * summary['occluded_fraction']:.1f}% of in-image points occluded, {summary['seconds']:.1f} s")
    print(f"  annotated maps: {cfg.out / 'data_depth_annotated'}  ground truth: {cfg.out / 'truth' / cfg.drive_name}")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("synth", help="write a synthetic drive in KITTI's formats, with ground truth")
    p.add_argument("--out", required=True, help="output root folder")
    p.add_argument("--frames", type=positive_int, default=50)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--drive", default="9001", help="four-digit drive number (default 9001)")
    p.add_argument("--jobs", type=int, default=0, help="worker processes (0 = all cores)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing drive")
    p.add_argument("--no-moving-vehicles", dest="moving_vehicles", action="store_false", help="a static world: no cars driving")
    p.add_argument("--no-stereo-check", dest="stereo_check", action="store_false",
                   help="annotated maps keep every consistent point, also where stereo matching fails")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)
