"""``kittiprep synth``."""

from __future__ import annotations

import argparse

from kitbase.console import positive_int
from kittiprep.commands.common import add_jobs_option


def run(args: argparse.Namespace) -> int:
    from kittiprep.synth.config import SynthConfig
    from kittiprep.synth.drive import generate

    cfg = SynthConfig(
        out=args.out,
        frames=args.frames,
        seed=args.seed,
        drive=args.drive,
        date=args.date,
        jobs=args.jobs,
        overwrite=args.overwrite,
        moving_vehicles=args.moving_vehicles,
        stereo_check=args.stereo_check,
        gray_cameras=args.gray_cameras,
        first_frame=args.first_frame,
        subset=args.subset,
        map_window=args.map_window,
    )
    summary = generate(cfg, progress=not args.quiet)
    print(f"synthetic drive written: {summary['drive']}")
    print(
        f"  {summary['image_size'][0]}x{summary['image_size'][1]} ({cfg.date}), frames {summary['frames']} "
        f"(from {cfg.first_frame}), {summary['points_per_scan']:.0f} points/scan, "
        f"{summary['annotated_frames']} annotated frames ({100 * summary['annotated_density']:.1f}% of pixels), "
        f"{100 * summary['occluded_fraction']:.1f}% of in-image points occluded, {summary['seconds']:.1f} s"
    )
    print(
        f"  annotated maps: {cfg.root.annotated_maps(cfg.drive_name, cfg.subset).folder}  ground truth: {cfg.root.truth_drive(cfg.drive_name).folder}"
    )
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    from kittiprep.io.layout import DEPTH_SUBSETS
    from kittiprep.synth.config import SynthConfig
    from kittiprep.synth.kitti_calib import RECORDING_DATES

    p = sub.add_parser(
        "synth", help="write a synthetic drive in KITTI's formats, with ground truth (adds it to an existing root)"
    )
    p.add_argument("--out", required=True, help="output root folder (drives already in it stay)")
    p.add_argument(
        "--frames",
        type=positive_int,
        default=SynthConfig.frames,
        help=f"frames of the drive (default {SynthConfig.frames})",
    )
    p.add_argument(
        "--seed",
        type=int,
        default=SynthConfig.seed,
        help=f"world seed: the same seed gives the same bytes (default {SynthConfig.seed})",
    )
    p.add_argument(
        "--date",
        choices=RECORDING_DATES,
        default=SynthConfig.date,
        help=f"recording day whose rig (calibration, image size) is used (default {SynthConfig.date})",
    )
    p.add_argument("--drive", default=SynthConfig.drive, help=f"four-digit drive number (default {SynthConfig.drive})")
    p.add_argument(
        "--first-frame",
        type=int,
        default=SynthConfig.first_frame,
        help=f"index of the drive's first frame (default {SynthConfig.first_frame})",
    )
    p.add_argument(
        "--subset",
        choices=DEPTH_SUBSETS,
        default=SynthConfig.subset,
        help="where the annotated maps go (default: where KITTI's depth release files a drive of this name)",
    )
    p.add_argument(
        "--map-window",
        type=int,
        default=SynthConfig.map_window,
        help=f"scans accumulated on each side of an annotated map (default {SynthConfig.map_window}, KITTI's)",
    )
    add_jobs_option(p, SynthConfig.jobs)
    p.add_argument("--overwrite", action="store_true", help="replace the drive if it exists")
    p.add_argument(
        "--no-moving-vehicles", dest="moving_vehicles", action="store_false", help="a static world: no cars driving"
    )
    p.add_argument(
        "--no-stereo-check",
        dest="stereo_check",
        action="store_false",
        help="annotated maps keep every consistent point, also where stereo matching fails",
    )
    p.add_argument(
        "--no-gray-cameras",
        dest="gray_cameras",
        action="store_false",
        help="leave out the greyscale pair image_00/image_01 (nothing here reads them; 45%% less CPU time)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)
