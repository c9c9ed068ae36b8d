"""``kittiprep inspect``."""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def resolution(text: str) -> tuple[int, int]:
    """``HxW`` -> (height, width)."""
    h, sep, w = text.lower().partition("x")
    if not sep or not h.isdigit() or not w.isdigit() or int(h) < 1 or int(w) < 1:
        raise argparse.ArgumentTypeError(f"expected HEIGHTxWIDTH such as 256x512, got {text!r}")
    return int(h), int(w)


def _density(args: argparse.Namespace, source: str, refs: list) -> tuple[float, int] | None:
    """The cache's target density at the asked resolution, measured on a few of its frames; None
    where they cannot be read."""
    from kitbase.errors import KittiFormatError
    from kittiprep.cache.config import CacheConfig
    from kittiprep.cache.plan import measured_density
    from kittiprep.cache.source import TargetSource

    height, width = args.resolution
    projected = args.projected if TargetSource(source).uses_lidar and not TargetSource(source).filtered else None
    roots = {"raw": args.root, "out": Path("estimate.h5"), "annotated": args.annotated, "projected": projected}
    try:
        cfg = CacheConfig(**roots, source=source, height=height, width=width, image_ext=args.image_ext)
        return measured_density(cfg, refs)
    except (KittiFormatError, ValueError):  # the frames' problems are the inventory's to report
        return None


def run(args: argparse.Namespace) -> int:
    from kittiprep.inventory.report import all_frames, cache_disk, cached_refs, render, stage_use, to_json
    from kittiprep.inventory.scan import scan_root
    from kittiprep.io.splits import read_split

    inv = scan_root(args.root, args.annotated, args.projected, args.image_ext, args.all_headers)
    split = read_split(args.split) if args.split else None
    frames = list(split.frames) if split else all_frames(inv)
    uses = stage_use(inv, frames)
    source = args.source or ("annotated" if args.annotated else "raw")
    refs = cached_refs(inv, frames, source)
    disk = cache_disk(len(refs), *args.resolution, source, _density(args, source, refs))
    print(json.dumps(to_json(inv, split, uses, disk), indent=1) if args.json else render(inv, split, uses, disk))
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    from kitbase.options import add_options
    from kittiprep.cache.config import CacheConfig
    from kittiprep.cache.source import SOURCES
    from kittiprep.io.layout import AUTO

    default = (CacheConfig.__dataclass_fields__["height"].default, CacheConfig.__dataclass_fields__["width"].default)
    summary = "before a long job: dates, drives, frames, image sizes, gaps, usable frames per stage, cache disk"
    p = sub.add_parser("inspect", help=summary)
    p.add_argument("root", help="KITTI raw root (<date>/<date>_drive_<NNNN>_sync)")
    p.add_argument("--annotated", help="annotated maps' root ({train,val}/<drive>/proj_depth/groundtruth)")
    p.add_argument("--projected", help="projected maps' root (`kittiprep project` output or data_depth_velodyne)")
    p.add_argument("--split", help="count the frames of this split file each stage can use (default: every frame)")
    size_help = f"cache resolution for the disk estimate (default {default[0]}x{default[1]}, as `kittiprep cache`)"
    p.add_argument("--resolution", type=resolution, default=default, metavar="HxW", help=size_help)
    source_help = "cache source of the disk estimate (default: annotated with --annotated, else raw)"
    p.add_argument("--source", choices=SOURCES, default=None, help=source_help)
    headers_help = "read every image's header (default: first and last per camera)"
    p.add_argument("--all-headers", action="store_true", help=headers_help)
    add_options(p, CacheConfig, only=("image_ext",))  # --image-ext as `kittiprep cache` takes it
    p.set_defaults(image_ext=AUTO)
    p.add_argument("--json", action="store_true", help="everything, every gap of every drive, as JSON")
    p.set_defaults(func=run)
