"""Benchmark of the trainer (prints its figures; not a timed test).

(a) Evidence that it learns: for each of ``--mode semi``, ``unsupervised`` and
    ``supervised``, train the light encoder (resnet18) at a reduced resolution for
    ``--minutes`` of wall-clock time on the training part of a cache, then report the
    held-out Abs Rel against the dense true depth of the synthetic world, next to that of
    the untrained network (same seed, same initial weights). The held-out part is the last
    ``--held-out`` fraction of each drive's frames, ``--gap`` frames away from the training
    frames; the truth is read at its own resolution (``DIR/truth/<drive>/depth/image_02/``,
    uint16 depth * 256, 0 = sky), the prediction is upsampled to it and scored by the
    evaluation's protocol over the whole image (1e-3 to 80 m, no crop). The steps that fit
    the budget are measured on 3 calibration steps; the learning-rate schedule (halved at 60%
    and 80%) is laid over them.
(b) Time per step split into data (loading, transfer, augmentation), forward, losses and
    backward (with the optimiser step), the median of each run; ``--timing`` measures it on
    in-memory synthetic data at any size, and also times the losses' own backward pass.

Usage:
    python bench/train.py --cache data.h5 --truth DIR/truth [--minutes 15] [--height 128 --width 256]
    python bench/train.py --synthetic [--minutes 1]          # in-memory data with its own dense truth
    python bench/train.py --timing [--encoder resnet50 --height 256 --width 512 --batch-size 8 --steps 4]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import Dataset, Subset, default_collate

from kitbase.resize import resize_dense
from kittiprep.io.layout import truth_depth_path
from semidepth.data.device import to_device
from semidepth.evaluation.inference import depth_from_inverse, network_inverse_depth
from semidepth.evaluation.protocol import EvalSettings, evaluate_image
from semidepth.losses.total import MODES, LossWeights, effective_weights
from semidepth.models import DepthNet, DepthNetConfig
from semidepth.models.depth_net import ENCODER_NAMES
from semidepth.testing import SyntheticStereo
from semidepth.train.config import TrainConfig
from semidepth.train.loop import PHASES as STEP_PHASES
from semidepth.train.loop import make_loss_fn, read_metrics
from semidepth.train.session import train

WHOLE_IMAGE = EvalSettings(crop="none")  # the dense truth: every pixel within the protocol's depth range
PHASES = tuple(f"{p}_s" for p in STEP_PHASES)  # their columns in metrics.jsonl


def abs_rel(pred_depth: np.ndarray, true_depth: np.ndarray) -> float:
    """Abs Rel of an (H, W) predicted depth against the (H, W) truth over the whole image
    (:func:`semidepth.evaluation.protocol.evaluate_image`, :mod:`kitbase.metrics`)."""
    return evaluate_image(pred_depth, true_depth, WHOLE_IMAGE).abs_rel


class HeldOut:
    """Which samples are held out, and how to score a network on them."""

    def __init__(self, dataset: Dataset, train_indices: list[int], test_indices: list[int], truth_of) -> None:
        self.dataset, self.train_indices, self.test_indices, self.truth_of = (
            dataset,
            train_indices,
            test_indices,
            truth_of,
        )

    def score(self, net: DepthNet, height: int, width: int) -> float:
        """Mean per-image Abs Rel over the held-out samples (the network's prediction, brought to the truth's size)."""
        values = []
        for i in self.test_indices:
            truth = self.truth_of(i)
            rgb = np.ascontiguousarray(self.dataset[i]["left"].permute(1, 2, 0).numpy())
            rho = resize_dense(network_inverse_depth(net, rgb, height, width), *truth.shape)
            depth = depth_from_inverse(rho, WHOLE_IMAGE.min_depth, WHOLE_IMAGE.max_depth)
            values.append(abs_rel(depth, truth))
        return float(np.mean(values))


def split_cache(cache: Path, truth_root: Path, held_out: float, gap: int) -> HeldOut:
    """Hold out the last ``held_out`` of each drive's frames (``gap`` frames after the training ones)."""
    from kittiprep.io.images import read_depth_png
    from semidepth.data.dataset import CacheDataset

    ds = CacheDataset(cache)
    by_drive: dict[str, list[tuple[int, int]]] = defaultdict(list)
    ids = [ds.frame_id(i) for i in range(len(ds))]
    for i, (_, drive, frame) in enumerate(ids):
        by_drive[drive].append((frame, i))
    train_idx, test_idx = [], []
    for _drive, frames in sorted(by_drive.items()):
        frames.sort()
        n_test = max(1, int(round(held_out * len(frames))))
        cut = len(frames) - n_test
        test_idx += [i for _, i in frames[cut:]]
        train_idx += [i for _, i in frames[: max(0, cut - gap)]]
    missing = [p for i in test_idx if not (p := _truth_path(truth_root, ids[i])).is_file()]
    if missing:
        raise FileNotFoundError(f"dense truth missing for {len(missing)} held-out frames, e.g. {missing[0]}")

    def truth_of(i: int) -> np.ndarray:
        return read_depth_png(_truth_path(truth_root, ids[i]))

    return HeldOut(ds, train_idx, test_idx, truth_of)


