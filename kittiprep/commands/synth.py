"""``kittiprep synth``, ``kittiprep synth-mirror`` and ``kittiprep selection-mirror``: data in KITTI's layouts."""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path

from kitbase.options import given, option
from kittiprep.commands.common import add_config_options


def run_synth(args: argparse.Namespace) -> int:
    from kittiprep.synth.config import SynthConfig
    from kittiprep.synth.drive import generate

    cfg = SynthConfig(**given(args, SynthConfig))
    summary = generate(cfg, progress=not SynthCommand(**given(args, SynthCommand)).quiet)
    print(f"synthetic drive written: {summary['drive']}")
    print(
        f"  {summary['image_size'][0]}x{summary['image_size'][1]} ({cfg.date}), frames {summary['frames']} "
        f"(from {cfg.first_frame}), {summary['points_per_scan']:.0f} points/scan, "
        f"{summary['annotated_frames']} annotated frames ({100 * summary['annotated_density']:.1f}% of pixels), "
        f"{100 * summary['occluded_fraction']:.1f}% of in-image points occluded, {summary['seconds']:.1f} s"
    )
    maps = cfg.root.annotated_maps(cfg.drive_name, cfg.subset).folder
    print(f"  annotated maps: {maps}  ground truth: {cfg.root.truth_drive(cfg.drive_name).folder}")
    return 0


@dataclass(frozen=True)
class SynthCommand:
    """The flag of ``kittiprep synth`` that is no field of :class:`~kittiprep.synth.config.SynthConfig`."""

    quiet: bool = option(False, switch=True, help="no progress bar")


def run_mirror(args: argparse.Namespace) -> int:
    from kittiprep.synth.mirror import MirrorConfig, generate_mirror, plan_mirror

    cfg, command = MirrorConfig(**given(args, MirrorConfig)), MirrorCommand(**given(args, MirrorCommand))
    drives = plan_mirror(cfg)
    dates = sorted({d.date for d in drives})
    print(
        f"mirror: {len(drives)} drives of {len(dates)} days ({', '.join(dates)}), {sum(len(d.frames) for d in drives)} named frames, "
        f"{sum(d.count for d in drives)} frames to generate"
    )
    if command.dry_run:
        for d in drives:
            print(
                f"  {d.date}/{d.name} frames {list(d.frames)} (generating {d.first_frame}..{d.first_frame + d.count - 1}, {d.subset})"
                + (f", scans removed: {list(d.dropped)}" if d.dropped else "")
            )
        return 0
    m = generate_mirror(cfg, progress=not command.quiet)
    root = cfg.root
    print(
        f"mirror written: {root.root} in {m['seconds']:.1f} s ({m['image_ext']} images"
        + (f", {len(m['dropped_scans'])} scans removed" if m["dropped_scans"] else "")
        + ")"
    )
    for date, day in m["dates"].items():
        print(
            f"  {date}: {day['image_size'][0]}x{day['image_size'][1]}, fx {day['fx']}"
            + (" (some calibration entries are stand-ins, see mirror.json)" if day["stand_ins"] else "")
        )
    print(f"  raw: {root.raw}  annotated maps: {root.annotated}  truth: {root.truth}")
    for s in m["splits"]:
        print(f"  split {s['written']}: {s['kept']} of {s['lines']} lines")
    written = [s["written"] for s in m["splits"]]
    train = next((w for w in written if "train" in w.rsplit("/", 1)[-1]), written[0])
    test = next((w for w in written if "test" in w.rsplit("/", 1)[-1]), written[-1])
    print(
        f"next: python -m pipelines kitti --raw {root.raw} --annotated {root.annotated} --train-split {train} --test-split {test} "
        f"--truth {root.truth}"
    )
    return 0


@dataclass(frozen=True)
class MirrorCommand:
    """The flags of ``kittiprep synth-mirror`` that are no field of :class:`~kittiprep.synth.mirror.MirrorConfig`."""

    dry_run: bool = option(False, switch=True, help="print the drives and frames, generate nothing")
    quiet: bool = option(False, switch=True, help="no progress bar")


def run_selection_mirror(args: argparse.Namespace) -> int:
    from kittiprep.selection_mirror import write_selection_mirror

    result = write_selection_mirror(Path(args.raw), Path(args.annotated), Path(args.out), tuple(args.test_drives or ()))
    print(result.summary())
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    from kittiprep.io.selection import TEST_PREDICTION, VAL_SELECTION
    from kittiprep.synth.config import SynthConfig
    from kittiprep.synth.mirror import MirrorConfig

    synth = "write a synthetic drive in KITTI's formats, with ground truth (adds it to an existing root)"
    mirror = "a mini KITTI: synthetic drives under the real names, days and frames split files name"
    for name, summary, config, command, run in (
        ("synth", synth, SynthConfig, SynthCommand, run_synth),
        ("synth-mirror", mirror, MirrorConfig, MirrorCommand, run_mirror),
    ):
        p = sub.add_parser(name, help=summary)
        add_config_options(p, config)
        add_config_options(p, command)
        p.set_defaults(func=run)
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
    p.set_defaults(func=run_selection_mirror)
