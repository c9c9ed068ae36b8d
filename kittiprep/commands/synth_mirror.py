"""``kittiprep synth-mirror``."""

from __future__ import annotations

import argparse
import dataclasses

from kitbase.console import positive_int


def run(args: argparse.Namespace) -> int:
    from kittiprep.synth.mirror import MirrorConfig, generate_mirror, plan_mirror

    options = {f.name: getattr(args, f.name) for f in dataclasses.fields(MirrorConfig) if f.name != "splits"}
    cfg = MirrorConfig(splits=tuple(args.split), **options)
    drives = plan_mirror(cfg)
    dates = sorted({d.date for d in drives})
    print(
        f"mirror: {len(drives)} drives of {len(dates)} days ({', '.join(dates)}), {sum(len(d.frames) for d in drives)} named frames, "
        f"{sum(d.count for d in drives)} frames to generate"
    )
    if args.dry_run:
        for d in drives:
            print(
                f"  {d.date}/{d.name} frames {list(d.frames)} (generating {d.first_frame}..{d.first_frame + d.count - 1}, {d.subset})"
                + (f", scans removed: {list(d.dropped)}" if d.dropped else "")
            )
        return 0
    m = generate_mirror(cfg, progress=not args.quiet)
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


def register(sub: argparse._SubParsersAction) -> None:
    from kittiprep.synth.annotate import WINDOW

    p = sub.add_parser(
        "synth-mirror", help="a mini KITTI: synthetic drives under the real names, days and frames split files name"
    )
    out_help = "the mirror's root (raw/, data_depth_annotated/, truth/, splits/, mirror.json)"
    p.add_argument("--out", required=True, help=out_help)
    p.add_argument("--split", action="append", required=True, help="a split file (repeat for train and test splits)")
    p.add_argument("--frames-per-drive", type=positive_int, default=2, help="named frames each drive holds (default 2)")
    per_date_help = "at most this many drives per day, the first by name (default all)"
    p.add_argument("--drives-per-date", type=positive_int, default=None, help=per_date_help)
    window_help = (
        f"scans accumulated on each side of an annotated map (default {WINDOW}, KITTI's; 1 generates ~4x faster)"
    )
    p.add_argument("--map-window", type=int, default=WINDOW, help=window_help)
    p.add_argument(
        "--jpg", action="store_true", help="images as .jpg (quality 92, as monodepth2's users convert KITTI)"
    )
    drop_help = "scans to remove from the middle of drives (gaps as in real sync drives)"
    p.add_argument("--drop-scans", type=int, default=0, help=drop_help)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--jobs", type=int, default=0, help="drives generated at once (0 = all cores)")
    p.add_argument("--overwrite", action="store_true", help="replace drives that exist")
    no_cars = "a static world: no cars driving"
    p.add_argument("--no-moving-vehicles", dest="moving_vehicles", action="store_false", help=no_cars)
    p.add_argument("--dry-run", action="store_true", help="print the drives and frames, generate nothing")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)