def _truth_path(root: Path, frame_id: tuple[str, str, int]) -> Path:
    _, drive, frame = frame_id
    return truth_depth_path(root, drive, 2, frame)


def split_synthetic(n: int, height: int, width: int, held_out: float) -> HeldOut:
    """In-memory synthetic samples at 2x the training size; the last ``held_out`` are held out."""
    ds = SyntheticStereo(n, 2 * height, 2 * width, seed=11, density=0.05)
    n_test = max(1, int(round(held_out * n)))
    return HeldOut(ds, list(range(n - n_test)), list(range(n - n_test, n)), lambda i: 1.0 / ds.true_rho(i)[0].numpy())


def base_config(args: argparse.Namespace, out: Path, mode: str, steps: int) -> TrainConfig:
    """The run of one mode: ``steps`` steps (the whole run's length) of the bench's network and data settings."""
    return TrainConfig(
        out=out,
        max_steps=steps,
        batch_size=args.batch_size,
        height=args.height,
        width=args.width,
        mode=mode,
        encoder=args.encoder,
        seed=args.seed,
        checkpoint_every=max(steps, 1),
        log_every=25,
        image_every=max(steps, 1),
        workers=args.workers,
        device="cpu",
        progress=not args.quiet,
    )


def phase_medians(metrics: list[dict], skip: int = 1) -> dict[str, float]:
    """Median of each phase and of the whole step, leaving out the first ``skip`` steps (warm-up)."""
    rows = metrics[skip:] or metrics
    out = {p: statistics.median(r[p] for r in rows) for p in PHASES}
    out["seconds"] = statistics.median(r["seconds"] for r in rows)
    return out


def format_phases(name: str, m: dict[str, float]) -> str:
    share = m["loss_s"] / m["seconds"] if m["seconds"] else float("nan")
    return (
        f"  {name:<13} data {m['data_s']:.3f}  prep {m['prep_s']:.3f}  forward {m['forward_s']:.3f}  "
        f"losses {m['loss_s']:.3f}  backward {m['backward_s']:.3f}  optimiser {m['optimizer_s']:.3f}  "
        f"step {m['seconds']:.3f} s   losses {100 * share:.1f}% of the step"
    )


def learning(args: argparse.Namespace, split: HeldOut, work: Path) -> None:
    train_set = Subset(split.dataset, split.train_indices)
    torch.manual_seed(args.seed)
    untrained = DepthNet(DepthNetConfig(encoder=args.encoder))
    before = split.score(untrained, args.height, args.width)
    print(
        f"{len(split.train_indices)} training / {len(split.test_indices)} held-out samples, {args.encoder} at "
        f"{args.height}x{args.width}, batch {args.batch_size}, {args.minutes:g} min per mode",
        flush=True,
    )
    results, timings = {}, {}
    for mode in args.modes:
        calib = train(base_config(args, work / f"{mode}-calibration", mode, 3), train_set, tensorboard=False)
        per_step = phase_medians(read_metrics(calib.run_dir / "metrics.jsonl"))["seconds"]
        steps = max(3, int(args.minutes * 60 / per_step))
        start = time.perf_counter()
        result = train(base_config(args, work / mode, mode, steps), train_set, tensorboard=False)
        minutes = (time.perf_counter() - start) / 60
        results[mode] = (split.score(result.net, args.height, args.width), steps, minutes)
        timings[mode] = phase_medians(read_metrics(result.run_dir / "metrics.jsonl"))
        print(f"  {mode}: Abs Rel {results[mode][0]:.3f} after {steps} steps ({minutes:.1f} min)", flush=True)
    print("\nheld-out Abs Rel against the dense truth (lower is better):")
    print(f"  {'untrained':<13} {before:.3f}")
    for mode, (value, steps, minutes) in results.items():
        print(f"  {mode:<13} {value:.3f}   ({steps} steps, {minutes:.1f} min, {value / before:.0%} of untrained)")
    print("\ntime per step (median over each run, seconds):")
    for mode, m in timings.items():
        print(format_phases(mode, m))


