"""``python -m pipelines kitti``: the paper's setting on real KITTI.

project -> audit the training drives that have annotated maps (in parallel through joblib;
``--dask ADDRESS`` runs them on a Dask cluster through joblib's Dask backend; the audit reads
project's maps and leaves occlusion flags) -> cache the training split (``--source``: the
paper's annotated targets by default; ``raw`` and ``audited`` read project's maps, ``audited``
also the audit's flags) -> train (``--preset``, the trainer's ``paper`` by default: ResNet50,
256 x 512, 25 epochs, batch 8, lr 1e-4; ``real-small`` fits a CPU; each training option given
overrides the preset) -> evaluate the test split on two named protocols (``semidepth``: the
annotated maps, the paper's Table 1; ``eigen``: monodepth2's, the raw scan as its
``export_gt_depth.py`` makes it; both Garg crop, 80 m, each image at its own size, as
``semidepth evaluate --protocol`` scores them) beside the image-blind baseline (at each pixel,
the median of the training frames' projected LiDAR depth: what a network that ignored its
image could learn at best) -> report.md (the audit's Table-1 rows, the learning curves,
held-out frames at their own size, the two tables with the baseline and whether the network
beat it).

Several ``--raw`` (and ``--annotated``) roots are read as one, the drives of each: a drive
must be in one root only, and a date's calibration files the same in every root that has it.

Before any stage runs, the frames each stage can use are counted (as ``kittiprep inspect``
counts them): a split no stage can use, or a training cache smaller than one batch, stops
in one line. With the Eigen split expect ~175 GB of raw data plus ~14 GB for the annotated
maps; the cache of eigen_zhou at 256 x 512 is {eigen_zhou}; training takes days on a CPU,
about a day on one modern GPU.

{rule}
"""

from __future__ import annotations

import argparse
import json
import shutil
import textwrap
from dataclasses import dataclass, replace
from functools import partial
from pathlib import Path

from kitbase.console import USER_ERRORS
from kitbase.options import option
from kittiprep.cache.config import CacheConfig
from kittiprep.cache.schema import eigen_zhou_size
from kittiprep.cache.source import SOURCES, TargetSource
from kittiprep.io.layout import DEPTH_SUBSETS, GROUNDTRUTH, META_NAME, DrivePaths, find_depth_maps
from kittiprep.io.splits import read_split
from kittiprep.lidar_maps import ProjectionSpec
from pipelines import report as rep
from pipelines import steps
from pipelines.stages import RERUN_RULE, Pipeline, RunFlags, Stage, command, parse, pipeline_lock
from pipelines.steps import overrides
from semidepth.evaluation.protocol import PAPER_TABLE1, PROTOCOLS
from semidepth.train.config import PAPER, PRESETS, Preset, overridden, preset
from semidepth.train.loop import METRICS_NAME
from semidepth.train.runtime import MAX_AUTO_WORKERS
from semidepth.train.session import CONFIG_NAME, MODEL_NAME

HELDOUT_PICTURES = 3
# The report's two tables, each a protocol `semidepth evaluate --protocol NAME` scores the same way.
REPORT_PROTOCOLS = ("semidepth", "eigen")
PAPER_PROTOCOL = "semidepth"  # the protocol of the paper's Table 1, printed beside its table
TRUTH_WORDS = {
    "semidepth": "the annotated maps (protocol semidepth)",
    "eigen": "raw LiDAR (protocol eigen: monodepth2's export_gt_depth.py truth)",
}


def metrics_path(work: Path, protocol: str, what: str = "network") -> Path:
    """Where the evaluation of ``what`` (``network`` or ``image_blind``) on ``protocol`` is written."""
    if what == "network":
        return work / ("metrics.json" if protocol == PAPER_PROTOCOL else f"metrics_{protocol}.json")
    return work / f"{what}_{protocol}.json"


def training(args: argparse.Namespace) -> Preset:
    """The ``--preset`` with every training option given on top (ValueError naming the option)."""
    return overridden(preset(getattr(args, "preset", PAPER.name)), args, steps.preset_options(KittiConfig))


