"""Where a demo network's error against the dense truth comes from: by true depth, inside and above the LiDAR's reach.

For each depth bin of the synthetic dense truth (whole image, 80 m cap, as the demo scores it)
it prints the bin's share of the pixels, its Abs Rel, its share of the image's Abs Rel
(``contrib``: the bins' contributions add up to the pooled Abs Rel) and the median ratio
predicted / true depth (below 1: predicted too near), pooled over the drive's scored frames;
then the same split into pixels within and above the LiDAR's reach
(:func:`semidepth.evaluation.protocol.beyond_lidar_region`). Scored on the held-out drive
(the demo's test split), or with ``--drive`` on any drive of the demo's synthetic world, a
training drive included: the gap between the two is the network's generalisation gap.

Usage:
    python -m pipelines demo --out runs/demo
    python bench/studies/demo_error_by_depth.py runs/demo [--model runs/demo/run/depth_net.pt] [--drive 2011_09_26_drive_9001_sync --frames 40]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np

from kittiprep.io.images import read_depth_png, read_rgb
from kittiprep.io.layout import SynthRoot
from pipelines.steps import write_split
from semidepth.evaluation.by_depth import error_by_depth
from semidepth.evaluation.frames import items_from_split
from semidepth.evaluation.inference import depth_from_inverse, load_inference_model, predict_with
from semidepth.evaluation.protocol import EvalSettings, beyond_lidar_region, scored_pixels
from semidepth.train.config import DEMO


def pooled_pixels(
    model: Path,
    split: Path,
    layout: SynthRoot,
    height: int,
    width: int,
    settings: EvalSettings = EvalSettings(crop="none"),
) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """(pred, truth, above-the-LiDAR flag) of every dense-truth pixel the protocol scores
    (:func:`semidepth.evaluation.protocol.scored_pixels`; the demo scores the dense truth on the
    whole image) in the split's frames, and the frame count."""
    net = load_inference_model(model, height, width, "cpu")
    items, _ = items_from_split(layout.raw, layout.annotated, split, layout.truth)
    if not items:
        raise SystemExit(f"{split}: no frame with an annotated map and a dense truth")
    preds, truths, beyond = [], [], []
    for item in items:
        if item.dense is None:
            raise SystemExit(f"{item.name}: no dense truth under {layout.truth}")
        sparse = read_depth_png(item.gt)
        dense = read_depth_png(item.dense, (sparse.shape[1], sparse.shape[0]))
        pred = depth_from_inverse(predict_with(net, read_rgb(item.image)), settings.min_depth, settings.max_depth)
        above = beyond_lidar_region(sparse)
        for region, flag in ((above, True), (~above, False)):
            p, t = scored_pixels(pred, dense, settings, region)
            preds.append(p)
            truths.append(t)
            beyond.append(np.full(p.shape, flag))
    return np.concatenate(preds), np.concatenate(truths), np.concatenate(beyond), len(items)


def format_rows(label: str, rows: list[dict]) -> str:
    return "\n".join(
        f"| {label} | {r['lo']:g}-{r['hi']:g} | {r['share']:.3f} | {r['abs_rel']:.3f} | {r['contrib']:.4f} | "
        f"{r['median_ratio']:.3f} |"
        for r in rows
    )


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("work", type=Path, help="a finished demo's --out folder")
    p.add_argument("--model", type=Path, default=None, help="default WORK/run/depth_net.pt")
    p.add_argument("--drive", default=None, help="score this drive of WORK/synth instead of the held-out split")
    p.add_argument(
        "--frames", type=int, default=40, help="frames of --drive (those without an annotated map are skipped)"
    )
    p.add_argument("--height", type=int, default=DEMO["height"], help="network input height (default: the demo's)")
    p.add_argument("--width", type=int, default=DEMO["width"], help="network input width (default: the demo's)")
    args = p.parse_args(argv)
    layout = SynthRoot(args.work / "synth")
    model = args.model or args.work / "run" / "depth_net.pt"
    with tempfile.TemporaryDirectory() as tmp:
        split = args.work / "test_split.txt"
        if args.drive:
            split = Path(tmp) / "split.txt"
            write_split(split, [args.drive], {args.drive: args.frames})
        pred, truth, beyond, frames = pooled_pixels(model, split, layout, args.height, args.width)
    rel = np.abs(pred - truth) / truth
    print(
        f"{model} on {args.drive or 'the held-out split'}: {frames} frames, pooled dense Abs Rel {rel.mean():.4f}, "
        f"median ratio {np.median(pred / truth):.3f}\n"
    )
    print("| pixels | true depth (m) | share | Abs Rel | contrib | median pred / true |\n|---|---|---:|---:|---:|---:|")
    print(format_rows("all", error_by_depth(pred, truth)))
    print(format_rows("within the LiDAR", error_by_depth(pred, truth, ~beyond)))
    print(format_rows("above the LiDAR", error_by_depth(pred, truth, beyond)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
