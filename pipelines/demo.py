"""``python -m pipelines demo``: the whole chain on a small synthetic world, on a CPU.

synth (a training and a held-out drive) -> project -> audit-occlusions -> cache ->
train (light encoder, reduced resolution, a few minutes) -> evaluate (against the
held-out drive's annotated maps and its dense truth) -> report.md.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from pipelines import report as rep
from pipelines.stages import Pipeline, Stage
from pipelines.steps import SynthDrive, audit_drives, build_cache, drive_dir, evaluate_run, project_drives, synth_drives, train_run, write_split

TRAIN = SynthDrive("9001", 36, 0)
TEST = SynthDrive("9002", 18, 1)


def build(work: Path, steps: int, height: int, width: int, batch: int, jobs: int) -> Pipeline:
    synth, proj, audit, cache = work / "synth", work / "projected", work / "audit", work / "cache"
    drives = [drive_dir(synth, TRAIN), drive_dir(synth, TEST)]
    annotated = synth / "data_depth_annotated"
    run_dir, metrics, split = work / "run", work / "metrics.json", work / "test_split.txt"
    train_opts = dict(encoder="resnet18", height=height, width=width, batch_size=batch, max_steps=steps, epochs=1000,
                      checkpoint_every=max(1, steps // 4), log_every=10, image_every=max(1, steps // 2), seed=0, progress=False)

    def report() -> None:
        m = json.loads(metrics.read_text())
        pics = rep.prediction_pictures(run_dir / "depth_net.pt", drives[1] / "image_02" / "data" / f"{TEST.frames // 2:010d}.png", work, height, width)
        rows = {f"{k} ({m['images']} images)": v for k, v in m["mean"].items()}
        sections = [
            ("What ran", f"Synthetic drives {TRAIN.name} ({TRAIN.frames} frames, training) and {TEST.name} ({TEST.frames} frames, held out); "
                         f"ResNet18 encoder at {height}x{width}, batch {batch}, {steps} steps, SemiDepth losses with the paper's weights. "
                         "A CPU demo: the numbers show the chain works, not the paper's accuracy."),
            ("Occlusion audit of the training drive", rep.audit_section(audit / TRAIN.name)),
            ("Evaluation on the held-out drive", "80 m cap, no median scaling. `sparse`: against the annotated maps, Garg crop; "
             "`dense`: against the synthetic dense truth, whole image; `beyond_lidar`: dense truth above the LiDAR's reach.\n\n" + rep.metrics_table(rows)),
            ("Pictures", f"![input]({pics[0].name}) ![predicted depth]({pics[1].name})"),
        ]
        rep.write_report(work / "report.md", "SemiDepth demo on the synthetic world", sections)

    stages = [
        Stage("synth", lambda: synth_drives(synth, [TRAIN, TEST], jobs=jobs), tuple(d / "velodyne_points" / "timestamps.txt" for d in drives),
              params={"drives": [vars(TRAIN), vars(TEST)]}),
        Stage("project", lambda: project_drives(drives, proj, jobs), tuple(proj / d.name / "proj_depth" / "velodyne_raw" / "meta.json" for d in drives),
              after=("synth",)),
        Stage("audit", lambda: audit_drives(drives[:1], annotated, proj, audit, jobs), (audit / TRAIN.name / "report.json",), after=("project",)),
        Stage("cache", lambda: build_cache(synth / "raw", annotated, [TRAIN.name], cache / "train.h5", "annotated", height, width, jobs),
              (cache / "train.h5",), after=("synth",), params={"height": height, "width": width, "source": "annotated"}),
        Stage("train", lambda: train_run(cache / "train.h5", run_dir, **train_opts), (run_dir / "depth_net.pt",), after=("cache",), params=train_opts),
        Stage("evaluate", lambda: (write_split(split, [TEST.name], {TEST.name: TEST.frames}),
                                   evaluate_run(run_dir / "depth_net.pt", synth / "raw", annotated, split, synth / "truth", metrics, height, width)),
              (metrics,), after=("train",)),
        Stage("report", report, (work / "report.md",), after=("audit", "evaluate")),
    ]
    return Pipeline(work, stages)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m pipelines demo", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", type=Path, default=Path("runs/demo"))
    p.add_argument("--steps", type=int, default=200, help="training steps (default 200: about four minutes on 2 idle cores)")
    p.add_argument("--height", type=int, default=128)
    p.add_argument("--width", type=int, default=256)
    p.add_argument("--batch", type=int, default=4)
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--only", nargs="*", default=(), help="run just these stages")
    p.add_argument("--force", action="store_true", help="redo stages even when up to date")
    args = p.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    pipeline = build(args.out.resolve(), args.steps, args.height, args.width, args.batch, args.jobs)
    pipeline.run(args.only, args.force)
    print(f"demo finished in {time.perf_counter() - t0:.0f} s: {args.out / 'report.md'}")
    return 0