def train_options(args: argparse.Namespace) -> dict:
    """The run's TrainConfig fields (but ``out``, ``cache``): :func:`training`'s, the resolution always stated."""
    chosen = training(args)
    return chosen.options() | {name: chosen[name] for name in ("height", "width")}


def check_frames(
    raw: Path, annotated: Path, train_split: Path, test_split: Path, source: str, deskew: bool | None, batch_size: int
) -> dict[str, int]:
    """Stage -> frames it can use (``kittiprep inspect``'s count; ``evaluate``: of the test split). ValueError: a
    stage can use none of its split's frames, or the training cache would hold fewer samples than one batch;
    KittiFormatError: a root or split file missing or malformed."""
    from kittiprep.inventory.report import cache_frames, cache_stages, stage_use
    from kittiprep.inventory.scan import scan_root
    from kittiprep.raw_drive import NO_PACKET, NO_PACKET_HINT

    train_frames, test_frames = list(read_split(train_split).frames), list(read_split(test_split).frames)  # cheap first
    inv = scan_root(raw, annotated)
    if deskew is False:  # frames without an OXTS packet are projected as they are
        inv = replace(inv, drives={k: replace(f, oxts=None) for k, f in inv.drives.items()})
    counts = {}
    # The ``kittiprep inspect`` stages the training frames go through for ``source``.
    needed = ("project", *(("audit-occlusions",) if TargetSource(source).audited else ()), *cache_stages(source))
    checks = ((train_split, train_frames, needed), (test_split, test_frames, ("evaluate",)))
    for split, frames, stages in checks:
        for use in (u for u in stage_use(inv, frames) if u.stage in stages):
            counts[use.stage] = use.usable
            if use.usable == 0:
                why = ", ".join(f"{k} {v}" for k, v in use.reasons.items())
                hint = f"; {NO_PACKET_HINT}" if NO_PACKET in use.reasons else ""
                raise ValueError(f"{split}: {use.stage} can use none of its {len(frames)} frames (not: {why}{hint})")
    cached = cache_frames(inv, train_frames, source)
    if cached < batch_size:
        raise ValueError(
            f"{train_split}: the training cache would hold {cached} samples, fewer than one batch of {batch_size} "
            f"(give a smaller --batch-size)"
        )
    return counts


def input_roots(args: KittiConfig) -> tuple[Path, Path]:
    """The raw and annotated roots the stages read: the one given, or a view of several (:func:`steps.merged_root`)."""
    work = args.out.resolve()
    return (
        steps.merged_root([r.resolve() for r in args.raw], work / "inputs" / "raw"),
        steps.merged_root([r.resolve() for r in args.annotated], work / "inputs" / "annotated"),
    )


