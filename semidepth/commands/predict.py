"""``semidepth predict``."""

from __future__ import annotations

import argparse
from pathlib import Path


def run(args: argparse.Namespace) -> int:
    from semidepth.evaluation.inference import load_inference_model
    from semidepth.evaluation.predict import predict_images

    net = load_inference_model(args.checkpoint, args.height, args.width, args.device)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    for depth, color in predict_images(net, [Path(p) for p in args.images], out, args.max_depth):
        print(f"{depth}  {color}")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("predict", help="depth for images of any size (KITTI uint16 PNG + a colour picture)")
    p.add_argument("images", nargs="+")
    p.add_argument("--checkpoint", required=True)
    p.add_argument("--out", required=True)
    p.add_argument("--height", type=int, default=None)
    p.add_argument("--width", type=int, default=None)
    p.add_argument("--max-depth", type=float, default=80.0)
    p.add_argument("--device", choices=("auto", "cpu", "cuda"), default="auto", help="where the network runs (default auto: CUDA when present)")
    p.set_defaults(func=run)
