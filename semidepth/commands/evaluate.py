"""``semidepth evaluate``."""

from __future__ import annotations

import argparse
from pathlib import Path


def run(args: argparse.Namespace) -> int:
    from semidepth.evaluation.evaluate import EvalSettings
    from semidepth.evaluation.run import evaluate_checkpoint, items_from_cache, items_from_split

    settings = EvalSettings(crop=args.crop, min_depth=args.min_depth, max_depth=args.max_depth)
    if args.verify and args.cache is None:
        raise ValueError("evaluate: --verify checks a --cache's samples; give --cache")
    if args.cache is not None:
        items, missing = items_from_cache(Path(args.cache), Path(args.raw) if args.raw else None,
                                          Path(args.annotated) if args.annotated else None, Path(args.truth) if args.truth else None,
                                          args.image_ext, verify=args.verify)
    else:
        if not (args.raw and args.annotated and args.split):
            raise ValueError("evaluate: give --cache, or all of --raw, --annotated and --split")
        items, missing = items_from_split(Path(args.raw), Path(args.annotated), Path(args.split), Path(args.truth) if args.truth else None,
                                          args.image_ext)
    report = evaluate_checkpoint(Path(args.checkpoint), items, missing, settings, args.height, args.width,
                                 Path(args.out) if args.out else None, progress=not args.quiet, device=args.device,
                                 post_process=args.post_process)
    print(report.table())
    if args.post_process:
        print("predictions post-processed (Monodepth's flip blend); the paper's Table 1 and its released test code score the image alone")
    for line in report.missing_lines():
        print(line)
    if args.out:
        print(f"metrics: {args.out}")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    from kitbase.protocol import CROPS, DEFAULT_CROP, MAX_DEPTH_M, MIN_DEPTH_M
    from kittiprep.commands.common import add_image_ext_option
    from semidepth.commands.predict import add_model_options, add_post_process_option

    p = sub.add_parser("evaluate", help="score a trained network on the Eigen split (or a cache) with the standard metrics")
    p.add_argument("--checkpoint", required=True, help="a model file (RUN_DIR/depth_net.pt) or a training checkpoint "
                                                       "(RUN_DIR/checkpoint.pt); both run the network at its training size")
    p.add_argument("--cache", default=None, help="test cache (kittiprep cache); truth from its provenance")
    p.add_argument("--raw", default=None, help="KITTI raw root")
    p.add_argument("--annotated", default=None, help="annotated depth root ({train,val}/<drive>/proj_depth/groundtruth)")
    p.add_argument("--split", default=None, help="split file (monodepth2 or SemiDepth 4-column format)")
    p.add_argument("--truth", default=None, help="synthetic world only: truth root with <drive>/depth/image_02 (dense truth)")
    add_image_ext_option(p)
    p.add_argument("--crop", choices=CROPS, default=DEFAULT_CROP)
    p.add_argument("--min-depth", type=float, default=MIN_DEPTH_M, help=f"scored depth range, metres (default {MIN_DEPTH_M:g})")
    p.add_argument("--max-depth", type=float, default=MAX_DEPTH_M, help=f"(default {MAX_DEPTH_M:g})")
    add_model_options(p)
    add_post_process_option(p)
    p.add_argument("--out", default=None, help="write metrics JSON here")
    p.add_argument("--quiet", action="store_true")
    p.add_argument("--verify", action="store_true", help="with --cache: check every sample against its build-time checksum")
    p.set_defaults(func=run)