def build(args: KittiConfig) -> Pipeline:
    work, (raw, annotated), split, test = args.out.resolve(), input_roots(args), args.train_split, args.test_split
    raw_roots, annotated_roots = tuple(r.resolve() for r in args.raw), tuple(r.resolve() for r in args.annotated)
    names = sorted({(f.date, f.drive) for f in read_split(split).frames})
    drives = [p.root for p in (DrivePaths.in_raw(raw, date, drive) for date, drive in names) if p.root.is_dir()]
    # The audit runs only on the drives the annotated maps' root holds.
    audited = [d for d in drives if find_depth_maps(annotated, d.name, GROUNDTRUTH, DEPTH_SUBSETS) is not None]
    proj, audit, cache, run_dir = work / "projected", work / "audit", work / "cache" / "train.h5", work / "run"
    opts = train_options(args)
    height, width = opts["height"], opts["width"]
    target_resize = training(args)["target_resize"]  # the run's rule: its cache is built by it
    truth = args.truth.resolve() if args.truth else None
    projection = ProjectionSpec(deskew=args.deskew)
    blind, model = work / "image_blind.npy", run_dir / MODEL_NAME

    src = TargetSource(args.source)
    projected = src.uses_lidar and not src.filtered  # 'filtered' projects here, with the occlusion filter
    lidar = dict(projected=proj if projected else None, audits=audit if src.audited else None)
    inputs = steps.CacheInputs(raw, annotated, height, width, max(args.jobs, 0), projection=projection, **lidar)
    cache_run = partial(steps.build_cache, inputs, cache, args.source, [d.name for d in drives], split, target_resize)

    net_metrics = tuple(metrics_path(work, k) for k in REPORT_PROTOCOLS)
    blind_metrics = tuple(metrics_path(work, k, "image_blind") for k in REPORT_PROTOCOLS)

    def evaluate():
        for name, out in zip(REPORT_PROTOCOLS, net_metrics):
            steps.evaluate_run(model, steps.Scoring(raw, annotated, test, truth, PROTOCOLS[name]), out, height, width)

    def baseline():
        steps.image_blind_baseline(proj, split, blind)
        for name, out in zip(REPORT_PROTOCOLS, blind_metrics):
            steps.evaluate_depth_file(blind, steps.Scoring(raw, annotated, test, protocol=PROTOCOLS[name]), out)

    def report():
        audits = {d.name: steps.audit_report(audit, d.name) for d in audited}
        write_kitti_report(args, (raw, annotated), audits)

    deskew = {"deskew": args.deskew}
    cache_params = {"source": args.source, "height": height, "width": width, "target_resize": target_resize, **deskew}
    maps = tuple(steps.projected_folder(proj, d.name) for d in drives)
    flags = tuple(steps.flags_folder(audit, d.name) for d in audited)
    pool = (args.jobs, args.dask)  # of the per-drive stages: joblib's workers, the Dask scheduler
    project = partial(steps.per_drive, lambda d: steps.project_drives([d], proj, 1, projection), drives, *pool)
    audit_run = partial(
        steps.per_drive, lambda d: steps.audit_drives([d], annotated, proj, audit, 1, projection), audited, *pool
    )
    audited_maps = tuple(steps.projected_folder(proj, d.name) for d in audited)
    reports = tuple(steps.audit_report(audit, d.name) for d in audited)
    protocols = {"protocols": list(REPORT_PROTOCOLS)}
    scored = {"truth": str(truth) if truth else None} | protocols
    cache_inputs = (*annotated_roots, split, *maps, *flags)
    stages = [
        Stage("project", project, tuple(m / META_NAME for m in maps), inputs=raw_roots, params=deskew, clear=(proj,)),
        Stage("audit", audit_run, reports, ("project",), (*annotated_roots, *audited_maps), deskew, clear=(audit,)),
        steps.cache_stage("cache", cache_run, cache, ("audit",), cache_params, cache_inputs),
        steps.train_stage("train", cache, run_dir, opts, after=("cache",)),
        Stage("evaluate", evaluate, net_metrics, ("train",), (test,), scored),
        Stage("baseline", baseline, (blind, *blind_metrics), ("project",), (split, test, *maps), protocols),
        Stage("report", report, (work / "report.md",), after=("evaluate", "baseline", "audit")),
    ]
    return Pipeline(work, stages)


def _protocol(m: dict) -> str:
    p = m["protocol"]
    low, high = p["depth_range_m"]
    scored = "every pixel with truth" if p.get("truth_range") == "positive" else f"truth within {low:g}-{high:g} m"
    named = f"Protocol `{p['name']}` ({p['whose']}). " if "name" in p else ""  # metrics from before names
    missing = f", {len(m['missing'])} not ({', '.join(sorted(set(m['missing'].values())))})" if m["missing"] else ""
    return (
        f"{named}Truth: {p['what']}; {p['crop']} crop, {scored}, each image at its own size, "
        f"scaling `{p['scaling']}`. {m['images']} images scored{missing}."
    )


def _plural(n: int, word: str) -> str:
    return f"{n} {word}" + ("" if n == 1 else "s")


def run_length(config: dict) -> str:
    """A run's length as its config bounds it: ``150 steps``, ``25 epochs``, or both (whichever ends first)."""
    n_steps, epochs = config.get("max_steps"), config.get("epochs")
    if n_steps and epochs:
        return f"{_plural(epochs, 'epoch')} or {_plural(n_steps, 'step')}, whichever ends first"
    return _plural(n_steps, "step") if n_steps else _plural(epochs, "epoch")