def losses_with_backward(args: argparse.Namespace, mode: str, repeats: int = 5) -> tuple[float, float]:
    """Forward and backward time of the loss alone, on leaf predictions of an untrained network
    (median of ``repeats`` after one warm-up: the first pass at a size pays for its memory)."""
    ds = SyntheticStereo(args.batch_size, args.height, args.width, seed=0)
    batch = to_device(default_collate([ds[i] for i in range(len(ds))]), torch.device("cpu"))
    torch.manual_seed(0)
    net = DepthNet(DepthNetConfig(encoder=args.encoder))
    with torch.no_grad():
        rho = net(torch.cat([batch["left"], batch["right"]]))
    b = args.batch_size
    loss_fn = make_loss_fn(effective_weights(LossWeights(), mode))
    fwd, bwd = [], []
    for _ in range(repeats + 1):
        left = [r[:b].clone().requires_grad_() for r in rho]
        right = [r[b:].clone().requires_grad_() for r in rho]
        t0 = time.perf_counter()
        terms = loss_fn(batch, left, right)
        t1 = time.perf_counter()
        terms.total.backward()
        fwd.append(t1 - t0)
        bwd.append(time.perf_counter() - t1)
    return statistics.median(fwd[1:]), statistics.median(bwd[1:])


def timing(args: argparse.Namespace, work: Path) -> None:
    ds = SyntheticStereo(2 * args.batch_size, args.height, args.width, seed=0)
    print(
        f"time per step on in-memory data: {args.encoder} at {args.height}x{args.width}, batch {args.batch_size}, "
        f"{args.steps} steps after one warm-up, {torch.get_num_threads()} threads (seconds, median)"
    )
    for mode in args.modes:
        result = train(base_config(args, work / f"timing-{mode}", mode, args.steps + 1), ds, tensorboard=False)
        m = phase_medians(read_metrics(result.run_dir / "metrics.jsonl"))
        print(format_phases(mode, m))
        fwd, bwd = losses_with_backward(args, mode)
        print(
            f"  {'':<13} the losses alone: forward {fwd:.3f} + their backward {bwd:.3f} = "
            f"{100 * (fwd + bwd) / m['seconds']:.1f}% of the step"
        )


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--cache", type=Path, help="HDF5 cache written by `kittiprep cache` on a synthetic world")
    src.add_argument("--synthetic", action="store_true", help="in-memory synthetic samples instead of a cache")
    src.add_argument("--timing", action="store_true", help="only the per-step time split, on in-memory data")
    p.add_argument("--truth", type=Path, help="DIR/truth of the synthetic world (with --cache)")
    p.add_argument("--minutes", type=float, default=15.0, help="training time per mode (default 15)")
    p.add_argument("--modes", nargs="+", choices=MODES, default=list(MODES))
    p.add_argument("--encoder", choices=ENCODER_NAMES, default="resnet18")
    p.add_argument("--height", type=int, default=128)
    p.add_argument("--width", type=int, default=256)
    p.add_argument("--batch-size", type=int, default=4)
    p.add_argument("--steps", type=int, default=4, help="timed steps (--timing)")
    p.add_argument("--samples", type=int, default=60, help="in-memory samples (--synthetic)")
    p.add_argument("--held-out", type=float, default=0.2, help="fraction of each drive's frames held out")
    p.add_argument("--gap", type=int, default=5, help="frames left out between training and held-out frames")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--workers", type=int, default=0)
    p.add_argument("--out", type=Path, help="keep the runs here (default: a temporary folder)")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    args = p.parse_args(argv)
    if args.cache is not None and args.truth is None:
        p.error("--cache needs --truth DIR/truth (the synthetic world's dense depth)")
    with tempfile.TemporaryDirectory(prefix="semidepth-bench-") as tmp:
        work = args.out or Path(tmp)
        work.mkdir(parents=True, exist_ok=True)
        if args.timing:
            timing(args, work)
        elif args.synthetic:
            learning(args, split_synthetic(args.samples, args.height, args.width, args.held_out), work)
        else:
            learning(args, split_cache(args.cache, args.truth, args.held_out, args.gap), work)
    return 0


if __name__ == "__main__":
    sys.exit(main())
