"""Does the demo's photometric loss know the far field? Its value around the true depth, by depth bin.

On the held-out drive's cached stereo pairs (``WORK/cache/val.h5``: the images, the resolution
and ``bf`` the trainer sees), the true inverse depth (the synthetic dense truth, sampled to the
cache's size by the cache's nearest rule, :func:`kitbase.resize.sample_sparse_nearest`;
sky gets 1/200 m) warps the right image onto the left. For
each depth bin, the inverse depth of that bin's pixels alone is multiplied by k (k > 1: nearer)
and the mean per-pixel reconstruction error (:func:`semidepth.losses.photometric.reconstruction_error`
with the demo run's photometric weights and census) over the bin's pixels is printed for each k. A minimum at k = 1
means the loss, at this resolution, points at the true depth of the bin; a flat or shifted
curve means the loss itself cannot teach that bin.

Usage:
    python -m pipelines demo --out runs/demo
    python bench/studies/photometric_landscape.py runs/demo [--frames N]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

from kitbase.resize import sample_sparse_nearest
from kittiprep.io.images import read_depth_png
from kittiprep.io.layout import SynthRoot, truth_depth_path
from semidepth.data.dataset import CacheDataset
from semidepth.data.sample import to_float
from semidepth.losses.photometric import reconstruction_error
from semidepth.losses.total import LossWeights
from semidepth.losses.warp import reconstruct_left_from_right
from semidepth.train.config import DEMO
from semidepth.train.session import loss_formulas, loss_weights

SCALES = (0.6, 0.7, 0.8, 0.9, 1.0, 1.1, 1.25, 1.4, 1.6)
BINS_M = ((5.0, 10.0), (10.0, 20.0), (20.0, 40.0), (40.0, 80.0))
SKY_RHO = 1.0 / 200.0  # 1/m, where the dense truth has no depth (sky)


def landscape(
    left: torch.Tensor,
    right: torch.Tensor,
    rho: torch.Tensor,
    bf: float,
    select: torch.Tensor,
    weights: LossWeights,
    census: str,
    scales: tuple[float, ...] = SCALES,
) -> list[float]:
    """Mean reconstruction error of the left view over ``select`` with that region's inverse depth times k.

    Args:
        left, right: (1, 3, H, W) float images in [0, 1].
        rho: (1, 1, H, W) true inverse depth (1/m), > 0 everywhere.
        bf: disparity per unit inverse depth at width W (pixels x m).
        select: (1, 1, H, W) bool, the pixels scaled and scored.
        weights: the run's loss weights (their a1-a3 blend the error).
        census: the census normalisation of the loss.
        scales: the factors k.

    Returns:
        One mean error per k.
    """
    if not select.any():
        raise ValueError("select: expected at least one pixel")
    out = []
    for k in scales:
        scaled = torch.where(select, rho * k, rho)
        error = reconstruction_error(
            left, reconstruct_left_from_right(right, bf * scaled), **weights.photometric(), census=census
        )
        out.append(float(error[select].mean()))
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("work", type=Path, help="a finished demo's --out folder")
    p.add_argument("--frames", type=int, default=None, help="score only the first N cached frames (default: all)")
    args = p.parse_args(argv)
    if args.frames is not None and args.frames < 1:
        p.error(f"--frames: expected at least 1, got {args.frames}")
    layout = SynthRoot(args.work / "synth")
    cache = CacheDataset(args.work / "cache" / "val.h5")
    demo = DEMO.config(out=args.work)
    weights, census = loss_weights(demo), loss_formulas(demo).census
    sums = {b: np.zeros(len(SCALES)) for b in BINS_M}
    counts = {b: 0 for b in BINS_M}
    h, w = cache[0]["left"].shape[-2:]
    frames = len(cache) if args.frames is None else min(args.frames, len(cache))
    for i in range(frames):
        sample = cache[i]
        _, drive, frame = cache.frame_id(i)
        left, right = (to_float(sample[v])[None] for v in ("left", "right"))
        # the cache's nearest rule: each cached pixel takes the truth pixel containing its centre
        metres = torch.from_numpy(
            sample_sparse_nearest(read_depth_png(truth_depth_path(layout.truth, drive, 2, frame)), h, w)
        )[None, None]
        rho = torch.where(metres > 0, 1.0 / metres.clamp(min=1e-3), torch.full_like(metres, SKY_RHO))
        for lo, hi in BINS_M:
            select = (metres >= lo) & (metres < hi)
            if int(select.sum()) >= 10:
                sums[(lo, hi)] += landscape(left, right, rho, float(sample["bf"]), select, weights, census)
                counts[(lo, hi)] += 1
    print(
        f"{args.work / 'cache' / 'val.h5'}: {frames} frames at {h} x {w}, census {census}; "
        "mean reconstruction error of the bin's pixels with their inverse depth x k\n"
    )
    print("| true depth (m) | frames | " + " | ".join(f"k = {k:g}" for k in SCALES) + " | minimum at |")
    print("|---|---:|" + "---:|" * (len(SCALES) + 1))
    for b in BINS_M:
        if counts[b]:
            mean = sums[b] / counts[b]
            print(
                f"| {b[0]:g}-{b[1]:g} | {counts[b]} | "
                + " | ".join(f"{v:.4f}" for v in mean)
                + f" | {SCALES[int(mean.argmin())]:g} |"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