def write_kitti_report(args: KittiConfig, roots: tuple[Path, Path], audits: dict[str, Path]) -> Path:
    """``report.md`` of a finished run; ``roots``: the raw and annotated roots read; ``audits``: drive -> report."""
    from semidepth.evaluation.frames import items_from_split
    from semidepth.evaluation.image_blind import spaced

    (raw, annotated), train_split, test_split, deskew = roots, args.train_split, args.test_split, args.deskew
    work, run_dir = args.out.resolve(), args.out.resolve() / "run"
    config = json.loads((run_dir / CONFIG_NAME).read_text())
    net = {k: json.loads(metrics_path(work, k).read_text()) for k in REPORT_PROTOCOLS}
    blind = {k: json.loads(metrics_path(work, k, "image_blind").read_text()) for k in REPORT_PROTOCOLS}
    train, test = read_split(train_split), read_split(test_split)
    sparse = {k: (net[k]["mean"]["sparse"]["abs_rel"], blind[k]["mean"]["sparse"]["abs_rel"]) for k in net}
    lines = {k: rep.baseline_line(*sparse[k], TRUTH_WORDS[k]) for k in REPORT_PROTOCOLS}
    label = "evaluation vs annotated maps"
    curves = rep.learning_curves(run_dir / METRICS_NAME, work / "learning.png", *sparse[PAPER_PROTOCOL], label)
    items, _ = items_from_split(raw, annotated, test_split)
    shown = [(it.name, it.image, it.gt) for it in spaced(items, HELDOUT_PICTURES)]
    pictures = rep.heldout_pictures(run_dir / MODEL_NAME, shown, work, config["height"], config["width"])
    tname, ename = (f"{p.parent.name}/{p.name}" for p in (train_split, test_split))  # as a user names them
    about_paper = " `paper`: the SemiDepth paper's Table 1 on the Eigen test frames (not these frames unless the split is theirs)."

    def table(name: str) -> str:
        rows = {f"network, {key} ({net[name]['images']} images)": v for key, v in net[name]["mean"].items()}
        rows[f"image-blind baseline ({blind[name]['images']} images)"] = blind[name]["mean"]["sparse"]
        paper = name == PAPER_PROTOCOL
        table = rep.metrics_table(rows, paper=PAPER_TABLE1 if paper else None)
        return f"{_protocol(net[name])}\n\n{table}\n{lines[name]}" + (about_paper if paper else "")

    train_drives = {(f.date, f.drive) for f in train.frames}
    compensation = "where OXTS exists" if deskew is None else ("on" if deskew else "off")
    protocols = " and ".join(f"`{k}`" for k in REPORT_PROTOCOLS)
    ran = (
        f"- Training: `{tname}` ({_plural(len(train.frames), 'frame')} of {_plural(len(train_drives), 'drive')}), "
        f"targets `{args.source}`, motion compensation {compensation}.\n"
        f"- Network: {config['encoder']} at {config['height']}x{config['width']}, batch {config['batch_size']}, "
        f"{run_length(config)}, recipe `{config['recipe']}`, learning rate {config['lr']:g}, seed {config['seed']}.\n"
        f"- Test: `{ename}` ({_plural(len(test.frames), 'frame')}), scored on protocols {protocols} "
        f"(as `semidepth evaluate --protocol` scores them); the image-blind baseline is the per-pixel "
        f"median of the training frames' projected LiDAR depth (camera 2, full size; the row's median where no frame had a point), "
        f"scored like the network."
    )
    audited = (
        "Raw LiDAR against the annotated maps, over the pixels both have (`kittiprep audit-occlusions`).\n\n"
        + rep.audit_table(audits)
        if audits
        else f"None of the training drives of `{tname}` has annotated maps under {annotated.name}/: the audit runs only where they exist."
    )
    sections = [
        ("What ran", ran),
        ("Result", "\n\n".join(lines.values())),
        (
            "Learning",
            f"The total training loss per step; right: the final evaluation against the annotated maps of `{ename}` "
            f"and the image-blind baseline's.\n\n![learning curves]({curves.name})",
        ),
        (
            f"Held-out frames of {ename}",
            "Each at its own size: the input, the predicted depth, the annotated truth's points (both as "
            "inverse depth on one scale, near = bright) and the relative error at those points.\n\n"
            + "\n\n".join(f"![{p.stem}]({p.name})" for p, _ in pictures),
        ),
        *((f"Evaluation on {ename} against {TRUTH_WORDS[k]}", table(k)) for k in REPORT_PROTOCOLS),
        ("Occlusion audit of the training drives (Table 1's raw LiDAR row)", audited),
    ]
    out = work / "report.md"
    rep.write_report(out, f"SemiDepth on KITTI: trained on {tname}, tested on {ename}", sections)
    return out


