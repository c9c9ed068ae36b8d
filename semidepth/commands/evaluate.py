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
    if missing:
        print(f"{len(missing)} frames of the split have no annotated map and were not scored")
    if args.out:
        print(f"metrics: {args.out}")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    from kittiprep.commands.common import add_image_ext_option
    from semidepth.commands.predict import add_post_process_option

    p = sub.add_parser("evaluate", help="score a trained network on the Eigen split (or a cache) with the standard metrics")
    p.add_argument("--checkpoint", required=True, help="RUN_DIR/checkpoints/*.pt or a model file")
    p.add_argument("--cache", default=None, help="test cache (kittiprep cache); truth from its provenance")
    p.add_argument("--raw", default=None, help="KITTI raw root")
    p.add_argument("--annotated", default=None, help="annotated depth root ({train,val}/<drive>/proj_depth/groundtruth)")
    p.add_argument("--split", default=None, help="split file (monodepth2 or SemiDepth 4-column format)")
    p.add_argument("--truth", default=None, help="synthetic world only: truth root with <drive>/depth/image_02 (dense truth)")
    add_image_ext_option(p)
    p.add_argument("--crop", choices=["garg", "eigen", "none"], default="garg")
    p.add_argument("--min-depth", type=float, default=1e-3)
    p.add_argument("--max-depth", type=float, default=80.0)
    p.add_argument("--height", type=int, default=None, help="network input height (default: from the checkpoint)")
    p.add_argument("--width", type=int, default=None)
    p.add_argument("--device", choices=("auto", "cpu", "cuda"), default="auto", help="where the network runs (default auto: CUDA when present)")
    add_post_process_option(p)
    p.add_argument("--out", default=None, help="write metrics JSON here")
    p.add_argument("--quiet", action="store_true")
    p.add_argument("--verify", action="store_true", help="with --cache: check every sample against its build-time checksum")
    p.set_defaults(func=run)
