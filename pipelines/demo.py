"""``python -m pipelines demo``: the whole chain on a small synthetic world, on a CPU.

synth (a training and a held-out drive) -> project (the training drive's scans into both
cameras) -> audit-occlusions (those maps against the annotated maps: occlusion flags) ->
cache (``audited`` targets: project's maps minus the audit's ``farther`` pixels) -> train
(light encoder, reduced resolution, a few minutes) -> evaluate (against the held-out
drive's annotated maps and its dense truth) -> report.md. Each stage reads the previous
stage's files, and the stage runner redoes a stage when they change.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from kittiprep.io.layout import DrivePaths
from pipelines import report as rep
from pipelines.stages import Pipeline, Stage
from pipelines.steps import (
    SynthDrive, audit_drives, build_cache, drive_dir, evaluate_run, flags_folder, project_drives, projected_folder, sweep_timestamps, synth_drives,
    train_run, write_split,
)

TRAIN = SynthDrive("9001", 36, 0)
TEST = SynthDrive("9002", 18, 1)


def build(work: Path, steps: int, height: int, width: int, batch: int, jobs: int, drives_made: tuple[SynthDrive, SynthDrive] = (TRAIN, TEST)) -> Pipeline:
    """The demo's stages (``drives_made``: the training and the held-out drive)."""
    train_drive, test_drive = drives_made
    synth, proj, audit, cache = work / "synth", work / "projected", work / "audit", work / "cache"
    drives = [drive_dir(synth, train_drive), drive_dir(synth, test_drive)]
    annotated = synth / "data_depth_annotated"
    run_dir, metrics, split = work / "run", work / "metrics.json", work / "test_split.txt"
    train_opts = dict(encoder="resnet18", height=height, width=width, batch_size=batch, max_steps=steps, epochs=1000,
                      checkpoint_every=max(1, steps // 4), log_every=10, image_every=max(1, steps // 2), seed=0, progress=False)

    def report() -> None:
        m = json.loads(metrics.read_text())
        pics = rep.prediction_pictures(run_dir / "depth_net.pt", DrivePaths(drives[1]).image(2, test_drive.frames // 2), work, height, width)
        rows = {f"{k} ({m['images']} images)": v for k, v in m["mean"].items()}
        sections = [
            ("What ran", "synth -> project -> audit-occlusions -> cache (audited targets: the projected maps minus the audit's "
                         "'farther' pixels) -> train -> evaluate. "
                         f"Synthetic drives {train_drive.name} ({train_drive.frames} frames, training) and {test_drive.name} ({test_drive.frames} frames, held out); "
                         f"ResNet18 encoder at {height}x{width}, batch {batch}, {steps} steps, SemiDepth losses with the paper's weights. "
                         "A CPU demo: the numbers show the chain works, not the paper's accuracy."),
            ("Occlusion audit of the training drive", rep.audit_section(audit / train_drive.name)),
            ("Evaluation on the held-out drive", "80 m cap, no median scaling. `sparse`: against the annotated maps, Garg crop; "
             "`dense`: against the synthetic dense truth, whole image; `beyond_lidar`: dense truth above the LiDAR's reach.\n\n" + rep.metrics_table(rows)),
            ("Pictures", f"![input]({pics[0].name}) ![predicted depth]({pics[1].name})"),
        ]
        rep.write_report(work / "report.md", "SemiDepth demo on the synthetic world", sections)

    stages = [
        Stage("synth", lambda: synth_drives(synth, [train_drive, test_drive], jobs=jobs), tuple(sweep_timestamps(d) for d in drives),
              params={"drives": [vars(train_drive), vars(test_drive)]}),
        Stage("project", lambda: project_drives(drives[:1], proj, jobs), (projected_folder(proj, train_drive.name) / "meta.json",), after=("synth",)),
        Stage("audit", lambda: audit_drives(drives[:1], annotated, proj, audit, jobs), (audit / train_drive.name / "report.json",), after=("project",),
              inputs=(projected_folder(proj, train_drive.name),)),
        Stage("cache", lambda: build_cache(synth / "raw", annotated, [train_drive.name], cache / "train.h5", "audited", height, width, jobs,
                                           projected=proj, audits=audit),
              (cache / "train.h5",), after=("audit",), inputs=(projected_folder(proj, train_drive.name), flags_folder(audit, train_drive.name)),
              params={"height": height, "width": width, "source": "audited"}),
        Stage("train", lambda: train_run(cache / "train.h5", run_dir, **train_opts), (run_dir / "depth_net.pt",), after=("cache",), params=train_opts),
        Stage("evaluate", lambda: (write_split(split, [test_drive.name], {test_drive.name: test_drive.frames}),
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
