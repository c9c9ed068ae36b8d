"""``python -m pipelines demo``: the whole chain on a small synthetic world, on a CPU.

synth (three training drives and a held-out drive; the colour cameras only: nothing
downstream reads the greyscale pair) ->
project (the training drives' scans into both cameras) -> audit-occlusions (those maps
against the annotated maps: occlusion flags) -> cache (``audited`` targets: project's maps
minus the audit's ``farther`` pixels) -> train (light encoder, reduced resolution, a few
minutes, scoring the held-out drive as it goes: ``semidepth train --val-cache``) -> evaluate
(against the held-out drive's annotated maps and its dense truth, plain and with Monodepth's
post-processing) -> baseline (the image-blind baseline of the training drives' projected maps,
scored on the held-out drive as the network is) -> report.md (with the
held-out frames side by side: input, predicted depth, dense truth, error map; and the curves
of the training loss and the held-out Abs Rel). Each stage reads the previous stage's files,
and the stage runner redoes a stage when they change.

The training settings are the trainer's ``demo`` preset (:data:`semidepth.train.config.DEMO`),
chosen to learn within a few CPU minutes (``bench/results/demo.md``); the options below
override its fields, and the report states each of them.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import dataclass, replace
from functools import partial
from pathlib import Path

from kitbase.options import option
from kitbase.protocol import MAX_DEPTH_M
from kittiprep.io.layout import META_NAME, SynthRoot
from pipelines import report as rep
from pipelines import steps
from pipelines.stages import Pipeline, RunFlags, Stage, command, parse, pipeline_lock
from pipelines.steps import overrides
from semidepth.train.config import DEMO, Preset, overridden
from semidepth.train.loop import METRICS_NAME
from semidepth.train.session import CONFIG_NAME, MODEL_NAME

SynthDrive = steps.SynthDrive
# Three training drives: fewer overfit (bench/results/demo.md, "How the settings were chosen").
TRAIN = (SynthDrive("9001", 40, 0), SynthDrive("9003", 40, 2), SynthDrive("9005", 40, 4))
TEST = SynthDrive("9002", 18, 1)
HELDOUT_PICTURES = 4
# The demo's synth leaves out image_00/01: no stage reads them (SynthConfig.gray_cameras).
GRAY_CAMERAS = False


def train_options(training: Preset, val_cache: Path, seed: int = 0, threads: int | None = None) -> dict:
    """The demo's TrainConfig fields (but ``out``, ``cache``): the preset's, the held-out cache, seed, threads."""
    return training.options() | dict(val_cache=val_cache, seed=seed, threads=threads)


def build(
    work: Path, training: Preset, jobs: int, train_drives: tuple[SynthDrive, ...] = TRAIN, test_drive: SynthDrive = TEST
) -> Pipeline:
    """The demo's stages: the training drives and the held-out drive, trained as ``training`` says."""
    height, width = training["height"], training["width"]
    synth, proj, audit, cache = work / "synth", work / "projected", work / "audit", work / "cache"
    trained, names = [steps.drive_dir(synth, d) for d in train_drives], [d.name for d in train_drives]
    layout = SynthRoot(synth)
    raw, annotated, truth = layout.raw, layout.annotated, layout.truth
    run_dir, metrics, split = work / "run", work / "metrics.json", work / "test_split.txt"
    metrics_pp, model, log = work / "metrics_post_processed.json", run_dir / MODEL_NAME, run_dir / METRICS_NAME
    train_split, blind, blind_metrics = work / "train_split.txt", work / "image_blind.npy", work / "image_blind.json"
    target_resize = training["target_resize"]  # the recipe's: the training cache is built by its rule
    train_cache, val_cache = cache / "train.h5", cache / "val.h5"
    base = steps.CacheInputs(raw, annotated, height, width, jobs)
    size = {"height": height, "width": width}
    test, heldout = test_drive.name, steps.Scoring(raw, annotated, split, truth)

    def write_test_split() -> None:
        steps.write_split(split, [test], {test: test_drive.frames})

    def evaluate() -> None:
        write_test_split()
        steps.evaluate_run(model, heldout, metrics, height, width)
        steps.evaluate_run(model, heldout, metrics_pp, height, width, post_process=True)

    def baseline() -> None:
        steps.write_split(train_split, names, {d.name: d.frames for d in train_drives})
        write_test_split()
        steps.image_blind_baseline(proj, train_split, blind)
        steps.evaluate_depth_file(blind, heldout, blind_metrics)

    def report() -> None:
        from semidepth.evaluation.frames import items_from_split

        m, pp, blind_m = (json.loads(p.read_text()) for p in (metrics, metrics_pp, blind_metrics))
        config = json.loads((run_dir / CONFIG_NAME).read_text())
        items, _ = items_from_split(raw, annotated, split, truth)
        step = max(1, len(items) // HELDOUT_PICTURES)
        shown = [(it.name, it.image, it.dense) for it in items[::step][:HELDOUT_PICTURES] if it.dense is not None]
        figure, _ = rep.heldout_figure(model, shown, work / "heldout.png", height, width)
        dense, sparse = m["mean"]["dense"]["abs_rel"], m["mean"]["sparse"]["abs_rel"]
        blind_sparse = blind_m["mean"]["sparse"]["abs_rel"]
        label = "image-blind baseline vs annotated maps"
        curves = rep.learning_curves(log, work / "learning.png", dense, blind_sparse, baseline_label=label)
        rows = {f"{k} ({m['images']} images)": v for k, v in m["mean"].items()}
        rows.update({f"{k}, post-processed": v for k, v in pp["mean"].items()})
        rows[f"image-blind baseline, sparse ({blind_m['images']} images)"] = blind_m["mean"]["sparse"]
        frames = sum(d.frames for d in train_drives)
        result = (
            rep.baseline_line(sparse, blind_sparse, f"the annotated maps of {test} (Garg crop)")
            + f"\n\nAgainst the dense truth (whole image, {MAX_DEPTH_M:g} m cap) the network's Abs Rel is "
            f"**{dense:.3f}**; with Monodepth's post-processing (`--post-process`): "
            f"{pp['mean']['dense']['abs_rel']:.3f}. The image-blind baseline is the per-pixel median of the "
            f"training drives' projected LiDAR depth (camera 2), the same prediction for every frame."
        )
        learning = (
            "Left: the total training loss per step. Right: the held-out drive's Abs Rel during training "
            f"(`--val-cache`, every {training['val_every']} steps: its annotated maps at {height}x{width}, Garg crop), "
            "the final evaluation against its dense truth (full resolution, whole image), and the image-blind "
            "baseline against its annotated maps.\n\n"
            f"![learning curves]({curves.name})\n\n" + rep.validation_table(log)
        )
        pictures = (
            "Frames of the held-out drive (never trained on). Columns: the input, the predicted depth, the dense "
            "truth (both as inverse depth on one scale per row, near = bright), and the relative error "
            f"|pred - truth| / truth.\n\n![held-out frames]({figure.name})"
        )
        evaluation = (
            f"{MAX_DEPTH_M:g} m cap, no median scaling. `sparse`: against the annotated maps, Garg crop; "
            "`dense`: against the synthetic dense truth, whole image; `beyond_lidar`: dense truth above the LiDAR's reach. "
            "`post-processed`: the same with Monodepth's post-processing (the mirrored image predicted too and blended in). "
            "`image-blind baseline`: scored like the network's `sparse` row.\n\n" + rep.metrics_table(rows)
        )
        audits = "\n\n".join(f"{n}:\n\n" + rep.audit_section(steps.flags_folder(audit, n)) for n in names)
        sections = [
            ("What ran", rep.training_section(config, " and ".join(names), frames, test, test_drive.frames, log)),
            ("Result", result),
            ("Learning", learning),
            ("Held-out frames", pictures),
            ("Evaluation on the held-out drive", evaluation),
            ("Occlusion audit of the training drives", audits),
        ]
        rep.write_report(work / "report.md", "SemiDepth demo on the synthetic world", sections)

    lidar = replace(base, projected=proj, audits=audit)
    maps = tuple(steps.projected_folder(proj, n) for n in names)
    train_params = {**size, "source": "audited", "target_resize": target_resize}
    train_inputs = tuple(p for m, n in zip(maps, names) for p in (m, steps.flags_folder(audit, n)))
    make_train_cache = partial(steps.build_cache, lidar, train_cache, "audited", names, target_resize=target_resize)
    make_val_cache = partial(steps.build_cache, base, val_cache, "annotated", [test])

    drives = [*train_drives, test_drive]
    synthesize = partial(steps.synth_drives, synth, drives, jobs=jobs, gray_cameras=GRAY_CAMERAS)
    sweeps = tuple(steps.sweep_timestamps(steps.drive_dir(synth, d)) for d in drives)
    made = {"drives": [vars(d) for d in drives], "gray_cameras": GRAY_CAMERAS}
    project = partial(steps.project_drives, trained, proj, jobs)
    audit_run = partial(steps.audit_drives, trained, annotated, proj, audit, jobs)
    audited = tuple(steps.audit_report(audit, n) for n in names)
    stages = [
        Stage("synth", synthesize, sweeps, params=made, clear=(synth,)),
        Stage("project", project, tuple(m / META_NAME for m in maps), after=("synth",), clear=(proj,)),
        Stage("audit", audit_run, audited, after=("project",), inputs=maps, clear=(audit,)),
        steps.cache_stage("cache", make_train_cache, train_cache, ("audit",), train_params, inputs=train_inputs),
        steps.cache_stage("cache-val", make_val_cache, val_cache, ("synth",), {**size, "source": "annotated"}),
        steps.train_stage("train", train_cache, run_dir, train_options(training, val_cache), ("cache", "cache-val")),
        Stage("evaluate", evaluate, (metrics, metrics_pp), after=("train",)),
        Stage("baseline", baseline, (blind, blind_metrics), after=("project",), inputs=maps),
        Stage("report", report, (work / "report.md",), after=("audit", "evaluate", "baseline")),
    ]
    return Pipeline(work, stages)


@dataclass(frozen=True, kw_only=True)
class DemoConfig(RunFlags):
    """The demo's options; each training option (None: the preset's) overrides a field of the demo preset."""

    out: Path = option(Path("runs/demo"), help=None)
    steps: int | None = overrides(DEMO, "steps", "training steps, the demo's budget (bench/results/demo.md)")
    height: int | None = overrides(DEMO, "height", "training height")
    width: int | None = overrides(DEMO, "width", "training width")
    batch: int | None = overrides(DEMO, "batch", "stereo pairs per step")
    recipe: str | None = overrides(DEMO, "recipe")
    lidar_weight: float | None = overrides(DEMO, "lidar_weight")
    lr: float | None = overrides(DEMO, "lr")
    val_every: int | None = overrides(DEMO, "val_every", "held-out validation period in steps")
    jobs: int = option(2, help=None)

    def __post_init__(self) -> None:
        self.training()

    def training(self) -> Preset:
        """The demo preset with the training options given on top (ValueError naming the option)."""
        return overridden(DEMO, self, steps.preset_options(DemoConfig))


def parser() -> argparse.ArgumentParser:
    return command(DemoConfig, "python -m pipelines demo", __doc__)


def main(argv: list[str] | None = None) -> int:
    args = parse(parser(), DemoConfig, argv)
    t0 = time.perf_counter()
    with pipeline_lock(args.out):
        build(args.out.resolve(), args.training(), args.jobs).run(args.only, args.force, restart=args.restart)
    print(f"demo finished in {time.perf_counter() - t0:.0f} s: {args.out / 'report.md'}")
    return 0
