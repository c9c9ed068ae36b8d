"""``kittiprep synth``."""

from __future__ import annotations

import argparse
import dataclasses

from kitbase.console import positive_int
from kittiprep.commands.common import add_jobs_option


def run(args: argparse.Namespace) -> int:
    from kittiprep.synth.config import SynthConfig
    from kittiprep.synth.drive import generate

    cfg = SynthConfig(**{f.name: getattr(args, f.name) for f in dataclasses.fields(SynthConfig)})
    summary = generate(cfg, progress=not args.quiet)
    print(f"synthetic drive written: {summary['drive']}")
    print(
        f"  {summary['image_size'][0]}x{summary['image_size'][1]} ({cfg.date}), frames {summary['frames']} "
        f"(from {cfg.first_frame}), {summary['points_per_scan']:.0f} points/scan, "
        f"{summary['annotated_frames']} annotated frames ({100 * summary['annotated_density']:.1f}% of pixels), "
        f"{100 * summary['occluded_fraction']:.1f}% of in-image points occluded, {summary['seconds']:.1f} s"
    )
    maps, truth = (
        cfg.root.annotated_maps(cfg.drive_name, cfg.subset).folder,
        cfg.root.truth_drive(cfg.drive_name).folder,
    )
    print(f"  annotated maps: {maps}  ground truth: {truth}")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    from kittiprep.io.layout import DEPTH_SUBSETS
    from kittiprep.synth.config import SynthConfig
    from kittiprep.synth.kitti_calib import RECORDING_DATES

    d = SynthConfig  # the defaults
    p = sub.add_parser(
        "synth", help="write a synthetic drive in KITTI's formats, with ground truth (adds it to an existing root)"
    )
    p.add_argument("--out", required=True, help="output root folder (drives already in it stay)")
    p.add_argument("--frames", type=positive_int, default=d.frames, help=f"frames of the drive (default {d.frames})")
    seed_help = f"world seed: the same seed gives the same bytes (default {d.seed})"
    p.add_argument("--seed", type=int, default=d.seed, help=seed_help)
    date_help = f"recording day whose rig (calibration, image size) is used (default {d.date})"
    p.add_argument("--date", choices=RECORDING_DATES, default=d.date, help=date_help)
    p.add_argument("--drive", default=d.drive, help=f"four-digit drive number (default {d.drive})")
    first_help = f"index of the drive's first frame (default {d.first_frame})"
    p.add_argument("--first-frame", type=int, default=d.first_frame, help=first_help)
    subset_help = "where the annotated maps go (default: where KITTI's depth release files a drive of this name)"
    p.add_argument("--subset", choices=DEPTH_SUBSETS, default=d.subset, help=subset_help)
    window_help = f"scans accumulated on each side of an annotated map (default {d.map_window}, KITTI's)"
    p.add_argument("--map-window", type=int, default=d.map_window, help=window_help)
    add_jobs_option(p, d.jobs)
    p.add_argument("--overwrite", action="store_true", help="replace the drive if it exists")
    no_cars = "a static world: no cars driving"
    p.add_argument("--no-moving-vehicles", dest="moving_vehicles", action="store_false", help=no_cars)
    stereo_help = "annotated maps keep every consistent point, also where stereo matching fails"
    p.add_argument("--no-stereo-check", dest="stereo_check", action="store_false", help=stereo_help)
    gray_help = "leave out the greyscale pair image_00/image_01 (nothing here reads them; 45%% less CPU time)"
    p.add_argument("--no-gray-cameras", dest="gray_cameras", action="store_false", help=gray_help)
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)