DESKEW = "deskew"  # the mutually exclusive group of --deskew and --no-deskew


@dataclass(frozen=True, kw_only=True)
class KittiConfig(RunFlags):
    """The pipeline's options; each training option (None: the preset's) overrides a field of ``--preset``."""

    raw: tuple[Path, ...] = option(help="KITTI raw roots (<date>/<drive>_sync), one or several")
    annotated: tuple[Path, ...] = option(help="data_depth_annotated roots, one or several")
    train_split: Path = option(help="e.g. splits/eigen_zhou/train_files.txt")
    test_split: Path = option(help="e.g. splits/eigen/test_files.txt (652 of 697 have annotated maps)")
    out: Path = option(Path("runs/kitti"), help=None)
    source: str = option(
        CacheConfig.source,
        help="training targets (default {default}, the paper's); raw and audited read project's maps, audited the audit's flags",
        choices=SOURCES,
    )
    deskew: bool | None = option(
        None,
        help="motion-compensate the scans in project, audit and cache (default: where OXTS exists)",
        group=DESKEW,
        switch=True,
    )
    no_deskew: bool = option(
        False, help="project the scans as they are (keeps frames without an OXTS packet)", group=DESKEW, switch=True
    )
    preset: str = option(
        PAPER.name,
        help="the training preset the options below override (default {default}; real-small: a CPU-sized run)",
        choices=list(PRESETS),
    )
    encoder: str | None = overrides(
        PAPER, "encoder", "resnet50 or resnet18 (the paper's), tv-resnet18 or tv-resnet50 (torchvision's)"
    )
    height: int | None = overrides(PAPER, "height", "cache and network height (a multiple of 64)")
    width: int | None = overrides(PAPER, "width", "cache and network width (a multiple of 64)")
    epochs: int | None = overrides(PAPER, "epochs", "passes over the training split (none with --steps alone)")
    steps: int | None = overrides(PAPER, "steps", "the run's length in steps (alone: no epoch bound)")
    batch_size: int | None = overrides(PAPER, "batch_size", "stereo pairs per step")
    recipe: str | None = overrides(PAPER, "recipe")
    lidar_weight: float | None = overrides(PAPER, "lidar_weight")
    lr: float | None = overrides(PAPER, "lr")
    seed: int | None = overrides(PAPER, "seed", "seeds the weights, the data order and the augmentation")
    workers: int | None = overrides(
        PAPER,
        "workers",
        "DataLoader workers (default: chosen for the device: none on a CPU, the free cores less "
        f"one, up to {MAX_AUTO_WORKERS}, with CUDA)",
    )
    threads: int | None = overrides(PAPER, "threads", "intra-op CPU threads of training (default: torch's)")
    truth: Path | None = option(None, help="dense truth root (a synthetic mirror's truth/): also scored where present")
    jobs: int = option(-1, help="parallel drives (joblib)")
    dask: str | None = option(None, help="Dask scheduler address for the per-drive stages")

    def __post_init__(self) -> None:
        if self.no_deskew:
            object.__setattr__(self, "deskew", False)


def parser() -> argparse.ArgumentParser:
    about = __doc__.format(eigen_zhou=eigen_zhou_size(), rule=textwrap.fill(RERUN_RULE, 92))
    return command(KittiConfig, "python -m pipelines kitti", about, exclusive=DESKEW)


def parse_args(argv: list[str] | None = None) -> KittiConfig:
    return parse(parser(), KittiConfig, argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    batch = training(args)["batch_size"]
    out_made = not args.out.exists()
    try:
        check_frames(*input_roots(args), args.train_split, args.test_split, args.source, args.deskew, batch)
    except (*USER_ERRORS, KeyboardInterrupt):
        if out_made and args.out.exists():  # nothing but the view of several roots was written
            shutil.rmtree(args.out)
        raise
    with pipeline_lock(args.out):
        build(args).run(args.only, args.force, restart=args.restart)
    return 0
