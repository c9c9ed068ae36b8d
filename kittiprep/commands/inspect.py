"""``kittiprep inspect``."""

from __future__ import annotations

import argparse
import json


def resolution(text: str) -> tuple[int, int]:
    """``HxW`` -> (height, width)."""
    h, sep, w = text.lower().partition("x")
    if not sep or not h.isdigit() or not w.isdigit() or int(h) < 1 or int(w) < 1:
        raise argparse.ArgumentTypeError(f"expected HEIGHTxWIDTH such as 256x512, got {text!r}")
    return int(h), int(w)


def run(args: argparse.Namespace) -> int:
    from kittiprep.inventory.report import all_frames, cache_disk, cache_frames, render, stage_use, to_json
    from kittiprep.inventory.scan import scan_root
    from kittiprep.io.splits import read_split

    inv = scan_root(args.root, args.annotated, args.projected, args.image_ext, args.all_headers)
    split = read_split(args.split) if args.split else None
    frames = list(split.frames) if split else all_frames(inv)
    uses = stage_use(inv, frames)
    source = args.source or ("annotated" if args.annotated else "raw")
    disk = cache_disk(cache_frames(inv, frames, source), *args.resolution, source)
    print(json.dumps(to_json(inv, split, uses, disk), indent=1) if args.json else render(inv, split, uses, disk))
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    from kittiprep.cache.config import CacheConfig
    from kittiprep.cache.source import SOURCES
    from kittiprep.commands.common import add_image_ext_option

    default = (CacheConfig.__dataclass_fields__["height"].default, CacheConfig.__dataclass_fields__["width"].default)
    p = sub.add_parser("inspect", help="before a long job: dates, drives, frames, image sizes, gaps, usable frames per stage, cache disk")
    p.add_argument("root", help="KITTI raw root (<date>/<date>_drive_<NNNN>_sync)")
    p.add_argument("--annotated", help="annotated maps' root ({train,val}/<drive>/proj_depth/groundtruth)")
    p.add_argument("--projected", help="projected maps' root (`kittiprep project` output or data_depth_velodyne)")
    p.add_argument("--split", help="count the frames of this split file each stage can use (default: every frame)")
    p.add_argument("--resolution", type=resolution, default=default, metavar="HxW",
                   help=f"cache resolution for the disk estimate (default {default[0]}x{default[1]}, as `kittiprep cache`)")
    p.add_argument("--source", choices=SOURCES, default=None,
                   help="cache source of the disk estimate (default: annotated with --annotated, else raw)")
    p.add_argument("--all-headers", action="store_true", help="read every image's header (default: first and last per camera)")
    add_image_ext_option(p)
    p.add_argument("--json", action="store_true", help="everything, every gap of every drive, as JSON")
    p.set_defaults(func=run)
