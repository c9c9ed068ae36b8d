"""Training speed: stereo samples per second and the per-step split (prints a table; not a timed test).

Every combination of the options given is one short run of the real trainer
(:func:`semidepth.train.session.train`, all four losses, augmentation on), timed from its
own ``metrics.jsonl``: the first ``--warmup`` steps (cuDNN autotuning, ``torch.compile``,
allocator growth) are left out and the median of the remaining ``--steps`` is reported,
with the phases of :mod:`semidepth.train.loop` (data wait, prep = copy + uint8->float +
augmentation, forward, losses, backward, optimiser). ``samples/s`` is stereo pairs per
second, i.e. batch size / median step time. The compile time is the warm-up's excess
over the eager steps.

Sources: ``memory`` (in-memory synthetic samples through the same DataLoader path, so the
loader's cost is nearly nil) or ``cache`` (``--cache``, a ``kittiprep cache`` file, read
by ``--workers`` worker processes, so the data wait shows whether the loader keeps up).

Usage:
    python bench/train_speed.py --encoder resnet18 --height 128 --width 256 --batch-size 4 \\
        --compile off on --memory-format contiguous channels-last --threads 1 2
    python bench/train_speed.py --device cuda --encoder resnet50 --height 256 --width 512 --batch-size 8 \\
        --precision fp32 bf16 --compile off on --source memory cache --cache data.h5 --workers 8
"""

from __future__ import annotations

import argparse
import itertools
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

import torch

from semidepth.device import DEVICES, resolve_device
from semidepth.models.depth_net import ENCODER_NAMES
from semidepth.testing import SyntheticStereo
from semidepth.train.config import TrainConfig
from semidepth.train.loop import PHASES, read_metrics
from semidepth.train.runtime import COMPILE_CHOICES, MEMORY_FORMATS, PRECISIONS
from semidepth.train.session import train

GRID = ("encoder", "size", "batch_size", "precision", "compile", "memory_format", "threads", "workers", "source")


def load() -> str:
    try:
        return "load " + " ".join(open("/proc/loadavg").read().split()[:3])
    except OSError:  # pragma: no cover - not Linux
        return "load n/a"


def measure(case: dict, args: argparse.Namespace, work: Path, dataset) -> dict:
    """One run of ``warmup + steps`` steps; the medians of the timed steps and the warm-up time."""
    height, width = case["size"]
    out = work / "-".join(str(v) for v in case.values()).replace(" ", "").replace("(", "").replace(")", "").replace(
        ",", "x"
    )
    total = args.warmup + args.steps
    config = TrainConfig(
        out=out,
        max_steps=total,
        batch_size=case["batch_size"],
        height=height,
        width=width,
        encoder=case["encoder"],
        precision=case["precision"],
        compile=case["compile"],
        memory_format=case["memory_format"],
        threads=case["threads"],
        workers=case["workers"],
        device=args.device,
        checkpoint_every=10 * total,
        log_every=10 * total,
        image_every=10 * total,
        progress=False,
        seed=0,
    )
    t0 = time.perf_counter()
    train(config, dataset, tensorboard=False)
    wall = time.perf_counter() - t0
    records = read_metrics(out / "metrics.jsonl")
    timed = records[args.warmup :]
    m = {p: statistics.median(r[f"{p}_s"] for r in timed) for p in PHASES}
    m["step"] = statistics.median(r["seconds"] for r in timed)
    m["warmup_excess"] = sum(r["seconds"] for r in records[: args.warmup]) - args.warmup * m["step"]
    m["samples_per_s"] = case["batch_size"] / m["step"]
    m["wall"] = wall
    return m


def datasets(args: argparse.Namespace, sizes: list[tuple[int, int]], batch: int) -> dict:
    """The data of each (source, size): in-memory samples at that size, or the cache (resized on loading if needed)."""
    out = {}
    for source, size in itertools.product(args.source, sizes):
        if source == "memory":
            out[source, size] = SyntheticStereo(max(4 * batch, 16), size[0], size[1], seed=0, density=0.2)
        else:
            from semidepth.data.dataset import CacheDataset

            out[source, size] = CacheDataset(args.cache)
    return out


