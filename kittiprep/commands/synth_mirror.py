"""``kittiprep synth-mirror``."""

from __future__ import annotations

import argparse
from dataclasses import dataclass

from kitbase.options import given, option
from kittiprep.commands.common import add_config_options


def run(args: argparse.Namespace) -> int:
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


def register(sub: argparse._SubParsersAction) -> None:
    from kittiprep.synth.mirror import MirrorConfig

    p = sub.add_parser(
        "synth-mirror", help="a mini KITTI: synthetic drives under the real names, days and frames split files name"
    )
    add_config_options(p, MirrorConfig)
    add_config_options(p, MirrorCommand)
    p.set_defaults(func=run)
