"""``python -m pipelines ablation``: the paper's Table 2 and the semi/unsupervised/
supervised rows of Table 1, in simulation, with equal budgets and several seeds.

Configurations (all ResNet18, reduced resolution, the same steps and batch):

==============  ===========  ======  =============
name            targets      LR      mode
==============  ===========  ======  =============
raw+lr          raw LiDAR    yes     semi
annotated       annotated    no      semi
annotated+lr    annotated    yes     semi   (the paper's model)
unsupervised    -            yes     unsupervised
supervised      annotated    -       supervised
==============  ===========  ======  =============

plus ``annotated+lr-w15``: the paper's model with the LiDAR weight of the authors'
released code (15) instead of the paper's 150, run with ``--extra annotated+lr-w15``.

Each is trained with every seed and evaluated on held-out synthetic drives against their
annotated maps (Garg crop), their dense truth (whole image) and the dense truth above
the LiDAR's reach. ``ablation.md`` holds the table (mean +- std over seeds) and the
budgets; the claims it checks are the paper's, not assumed.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from pipelines.ablation_table import REGIONS, claims_table, metrics_table, per_seed_table
from pipelines.report import write_report
from pipelines.stages import Pipeline, Stage
from pipelines.steps import (
    SynthDrive, build_cache, drive_dir, evaluate_run, sweep_timestamps, synth_drives, train_run, write_cache_split, write_split,
)

CONFIGS = {
    "raw+lr": dict(source="raw", use_lr=True, mode="semi"),
    "annotated": dict(source="annotated", use_lr=False, mode="semi"),
    "annotated+lr": dict(source="annotated", use_lr=True, mode="semi"),
    "unsupervised": dict(source="annotated", use_lr=True, mode="unsupervised"),
    "supervised": dict(source="annotated", use_lr=True, mode="supervised"),
}
EXTRA = {"annotated+lr-w15": dict(source="annotated", use_lr=True, mode="semi", lidar_weight=15.0)}


def build(args: argparse.Namespace) -> Pipeline:
    work = args.out.resolve()
    synth = work / "synth"
    train = [SynthDrive(f"{9100 + i}", args.frames, 100 + i) for i in range(args.train_drives)]
    test = [SynthDrive(f"{9200 + i}", args.test_frames, 200 + i) for i in range(args.test_drives)]
    annotated = synth / "data_depth_annotated"
    split = work / "test_split.txt"
    caches = {src: work / "cache" / f"train_{src}.h5" for src in ("annotated", "raw")}
    stages = [
        Stage("synth", lambda: synth_drives(synth, train + test, jobs=args.jobs), tuple(sweep_timestamps(drive_dir(synth, d)) for d in train + test),
              params={"train": [vars(d) for d in train], "test": [vars(d) for d in test]}),
    ]
    # Raw LiDAR exists for every frame, annotated maps not for a drive's first and last
    # frames: the raw cache holds the annotated cache's frames, so that only the targets differ.
    frames = work / "cache" / "train_frames.txt"

    def cache_raw() -> None:
        write_cache_split(caches["annotated"], frames)
        build_cache(synth / "raw", annotated, [], caches["raw"], "raw", args.height, args.width, args.jobs, split=frames)

    stages += [
        Stage("cache-annotated", lambda: build_cache(synth / "raw", annotated, [d.name for d in train], caches["annotated"], "annotated",
                                                     args.height, args.width, args.jobs),
              (caches["annotated"],), after=("synth",), params={"source": "annotated", "height": args.height, "width": args.width}),
        Stage("cache-raw", cache_raw, (caches["raw"],), after=("cache-annotated",),
              params={"source": "raw", "height": args.height, "width": args.width, "frames": "as cache-annotated"}),
    ]
    results = []
    configs = CONFIGS | {name: EXTRA[name] for name in getattr(args, "extra", ())}
    for name, cfg in configs.items():
        for seed in args.seeds:
            run_dir, metrics = work / "runs" / f"{name}-seed{seed}", work / "metrics" / f"{name}-seed{seed}.json"
            opts = dict(encoder="resnet18", height=args.height, width=args.width, batch_size=args.batch, max_steps=args.steps, epochs=10_000,
                        seed=seed, mode=cfg["mode"], use_lr=cfg["use_lr"], checkpoint_every=max(1, args.steps // 4), log_every=25,
                        image_every=args.steps, progress=False)
            if "lidar_weight" in cfg:
                opts["lidar_weight"] = cfg["lidar_weight"]

            def run(cfg=cfg, run_dir=run_dir, metrics=metrics, opts=opts):
                train_run(caches[cfg["source"]], run_dir, **opts)
                metrics.parent.mkdir(parents=True, exist_ok=True)
                write_split(split, [d.name for d in test], {d.name: d.frames for d in test})
                evaluate_run(run_dir / "depth_net.pt", synth / "raw", annotated, split, synth / "truth", metrics, args.height, args.width)

            stages.append(Stage(f"{name}-seed{seed}", run, (metrics,), after=(f"cache-{cfg['source']}",), params=opts))
            results.append((name, seed, metrics))
    stages.append(Stage("table", lambda: write_table(work, results, args), (work / "ablation.md",), after=tuple(s.name for s in stages[3:])))
    return Pipeline(work, stages)


def write_table(work: Path, results: list[tuple[str, int, Path]], args: argparse.Namespace) -> None:
    """``ablation.md`` from the runs' metrics files."""
    rows: dict[str, list[dict]] = {}
    for name, seed, path in results:
        rows.setdefault(name, []).append(json.loads(path.read_text())["mean"])
    seeds = list(args.seeds)
    budget = (f"{args.train_drives} training drives x {args.frames} frames (the frames with annotated maps, the same for every "
              f"configuration), {args.test_drives} held-out drives x {args.test_frames} frames; ResNet18 at {args.height}x{args.width}, "
              f"batch {args.batch}, {args.steps} steps per run, seeds {seeds}; mean ± sample standard deviation over seeds.")
    reading = ("A claim *holds* when every seed of the configuration the paper found better beats every seed of the other "
               "(Abs Rel), *reversed* when the opposite is true, and is *within noise* otherwise; Welch's t of the difference is "
               "given beside it.\n\n" + claims_table(rows))
    sections = [("Budget", budget), ("The paper's claims, as this simulation shows them", reading)]
    sections += [(f"Held-out metrics {label}", metrics_table(rows, region)) for region, label in REGIONS]
    sections.append(("Abs Rel of every run", per_seed_table(rows, seeds)))
    write_report(work / "ablation.md", "SemiDepth ablation in simulation", sections)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m pipelines ablation", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", type=Path, default=Path("runs/ablation"))
    p.add_argument("--train-drives", type=int, default=3)
    p.add_argument("--frames", type=int, default=40)
    p.add_argument("--test-drives", type=int, default=1)
    p.add_argument("--test-frames", type=int, default=24)
    p.add_argument("--steps", type=int, default=1500)
    p.add_argument("--batch", type=int, default=4)
    p.add_argument("--height", type=int, default=128)
    p.add_argument("--width", type=int, default=256)
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--extra", nargs="*", choices=sorted(EXTRA), default=[], help="configurations beyond the paper's five")
    p.add_argument("--only", nargs="*", default=())
    p.add_argument("--force", action="store_true")
    args = p.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    build(args).run(args.only, args.force)
    print(f"table: {args.out / 'ablation.md'}")
    return 0