def table(rows: list[tuple[dict, dict]]) -> str:
    head = (
        "| encoder | size | batch | precision | compile | memory format | threads | workers | source | samples/s "
        "| step ms | data | prep | forward | loss | backward | optimiser | warm-up excess s |"
    )
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for case, m in rows:
        h, w = case["size"]
        cells = [
            case["encoder"],
            f"{h}x{w}",
            case["batch_size"],
            case["precision"],
            case["compile"],
            case["memory_format"],
            case["threads"] or "default",
            "auto" if case["workers"] is None else case["workers"],
            case["source"],
            f"{m['samples_per_s']:.1f}",
            f"{1000 * m['step']:.0f}",
            *(f"{1000 * m[p]:.0f}" for p in PHASES),
            f"{m['warmup_excess']:.1f}",
        ]
        lines.append("| " + " | ".join(str(c) for c in cells) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--device", choices=DEVICES, default="cpu")
    p.add_argument("--encoder", nargs="+", choices=ENCODER_NAMES, default=["resnet18"])
    p.add_argument("--height", type=int, default=128)
    p.add_argument("--width", type=int, default=256)
    p.add_argument("--batch-size", type=int, default=4)
    p.add_argument("--precision", nargs="+", choices=PRECISIONS, default=["fp32"])
    p.add_argument("--compile", nargs="+", choices=COMPILE_CHOICES, default=["off"])
    p.add_argument("--memory-format", nargs="+", choices=MEMORY_FORMATS, default=["auto"])
    p.add_argument("--threads", nargs="+", type=int, default=[0], help="intra-op threads (0: torch's default)")
    p.add_argument("--workers", nargs="+", default=["0"], help="loader workers per run ('auto' allowed)")
    p.add_argument("--source", nargs="+", choices=("memory", "cache"), default=["memory"])
    p.add_argument("--cache", type=Path, help="cache file for --source cache")
    p.add_argument("--steps", type=int, default=8, help="timed steps per run")
    p.add_argument("--warmup", type=int, default=2, help="steps left out of the medians")
    p.add_argument("--json", type=Path, help="also write the rows here")
    args = p.parse_args(argv)
    if "cache" in args.source and args.cache is None:
        p.error("--source cache needs --cache FILE")
    sizes = [(args.height, args.width)]
    data = datasets(args, sizes, args.batch_size)
    cases = [
        dict(zip(GRID, values))
        for values in itertools.product(
            args.encoder,
            sizes,
            [args.batch_size],
            args.precision,
            args.compile,
            args.memory_format,
            [t or None for t in args.threads],
            [None if w == "auto" else int(w) for w in args.workers],
            args.source,
        )
    ]
    on_gpu = resolve_device(args.device).type == "cuda"
    device = torch.cuda.get_device_name(0) if on_gpu else f"CPU, {torch.get_num_threads()} threads by default"
    print(
        f"torch {torch.__version__}, {device}; {args.warmup} warm-up + {args.steps} timed steps per run; "
        f"{load()} at the start"
    )
    rows = []
    with tempfile.TemporaryDirectory(prefix="train-speed-") as tmp:
        for case in cases:
            m = measure(case, args, Path(tmp), data[case["source"], case["size"]])
            rows.append((case, m))
            print(
                f"  {case}: {m['samples_per_s']:.1f} samples/s, step {1000 * m['step']:.0f} ms ({load()})", flush=True
            )
    print(f"\n{table(rows)}\n\n(milliseconds per step, medians; {load()} at the end)")
    if args.json:
        args.json.write_text(json.dumps([{**c, "size": list(c["size"]), **m} for c, m in rows], indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
