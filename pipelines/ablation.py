"""``python -m pipelines ablation``: the paper's claims in simulation, with the seeds to decide them.

``--study paper`` (the default): seven rows, all ResNet18 at the same resolution, steps,
batch and learning rate, trained on the same frames of the synthetic world (moving
vehicles, KITTI-like annotated maps: ``bench/results/synth.md``):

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

``--study density`` asks that question where the artifacts survive: four rows, all
``semi`` with the left-right term and the released recipe, differing only in their targets:

=========================  =================================================
row                        targets
=========================  =================================================
raw+lr (released)          raw LiDAR
audited+lr (released)      raw LiDAR minus the audit's artifacts
filtered+lr (released)     raw LiDAR minus the annotation-free filter's points
annotated+lr (released)    annotated maps
=========================  =================================================

with the verdicts raw vs audited (do artifacts hurt?), audited vs annotated (is density
what annotated maps add?) and filtered vs raw (does the filter help without annotations?).
The z-buffer resize keeps the nearest point per target pixel and so already drops most
artifacts; ``--target-resize nearest`` (the released code's rule) keeps them in proportion.
The ``artifact-share`` stage measures, per row, the share of its training targets that are
the audit's ``farther`` points (:mod:`kittiprep.cache.artifacts`), printed in the table.

Stages: synth (training and held-out drives) -> project and audit (the training drives)
-> one cache per target source and resize rule (the same frames: those with annotated
maps), the artifact share of each row's cache, and a validation cache of the held-out
drives -> the learning curve (two rows trained longer, validated as they go) -> every row x seed -> the table (``ablation.md``: mean ± std per
row and region, Welch's t and p per claim, the verdicts, the curve). The stage runner
skips what is done, so an interrupted run resumes where it stopped; ``--parallel N``
trains N runs at a time, sharing the cores (``--threads``).
"""

from __future__ import annotations

import argparse
import json
import os
from dataclasses import asdict, dataclass, replace
from functools import partial
from pathlib import Path

from joblib import delayed

from kitbase.atomic import write_text_atomic
from kitbase.options import flags, option
from kitbase.protocol import MAX_DEPTH_M
from kitbase.resize import TARGET_RESIZES
from kittiprep.io.layout import META_NAME, VELODYNE_FILTERED, SynthRoot, depth_maps
from kittiprep.lidar_maps import DEFAULT_OCCLUSION_METHOD, ProjectionSpec
from pipelines import ablation_table as tables
from pipelines import steps
from pipelines.ablation_curve import curve_figure, curve_table, order_sentence, read_curve
from pipelines.ablation_rows import BUDGET, ROW, STUDIES, Row, run_name, train_options
from pipelines.report import write_report
from pipelines.stages import ANY, Pipeline, RunFlags, Stage, command, parse, pipeline_lock
from semidepth.train.config import TrainConfig
from semidepth.train.loop import METRICS_NAME
from semidepth.train.session import MODEL_NAME

Run = tuple[str, int, Path, Path]  # row, seed, its held-out metrics JSON, its metrics.jsonl
REFERENCE_CACHE = "annotated-zbuffer"  # built first: its frames are every training cache's frames
# ``kittiprep project --filter-occlusions``: the ``filtered`` source's maps
FILTER = ProjectionSpec(occlusion_method=DEFAULT_OCCLUSION_METHOD)


def write_artifact_shares(caches: dict[str, Path], projected: Path, audits: Path, out: Path) -> None:
    """``artifact_share.json``: per row, the share of its cache's targets that are the audit's ``farther`` points."""
    from kittiprep.cache.artifacts import cache_artifacts

    found = {}
    for name, path in caches.items():
        share = cache_artifacts(path, projected, audits)
        found[name] = asdict(share) | {"share": share.share, "original_share": share.original_share}
        pixels = f"{share.artifacts:,} of {share.targets:,} target pixels ({100 * share.share:.2f}%)"
        targets = f"{share.rule}-resized {share.source} targets"
        print(f"[artifact-share] {name}: {pixels} are the audit's farther points ({targets})", flush=True)
    write_text_atomic(out, json.dumps(found, indent=1) + "\n")


def _world(args: argparse.Namespace) -> tuple[list[steps.SynthDrive], list[steps.SynthDrive]]:
    train = [steps.SynthDrive(f"{9100 + i}", args.frames, 100 + i) for i in range(args.train_drives)]
    test = [steps.SynthDrive(f"{9200 + i}", args.test_frames, 200 + i) for i in range(args.test_drives)]
    return train, test


