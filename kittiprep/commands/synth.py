"""``kittiprep synth``."""

from __future__ import annotations

import argparse
from dataclasses import dataclass

from kitbase.options import given, option
from kittiprep.commands.common import add_config_options


def run(args: argparse.Namespace) -> int:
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
    maps, truth = (
        cfg.root.annotated_maps(cfg.drive_name, cfg.subset).folder,
        cfg.root.truth_drive(cfg.drive_name).folder,
    )
    print(f"  annotated maps: {maps}  ground truth: {truth}")
    return 0


@dataclass(frozen=True)
class SynthCommand:
    """The flag of ``kittiprep synth`` that is no field of :class:`~kittiprep.synth.config.SynthConfig`."""

    quiet: bool = option(False, switch=True, help="no progress bar")


def register(sub: argparse._SubParsersAction) -> None:
    from kittiprep.synth.config import SynthConfig

    p = sub.add_parser(
        "synth", help="write a synthetic drive in KITTI's formats, with ground truth (adds it to an existing root)"
    )
    add_config_options(p, SynthConfig)
    add_config_options(p, SynthCommand)
    p.set_defaults(func=run)
