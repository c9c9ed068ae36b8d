"""``python -m pipelines ablation``: the paper's claims in simulation, with the seeds to decide them.

Seven rows, all ResNet18 at the same resolution, steps, batch and learning rate, trained
on the same frames of the synthetic world (moving vehicles, KITTI-like annotated maps:
``bench/results/synth.md``):

=========================  ==========================  ====  ============  ========
row                        targets                     LR    mode          recipe
=========================  ==========================  ====  ============  ========
unsupervised               -                           yes   unsupervised  paper
supervised                 annotated maps              -     supervised    paper
raw+lr                     raw LiDAR                   yes   semi          paper
annotated                  annotated maps              no    semi          paper
annotated+lr               annotated maps              yes   semi          paper    (the paper's model)
annotated+lr (released)    annotated maps (nearest)    yes   semi          released (the authors' code)
audited+lr                 raw LiDAR minus artifacts   yes   semi          paper
=========================  ==========================  ====  ============  ========

``audited`` is raw LiDAR minus the pixels ``kittiprep audit-occlusions`` flags as
``farther`` than the annotated maps: raw LiDAR's density without its visible occlusion
artifacts. It separates the two things the paper's raw-versus-annotated comparison
confounds: annotated maps are denser (11 accumulated scans) *and* cleaner.

Stages: synth (training and held-out drives) -> project and audit (the training drives)
-> one cache per target source (the same frames: those with annotated maps) and a
validation cache of the held-out drives -> the learning curve (two rows trained longer,
validated as they go) -> every row x seed -> the table (``ablation.md``: mean ± std per
row and region, Welch's t and p per claim, the verdicts, the curve). The stage runner
skips what is done, so an interrupted run resumes where it stopped; ``--parallel N``
trains N runs at a time (one CPU thread each on a 2-core machine).
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

from kittiprep.io.layout import SynthRoot
from pipelines.ablation_curve import curve_figure, curve_table, order_settles, read_curve
from pipelines.ablation_rows import BUDGET, CLAIMS, CURVE_ROWS, ROW, ROWS, Row, run_name, train_options
from pipelines.ablation_table import REGIONS, claims_table, claim_tests, metrics_table, per_seed_table
from pipelines.report import write_report
from pipelines.stages import Pipeline, Stage
from pipelines.steps import (
    SynthDrive, audit_drives, audit_report, build_cache, drive_dir, evaluate_run, project_drives, projected_folder,
    sweep_timestamps, synth_drives, train_run, write_cache_split, write_split,
)


def _world(args: argparse.Namespace) -> tuple[list[SynthDrive], list[SynthDrive]]:
    train = [SynthDrive(f"{9100 + i}", args.frames, 100 + i) for i in range(args.train_drives)]
    test = [SynthDrive(f"{9200 + i}", args.test_frames, 200 + i) for i in range(args.test_drives)]
    return train, test


def build(args: argparse.Namespace) -> Pipeline:
    work = args.out.resolve()
    synth, proj, audit = work / "synth", work / "projected", work / "audit"
    train, test = _world(args)
    layout = SynthRoot(synth)
    raw, annotated, truth = layout.raw, layout.annotated, layout.truth
    names = [d.name for d in train]
    split, frames = work / "test_split.txt", work / "cache" / "train_frames.txt"
    size = {"height": args.height, "width": args.width}
    stages = [
        Stage("synth", lambda: synth_drives(synth, train + test, jobs=args.jobs), tuple(sweep_timestamps(drive_dir(synth, d)) for d in train + test),
              params={"train": [vars(d) for d in train], "test": [vars(d) for d in test]}),
        Stage("split", lambda: write_split(split, [d.name for d in test], {d.name: d.frames for d in test}), (split,), after=("synth",),
              params={"test": [vars(d) for d in test]}),
        Stage("project", lambda: project_drives([drive_dir(synth, d) for d in train], proj, args.jobs),
              tuple(projected_folder(proj, n) / "meta.json" for n in names), after=("synth",)),
        Stage("audit", lambda: audit_drives([drive_dir(synth, d) for d in train], annotated, proj, audit, args.jobs),
              tuple(audit_report(audit, n) for n in names), after=("project",)),
    ]
    # Annotated maps do not cover a drive's first and last frames; every other cache holds
    # exactly the annotated cache's frames, so that only the targets differ between rows.
    caches = {key: work / "cache" / f"train_{key}.h5" for key in sorted({r.cache_key for r in ROWS})}

    def cache_annotated() -> None:
        build_cache(raw, annotated, names, caches["annotated-zbuffer"], "annotated", args.height, args.width, args.jobs, target_resize="zbuffer")
        write_cache_split(caches["annotated-zbuffer"], frames)

    stages.append(Stage("cache-annotated-zbuffer", cache_annotated, (caches["annotated-zbuffer"], frames), after=("synth",),
                        params={"source": "annotated", "target_resize": "zbuffer", **size}))
    for key, path in caches.items():
        if key == "annotated-zbuffer":
            continue
        source, resize = key.split("-")

        def make(source=source, resize=resize, path=path) -> None:
            lidar = {} if source == "annotated" else {"projected": proj, "audits": audit}
            build_cache(raw, annotated, [], path, source, args.height, args.width, args.jobs, split=frames, target_resize=resize, **lidar)

        stages.append(Stage(f"cache-{key}", make, (path,), after=("cache-annotated-zbuffer", "audit"),
                            params={"source": source, "target_resize": resize, "frames": "as cache-annotated-zbuffer", **size}))
    val = work / "cache" / "val.h5"
    stages.append(Stage("cache-val", lambda: build_cache(raw, annotated, [d.name for d in test], val, "annotated", args.height, args.width,
                                                         args.jobs, target_resize="nearest"),
                        (val,), after=("synth",), params={"source": "annotated", "target_resize": "nearest", **size}))

    budget = BUDGET.with_overrides(max_steps=args.steps, height=args.height, width=args.width, batch_size=args.batch, lr=args.lr)

    def options(row: Row, seed: int, steps: int, val_every: int) -> dict:
        return train_options(row, seed, steps, val_every, budget) | dict(
            val_cache=val, checkpoint_every=steps, log_every=25, image_every=steps, progress=False, threads=args.threads)

    curves = []
    for name in args.curve_rows:
        for seed in args.curve_seeds:
            row, stage = ROW[name], f"curve-{run_name(name, seed)}"
            run_dir, opts = work / "runs" / stage, options(ROW[name], seed, args.curve_steps, args.curve_every)
            stages.append(Stage(stage, lambda row=row, run_dir=run_dir, opts=opts: train_run(caches[row.cache_key], run_dir, **opts),
                                (run_dir / "metrics.jsonl", run_dir / "depth_net.pt"), after=(f"cache-{row.cache_key}", "cache-val"), params=opts))
            curves.append((name, run_dir / "metrics.jsonl"))
    results = []
    for seed in args.seeds:  # seeds outermost: an interrupted ablation has every row at its first seeds
        for row in ROWS:
            stage = run_name(row.name, seed)
            run_dir, metrics = work / "runs" / stage, work / "metrics" / f"{stage}.json"
            opts = options(row, seed, args.steps, max(1, args.steps // 4))

            def run(row=row, run_dir=run_dir, metrics=metrics, opts=opts) -> None:
                train_run(caches[row.cache_key], run_dir, **opts)
                metrics.parent.mkdir(parents=True, exist_ok=True)
                evaluate_run(run_dir / "depth_net.pt", raw, annotated, split, truth, metrics, args.height, args.width)

            stages.append(Stage(stage, run, (metrics,), after=(f"cache-{row.cache_key}", "cache-val", "split"), params=opts))
            results.append((row.name, seed, metrics, run_dir / "metrics.jsonl"))
    trained = tuple(f"curve-{run_name(n, k)}" for n in args.curve_rows for k in args.curve_seeds) + tuple(
        run_name(n, k) for n, k, _, _ in results)
    table = (work / "ablation.md", work / "ablation_curve.png", work / "ablation.json")
    stages.append(Stage("table", lambda: write_table(work, results, curves, args), table, after=trained, params={"trained": trained}))
    return Pipeline(work, stages)


def write_table(work: Path, results: list[tuple[str, int, Path, Path]], curves: list[tuple[str, Path]], args: argparse.Namespace) -> None:
    """``ablation.md``, ``ablation_curve.png`` and ``ablation.json`` (every run's metrics) from the runs' files."""
    rows: dict[str, list[dict]] = {}
    for name, _, path, _ in results:
        rows.setdefault(name, []).append(json.loads(path.read_text())["mean"])
    seeds = list(args.seeds)
    train, test = _world(args)
    budget = (f"{len(train)} training drives x {args.frames} frames (the frames with annotated maps, the same for every row), "
              f"{len(test)} held-out drives x {args.test_frames} frames; ResNet18 at {args.height}x{args.width}, batch {args.batch}, "
              f"learning rate {args.lr:g} (halved at 60% and 80%), {args.steps} steps per run, seeds {seeds}; mean ± sample "
              "standard deviation over seeds. Evaluation at the truth's full resolution, 80 m cap, no median scaling.")
    results_tests = claim_tests(rows, CLAIMS)
    reading = (f"Welch's t-test (scipy.stats.ttest_ind, unequal variances) of Abs Rel per claim and region; verdict *holds* / "
               f"*reversed* only where p < 0.05, else *undecided*. BH q: Benjamini-Hochberg adjusted over the {len(results_tests)} "
               "tests of this table.\n\n" + claims_table(results_tests))
    sections = [("Budget", budget), ("The paper's claims and the density-versus-artifacts question", reading)]
    curve_runs: dict[str, list[dict[int, float]]] = {}
    for name, path in curves:
        curve_runs.setdefault(name, []).append(read_curve(path))
    if curve_runs:
        figure = curve_figure(curve_runs, work / "ablation_curve.png", budget=args.steps)
        settle = order_settles(curve_runs)
        sections.append(("Learning curve", (
            f"{', '.join(curve_runs)} trained for {args.curve_steps} steps (seeds {list(args.curve_seeds)}, otherwise the ablation's "
            f"settings), held-out Abs Rel every {args.curve_every} steps (the held-out drives' annotated maps at "
            f"{args.height}x{args.width}, Garg crop). The row ahead stays the same from step {settle} on.\n\n"
            f"![learning curve]({figure.name})\n\n" + curve_table(curve_runs))))
    at_budget = {name: [read_curve(j) for n, _, _, j in results if n == name] for name in rows}
    sections.append(("Validation during the ablation's runs", "Held-out Abs Rel (annotated maps at the training resolution) at "
                     "a quarter, half, three quarters and the end of every run, mean ± std over seeds.\n\n" + curve_table(at_budget)))
    sections += [(f"Held-out metrics {label}", metrics_table(rows, region)) for region, label in REGIONS]
    sections.append(("Abs Rel of every run", per_seed_table(rows, seeds)))
    write_report(work / "ablation.md", "SemiDepth ablation in simulation", sections)
    if not curve_runs:  # the stage's outputs exist either way
        (work / "ablation_curve.png").write_bytes(b"")
    (work / "ablation.json").write_text(json.dumps({"rows": rows, "seeds": seeds, "budget": vars(args) | {"out": str(args.out)}},
                                                   indent=1, default=str) + "\n")


def training_stages(pipeline: Pipeline) -> list[str]:
    """The names of the stages that train (the learning curve's and every row x seed)."""
    return [n for n in pipeline.stages[-1].params["trained"]]


def _run_stage(args: argparse.Namespace, name: str) -> None:
    build(args).run([name], args.force)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m pipelines ablation", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    b = BUDGET
    p.add_argument("--out", type=Path, default=Path("runs/ablation"))
    p.add_argument("--train-drives", type=int, default=3)
    p.add_argument("--frames", type=int, default=40, help="frames per training drive")
    p.add_argument("--test-drives", type=int, default=2)
    p.add_argument("--test-frames", type=int, default=16, help="frames per held-out drive")
    p.add_argument("--steps", type=int, default=b["max_steps"], help=f"steps per run (default {b['max_steps']}: chosen from the learning curve)")
    p.add_argument("--batch", type=int, default=b["batch_size"])
    p.add_argument("--height", type=int, default=b["height"])
    p.add_argument("--width", type=int, default=b["width"])
    p.add_argument("--lr", type=float, default=b["lr"])
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    p.add_argument("--curve-rows", nargs="*", choices=list(ROW), default=list(CURVE_ROWS), help="rows of the learning curve")
    p.add_argument("--curve-seeds", type=int, nargs="*", default=[0, 1])
    p.add_argument("--curve-steps", type=int, default=1200)
    p.add_argument("--curve-every", type=int, default=100)
    p.add_argument("--parallel", type=int, default=1, help="training runs at a time (processes)")
    p.add_argument("--threads", type=int, default=None, help="CPU threads per run (default: cores / --parallel)")
    p.add_argument("--jobs", type=int, default=2, help="workers of synth, project, audit and cache")
    p.add_argument("--only", nargs="*", default=())
    p.add_argument("--force", action="store_true")
    args = p.parse_args(argv)
    if args.parallel < 1:
        p.error(f"--parallel: expected >= 1, got {args.parallel}")
    if args.threads is None:
        args.threads = max(1, (os.cpu_count() or 1) // args.parallel)
    args.out.mkdir(parents=True, exist_ok=True)
    pipeline = build(args)
    runs = training_stages(pipeline)
    if args.parallel == 1 or args.only:
        pipeline.run(args.only, args.force)
    else:
        from joblib import delayed

        from kittiprep.stage_runner import worker_pool

        pipeline.run([s.name for s in pipeline.stages if s.name not in runs and s.name != "table"], args.force)
        pending = [n for n in runs if args.force or not pipeline.is_complete(next(s for s in pipeline.stages if s.name == n))[0]]
        with worker_pool(args.parallel) as pool:
            pool(delayed(_run_stage)(args, n) for n in pending)
        pipeline.run(["table"], args.force)
    print(f"table: {args.out / 'ablation.md'}")
    return 0