def build(args: AblationConfig) -> Pipeline:
    work = args.out.resolve()
    synth, proj, audit, cache = work / "synth", work / "projected", work / "audit", work / "cache"
    train, test = _world(args)
    layout = SynthRoot(synth)
    names, trained = [d.name for d in train], [steps.drive_dir(synth, d) for d in train]
    split, frames, val = work / "test_split.txt", cache / "train_frames.txt", cache / "val.h5"
    heldout = steps.Scoring(layout.raw, layout.annotated, split, layout.truth)
    size = {"height": args.height, "width": args.width}
    base = steps.CacheInputs(layout.raw, layout.annotated, args.height, args.width, args.jobs)
    study = STUDIES[args.study]
    # Annotated maps do not cover a drive's first and last frames; every other cache holds
    # exactly the reference cache's frames, so that only the targets differ between rows.
    keys = sorted({r.cache_key(args.target_resize) for r in study.rows} | {REFERENCE_CACHE})
    caches = {key: cache / f"train_{key}.h5" for key in keys}
    reference, reference_stage = caches[REFERENCE_CACHE], f"cache-{REFERENCE_CACHE}"

    def cache_reference() -> None:
        steps.build_cache(base, reference, "annotated", names, target_resize="zbuffer")
        steps.write_cache_split(reference, frames)

    # Synthesis, projection and audit of the world, and the reference cache.
    tests = {"test": [vars(d) for d in test]}
    write_test_split = partial(steps.write_split, split, [d.name for d in test], {d.name: d.frames for d in test})
    projected = tuple(steps.projected_folder(proj, n) for n in names)
    synthesize = partial(steps.synth_drives, synth, train + test, jobs=args.jobs)
    sweeps = tuple(steps.sweep_timestamps(steps.drive_dir(synth, d)) for d in train + test)
    project = partial(steps.project_drives, trained, proj, args.jobs)
    audit_run = partial(steps.audit_drives, trained, layout.annotated, proj, audit, args.jobs)
    audited = tuple(steps.audit_report(audit, n) for n in names)
    zbuffer, made = {"source": "annotated", "target_resize": "zbuffer", **size}, (reference, frames)
    stages = [
        Stage("synth", synthesize, sweeps, params={"train": [vars(d) for d in train]} | tests, clear=(synth,)),
        Stage("split", write_test_split, (split,), after=("synth",), params=tests),
        Stage("project", project, tuple(p / META_NAME for p in projected), after=("synth",), clear=projected),
        Stage("audit", audit_run, audited, after=("project",), clear=(audit,)),
        replace(steps.cache_stage(reference_stage, cache_reference, reference, ("synth",), zbuffer), outputs=made),
    ]
    if any(key.startswith("filtered-") for key in caches):
        filtered = [depth_maps(proj, n, VELODYNE_FILTERED) for n in names]
        project_filtered = partial(steps.project_drives, trained, proj, args.jobs, FILTER)
        params, clear = {"projection": FILTER.occlusion_filter()}, tuple(m.folder for m in filtered)
        metas = tuple(m.meta for m in filtered)
        stages.append(Stage("project-filtered", project_filtered, metas, ("synth",), params=params, clear=clear))
    # One training cache per target source and resize rule, of the reference cache's frames.
    lidar = replace(base, projected=proj, audits=audit)
    inputs = {"annotated": base, "filtered": replace(lidar, projection=FILTER)}
    for key, path in ((k, p) for k, p in caches.items() if k != REFERENCE_CACHE):
        source, resize = key.split("-")

        def make(source=source, resize=resize, path=path) -> None:
            steps.build_cache(inputs.get(source, lidar), path, source, split=frames, target_resize=resize)
            steps.require_frames_of(path, reference)

        after = (reference_stage, "audit") + (("project-filtered",) if source == "filtered" else ())
        params = {"source": source, "target_resize": resize, "frames": f"as {reference_stage}", **size}
        stages.append(steps.cache_stage(f"cache-{key}", make, path, after, params))
    shares = cache / "artifact_share.json"
    row_caches = {r.name: caches[r.cache_key(args.target_resize)] for r in study.rows}
    make_val = partial(steps.build_cache, base, val, "annotated", [d.name for d in test], target_resize="nearest")
    share_run = partial(write_artifact_shares, row_caches, proj, audit, shares)
    share_params = {"caches": {k: str(v) for k, v in row_caches.items()}}
    nearest = {"source": "annotated", "target_resize": "nearest", **size}
    stages += [
        Stage("artifact-share", share_run, (shares,), (*(f"cache-{k}" for k in caches), "audit"), params=share_params),
        steps.cache_stage("cache-val", make_val, val, ("synth",), nearest),
    ]
    # The learning curve's runs, then every row x seed, then the table.
    budget = BUDGET.with_overrides(max_steps=args.steps, **size, batch_size=args.batch, lr=args.lr)

    def train_stage(name: str, row: Row, seed: int, n_steps: int, val_every: int, metrics: Path | None = None) -> Stage:
        """A run of ``row``; with ``metrics``, evaluated on the held-out split into that file."""
        run_dir, key = work / "runs" / name, row.cache_key(args.target_resize)
        every = dict(checkpoint_every=n_steps, log_every=25, image_every=n_steps)
        opts = train_options(row, seed, n_steps, val_every, budget, args.target_resize)
        opts |= dict(val_cache=val, **every, progress=False, threads=args.threads)

        def run() -> None:
            steps.train_run(caches[key], run_dir, **opts)
            if metrics is not None:
                metrics.parent.mkdir(parents=True, exist_ok=True)
                steps.evaluate_run(run_dir / MODEL_NAME, heldout, metrics, **size)

        outputs = (run_dir / METRICS_NAME, run_dir / MODEL_NAME) if metrics is None else (metrics,)
        after = (f"cache-{key}", "cache-val") + (() if metrics is None else ("split",))
        return Stage(name, run, outputs, after=after, params=steps.train_params(opts), clear=(run_dir,))

    first, curves, results = len(stages), [], []
    for name in args.curve_rows:
        for seed in args.curve_seeds:
            stage = f"curve-{run_name(name, seed)}"
            stages.append(train_stage(stage, ROW[name], seed, args.curve_steps, args.curve_every))
            curves.append((name, work / "runs" / stage / METRICS_NAME))
    for seed in args.seeds:  # seeds outermost: an interrupted ablation has every row at its first seeds
        for row in study.rows:
            stage = run_name(row.name, seed)
            metrics = work / "metrics" / f"{stage}.json"
            stages.append(train_stage(stage, row, seed, args.steps, max(1, args.steps // 4), metrics))
            results.append((row.name, seed, metrics, work / "runs" / stage / METRICS_NAME))
    trained = tuple(s.name for s in stages[first:])
    table = (work / "ablation.md", work / "ablation_curve.png", work / "ablation.json")
    write = partial(write_table, work, results, curves, args, shares)
    stages.append(Stage("table", write, table, after=trained + ("artifact-share",), params={"trained": trained}))
    return Pipeline(work, stages)


def write_table(
    work: Path, results: list[Run], curves: list[tuple[str, Path]], args: argparse.Namespace, shares: Path | None = None
) -> None:
    """``ablation.md``, ``ablation_curve.png`` and ``ablation.json`` (every run's metrics) from the runs'
    files and, where given, :func:`write_artifact_shares`' file."""
    seeds = list(args.seeds)
    # Entry i of a row is seed seeds[i]'s run in every row (the seed-matched reading pairs them so).
    by_run = {(name, seed): path for name, seed, path, _ in results}
    rows = {
        name: [json.loads(by_run[name, seed].read_text())["mean"] for seed in seeds]
        for name in dict.fromkeys(name for name, *_ in results)
    }
    found = json.loads(shares.read_text()) if shares is not None and shares.is_file() else None
    study = STUDIES[getattr(args, "study", "paper")]
    rule = getattr(args, "target_resize", None)
    train, test = _world(args)
    encoder = BUDGET.options()["encoder"]
    halved = " and ".join(f"{100 * f:g}%" for f in TrainConfig.lr_milestones)
    recipes = "each row's recipe's rule (the paper's: zbuffer; the released: nearest)"
    resized = recipes if rule is None else f"`{rule}` for every row"
    budget = (
        f"{len(train)} training drives x {args.frames} frames (the frames with annotated maps, the same for every row), "
        f"{len(test)} held-out drives x {args.test_frames} frames; encoder `{encoder}` at {args.height}x{args.width}, "
        f"batch {args.batch}, learning rate {args.lr:g} (halved at {halved}), {args.steps} steps per run, seeds {seeds}; targets "
        f"resized by {resized}; mean ± sample standard deviation over seeds. Evaluation at the truth's full resolution, "
        f"{MAX_DEPTH_M:g} m cap, no median scaling."
    )
    results_tests = tables.claim_tests(rows, study.claims)
    reading = (
        f"Welch's t-test (scipy.stats.ttest_ind, unequal variances) of Abs Rel per claim and region; verdict *holds* / "
        f"*reversed* only where p < {tables.ALPHA:g}, else *undecided*. BH q: Benjamini-Hochberg adjusted over the {len(results_tests)} "
        "tests of this table; d: the improvement over the two rows' pooled standard deviation (Cohen's d).\n\n"
        + tables.claims_table(results_tests)
    )
    paper = study.name == "paper"
    heading = "The paper's claims and the density-versus-artifacts question" if paper else "Density versus artifacts"
    sections = [("Budget", budget)]
    if found is not None:
        sections.append(("Artifacts that survive in the targets", artifact_table(found)))
    sections.append((heading, reading))
    paired_tests = tables.paired_table(tables.claim_tests(rows, study.claims, test=tables.paired))
    sections.append(("Seed-matched comparisons (a second reading)", SEED_MATCHED + "\n\n" + paired_tests))
    curve_runs: dict[str, list[dict[int, float]]] = {}
    for name, path in curves:
        curve_runs.setdefault(name, []).append(read_curve(path))
    if curve_runs:
        figure = curve_figure(curve_runs, work / "ablation_curve.png", budget=args.steps)
        curve_text = (
            f"{', '.join(curve_runs)} trained for {args.curve_steps} steps (seeds {list(args.curve_seeds)}, otherwise the ablation's "
            f"settings), held-out Abs Rel every {args.curve_every} steps (the held-out drives' annotated maps at "
            f"{args.height}x{args.width}, Garg crop). {order_sentence(curve_runs)}\n\n"
            f"![learning curve]({figure.name})\n\n" + curve_table(curve_runs)
        )
        sections.append(("Learning curve", curve_text))
    at_budget = {name: [read_curve(j) for n, _, _, j in results if n == name] for name in rows}
    validation = (
        "Held-out Abs Rel (annotated maps at the training resolution) at a quarter, half, three quarters and "
        "the end of every run, mean ± std over seeds.\n\n" + curve_table(at_budget)
    )
    sections.append(("Validation during the ablation's runs", validation))
    sections += [(f"Held-out metrics {label}", tables.metrics_table(rows, region)) for region, label in tables.REGIONS]
    sections.append(("Abs Rel of every run", tables.per_seed_table(rows, seeds)))
    write_report(work / "ablation.md", "SemiDepth ablation in simulation", sections)
    if not curve_runs:  # the stage's outputs exist either way
        (work / "ablation_curve.png").write_bytes(b"")
    budget = dict(sorted(vars(args).items(), key=lambda kv: kv[0] in flags(RunFlags)))  # as argparse listed them
    record = {"rows": rows, "seeds": seeds, "artifact_share": found, "budget": budget | {"out": str(args.out)}}
    (work / "ablation.json").write_text(json.dumps(record, indent=1, default=str) + "\n")


SEED_MATCHED = (
    "A seed fixes the same initial weights, data order and augmentation in every row, so the rows' runs pair by seed: "
    "the per-seed differences tested against zero (scipy.stats.ttest_rel; r: the two rows' correlation across seeds, "
    "what pairing gains). BH q over the tests of this table. A second reading beside Welch's, which the verdicts "
    "above keep."
)
ASKED_ABOVE = 0.005  # the question is asked only where raw LiDAR's targets keep well above 0.5% artifacts


def artifact_table(shares: dict[str, dict]) -> str:
    """Markdown: per row, its cache's rule, targets and share of the audit's ``farther`` points, then
    whether the density-versus-artifacts question is asked at all."""
    head = (
        "| row | cache | rule | target pixels | artifact pixels | share | flagged share at full resolution |\n"
        "|---|---|---|---|---|---|---|\n"
    )
    body = "".join(
        f"| {name} | {Path(v['cache']).name} | {v['rule']} | {v['targets']:,} | {v['artifacts']:,} | {100 * v['share']:.2f}% | "
        f"{100 * v['original_share']:.2f}% |\n"
        for name, v in shares.items()
    )
    raw = [v["share"] for v in shares.values() if v["source"] == "raw"]
    if not raw:
        verdict = "No row trains on raw LiDAR, so the share of artifacts it keeps is not measured here."
    elif raw[0] > 2 * ASKED_ABOVE:
        verdict = (
            f"Raw LiDAR's targets keep {100 * raw[0]:.2f}% artifacts, well above {100 * ASKED_ABOVE:.1f}%: the rows differ "
            "in the artifacts they train on, so the question is asked."
        )
    else:
        verdict = (
            f"Raw LiDAR's targets keep only {100 * raw[0]:.2f}% artifacts (not well above {100 * ASKED_ABOVE:.1f}%): the rows "
            "barely differ in the artifacts they train on, so an *undecided* below says little about artifacts."
        )
    return (
        "The share of each row's training targets (both views, every frame) that are raw LiDAR points the audit flags "
        "`farther` than the annotated map (`kittiprep.cache.artifacts`), and the flagged share of the raw maps' points at "
        "the original resolution.\n\n" + head + body + "\n" + verdict
    )


def training_stages(pipeline: Pipeline) -> list[str]:
    """The names of the stages that train."""
    return list(pipeline.stages[-1].params["trained"])


def _run_stage(args: AblationConfig, name: str) -> None:
    build(args).run([name], args.force, restart=args.restart)  # under the parent's lock on --out


@dataclass(frozen=True, kw_only=True)
class AblationConfig(RunFlags):
    """The pipeline's options; ``threads`` and ``curve_rows`` default from the others."""

    out: Path = option(Path("runs/ablation"), help=None)
    train_drives: int = option(3, help=None)
    frames: int = option(40, help="frames per training drive")
    test_drives: int = option(2, help=None)
    test_frames: int = option(16, help="frames per held-out drive")
    steps: int = option(BUDGET["max_steps"], help="steps per run (default {default}: chosen from the learning curve)")
    batch: int = option(BUDGET["batch_size"], help=None)
    height: int = option(BUDGET["height"], help=None)
    width: int = option(BUDGET["width"], help=None)
    lr: float = option(BUDGET["lr"], help=None)
    seeds: tuple[int, ...] = option((0, 1, 2, 3, 4), help=None)
    study: str = option(
        "paper",
        help="paper: the seven rows of the paper's claims (default); density: raw, audited, filtered and annotated "
        "targets with the released recipe (density versus artifacts; use it with --target-resize nearest)",
        choices=list(STUDIES),
    )
    target_resize: str | None = option(
        None,
        help="resize every row's training targets by this rule (zbuffer keeps the nearest point per pixel; nearest "
        "samples, as the released code, so the artifacts survive in proportion); default: each row's recipe's rule",
        choices=list(TARGET_RESIZES),
    )
    curve_rows: tuple[str, ...] | None = option(
        None, help="rows of the learning curve (default: the study's)", choices=list(ROW), tags={ANY}
    )
    curve_seeds: tuple[int, ...] = option((0, 1), help=None, tags={ANY})
    curve_steps: int = option(1200, help=None)
    curve_every: int = option(100, help=None)
    parallel: int = option(1, help="training runs at a time (processes)")
    threads: int | None = option(None, help="CPU threads per run (default: cores / --parallel)")
    jobs: int = option(2, help="workers of synth, project, audit and cache")

    def __post_init__(self) -> None:
        if self.parallel < 1:
            raise ValueError(f"--parallel: expected >= 1, got {self.parallel}")
        if self.threads is None:
            object.__setattr__(self, "threads", max(1, (os.cpu_count() or 1) // self.parallel))
        study = STUDIES[self.study]
        if self.curve_rows is None:
            object.__setattr__(self, "curve_rows", study.curve_rows)
        rows = [r.name for r in study.rows]
        if outside := [n for n in self.curve_rows if n not in rows]:
            raise ValueError(f"--curve-rows: {outside} are not rows of --study {self.study} ({', '.join(rows)})")


def parser() -> argparse.ArgumentParser:
    return command(AblationConfig, "python -m pipelines ablation", __doc__)


def parse_args(argv: list[str] | None = None) -> AblationConfig:
    return parse(parser(), AblationConfig, argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    with pipeline_lock(args.out):
        pipeline = build(args)
        run = partial(pipeline.run, force=args.force, restart=args.restart)
        if args.parallel == 1 or args.only:
            run(args.only)
        else:  # the runs in parallel processes, between the stages before them and the table
            from kittiprep.stage_runner import worker_pool

            runs, stage = training_stages(pipeline), {s.name: s for s in pipeline.stages}
            run([n for n in stage if n not in (*runs, "table")])
            pending = [n for n in runs if args.force or not pipeline.is_complete(stage[n])[0]]
            with worker_pool(args.parallel) as pool:
                pool(delayed(_run_stage)(args, n) for n in pending)
            run(["table"])
    print(f"table: {args.out / 'ablation.md'}")
    return 0
