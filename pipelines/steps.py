"""The stages pipelines are made of, as functions over typed configurations."""

from __future__ import annotations

import json
import shutil
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

from joblib import delayed

from kitbase.atomic import atomic_path, write_text_atomic
from kitbase.options import flag_name, option, reader, tagged
from kittiprep.io.layout import VELODYNE_RAW, DrivePaths, SynthRoot, audit_folder, depth_maps, drive_name
from kittiprep.io.layout import audit_report as audit_report
from kittiprep.io.splits import FrameRef, read_split, split_line
from kittiprep.lidar_maps import ProjectionSpec
from kittiprep.synth.kitti_calib import DEFAULT_DATE as DATE  # the synthetic drives' recording day
from pipelines.stages import Stage
from semidepth.evaluation.protocol import DEFAULT_PROTOCOL, PROTOCOLS, Protocol
from semidepth.train.config import Preset, PresetOption, TrainConfig

PRESET = "preset"  # the tag of a pipeline's option that overrides a field of its preset
TRAINS = {"steps": "max_steps", "batch": "batch_size"}  # such options named otherwise than their field
# The loss options every pipeline offers over its preset.
RECIPE_HELP = {
    "recipe": "loss recipe, paper or released",
    "lidar_weight": "LiDAR term weight l3, in place of the recipe's (150 paper, 15 released)",
    "lr": "initial learning rate",
}


def overrides(base: Preset, name: str, help: str | None = None) -> Any:
    """Option ``name`` overriding TrainConfig's ``TRAINS.get(name, name)``: None (``base``'s value) unless given,
    read as ``semidepth train`` reads it; ``help`` (default :data:`RECIPE_HELP`'s) gets ``base``'s value."""
    field = TRAINS.get(name, name)
    default = "" if base[field] is None else f" (default {base[field]}, the {base.name} preset's)"
    return option(None, help=(help or RECIPE_HELP[name]) + default, read=reader(TrainConfig, field), tags={PRESET})


def preset_options(cls: type) -> tuple[PresetOption, ...]:
    """The :func:`overrides` fields of ``cls`` as :func:`semidepth.train.config.overridden` takes them."""
    return tuple(PresetOption(flag_name(cls, n), TRAINS.get(n, n)) for n in tagged(cls, PRESET))


@dataclass(frozen=True)
class SynthDrive:
    drive: str
    frames: int
    seed: int

    @property
    def name(self) -> str:
        return drive_name(DATE, self.drive)


def drive_dir(root: Path, drive: SynthDrive) -> Path:
    """The raw drive folder of a synthetic drive written under ``root``."""
    return SynthRoot(root).drive(DATE, drive.name).root


def sweep_timestamps(drive: Path) -> Path:
    """A raw drive's ``velodyne_points/timestamps.txt`` (written last by ``kittiprep synth``)."""
    return DrivePaths(drive).scan_timestamps()


def synth_drives(root: Path, drives: list[SynthDrive], jobs: int = 2, gray_cameras: bool = True) -> None:
    """Generate the drives not complete under ``root`` (an unfinished one again), one per single-process worker."""
    from kittiprep.stage_runner import worker_pool
    from kittiprep.synth.config import SynthConfig
    from kittiprep.synth.drive import generate

    drives = [d for d in drives if not sweep_timestamps(drive_dir(root, d)).is_file()]
    if not drives:
        return
    common = dict(out=root, jobs=1 if len(drives) > 1 else 0, overwrite=True, gray_cameras=gray_cameras)
    cfgs = [SynthConfig(frames=d.frames, seed=d.seed, drive=d.drive, **common) for d in drives]
    with worker_pool(min(jobs, len(cfgs))) as pool:
        pool(delayed(generate)(c, False) for c in cfgs)


def per_drive(fn: Any, drives: list[Path], jobs: int, dask: str | None = None) -> None:
    """``fn(drive)`` for each drive through joblib (``jobs`` workers; on the Dask cluster at ``dask`` if given)."""
    from contextlib import nullcontext

    from kittiprep.stage_runner import worker_pool

    if not drives:
        return
    backend = nullcontext()
    if dask:
        import joblib
        from distributed import Client

        Client(dask)
        backend = joblib.parallel_config(backend="dask")
    with backend, worker_pool(jobs) as pool:
        pool(delayed(fn)(d) for d in drives)


def projected_folder(root: Path, drive_name: str) -> Path:
    """``root/<drive>/proj_depth/velodyne_raw``: a drive's maps from :func:`project_drives`."""
    return depth_maps(root, drive_name, VELODYNE_RAW).folder


def project_drives(drives: list[Path], out: Path, jobs: int = 0, projection: ProjectionSpec = ProjectionSpec()) -> None:
    """``kittiprep project`` of each drive into one root (what a run of the same settings finished is kept)."""
    from kittiprep.project.config import ProjectConfig
    from kittiprep.project.run import run_projection

    for d in drives:
        run_projection(ProjectConfig(drive=d, out=out, jobs=jobs, projection=projection), progress=False)


def flags_folder(audit_root: Path, drive_name: str) -> Path:
    """``audit_root/<drive>/proj_depth/occlusion_flags``: a drive's audit from :func:`audit_drives`."""
    return audit_folder(audit_root, drive_name).folder


def audit_drives(
    drives: list[Path], annotated: Path, projected: Path | None, out: Path, jobs: int = 0, projection=ProjectionSpec()
) -> None:
    """Audit each drive into ``out`` unless its audit is there (written whole or not at all); the
    scans are projected on the fly with ``projection`` when ``projected`` is None."""
    from kittiprep.audit.config import AuditConfig
    from kittiprep.audit.run import run_audit

    common = dict(annotated=annotated, out=out, projected=projected, jobs=jobs, projection=projection)
    for d in drives:
        if not flags_folder(out, d.name).exists():
            run_audit(AuditConfig(drive=d, **common), progress=False)


@dataclass(frozen=True)
class CacheInputs:
    """What a pipeline's caches are built from: the roots, the size, the workers, and for the LiDAR
    sources the projected maps' root, the audits' root (``audited``) and how the maps were projected."""

    raw: Path
    annotated: Path
    height: int
    width: int
    jobs: int = 0
    projected: Path | None = None
    audits: Path | None = None
    projection: ProjectionSpec = ProjectionSpec()


def build_cache(inputs: CacheInputs, out: Path, source: str, drives=(), split=None, target_resize=None) -> None:
    """Cache ``drives`` whole, or only the frames ``split`` names; ``target_resize`` None: the
    cache's default rule. An interrupted build of ``out`` is resumed; a complete ``out`` is kept."""
    from kittiprep.cache.build import build_cache as build
    from kittiprep.cache.config import CacheConfig

    if out.exists():
        return
    flags = (inputs.audits,) if inputs.audits is not None and source == "audited" else ()
    resize = {} if target_resize is None else {"target_resize": target_resize}
    roots = {k: v for k, v in vars(inputs).items() if k != "audits"}
    drives = () if split else tuple(drives)
    config = CacheConfig(out=out, drives=drives, split=split, source=source, flags=flags, **roots, **resize)
    build(config, progress=False)


def merged_root(roots: list[Path], view: Path) -> Path:
    """``roots[0]`` when alone, else ``view``: links to each root's second-level entries (``<date>/<drive>``,
    ``<date>/calib_*.txt``, ``<subset>/<drive>``), rebuilt only when they changed, so that it never looks newer
    than what was made from it. KittiFormatError: a root missing; ValueError: an entry in two roots (but
    calibration files of the same bytes)."""
    import filecmp
    import os

    from kitbase.errors import require_roots

    if len(roots) == 1:
        return roots[0]
    require_roots(*((root, "root") for root in roots))
    links: dict[Path, Path] = {}
    for root in roots:
        for entry in sorted(e for top in sorted(root.iterdir()) if top.is_dir() for e in top.iterdir()):
            first = links.setdefault(entry.relative_to(root), entry)
            same_file = first.is_file() and entry.is_file() and filecmp.cmp(first, entry, shallow=False)
            if first != entry and not same_file:
                raise ValueError(
                    f"{entry}: {first} is there too; a drive must be in one of the roots given, and a "
                    "date's calibration files the same in each"
                )
    if view.is_dir() and {p.relative_to(view): Path(os.readlink(p)) for p in view.glob("*/*")} == links:
        return view
    if view.exists():
        shutil.rmtree(view)  # links only, to the roots' own files
    view.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(view) as tmp:
        for rel, target in links.items():
            (tmp / rel).parent.mkdir(parents=True, exist_ok=True)
            (tmp / rel).symlink_to(target)
    return view


def write_cache_split(cache: Path, path: Path) -> None:
    """A monodepth2-style split naming exactly the frames of ``cache`` (left view)."""
    _write_lines(path, [split_line(FrameRef(*frame)) for frame in cache_frames(cache)])


def cache_frames(cache: Path) -> list[tuple[str, str, int]]:
    """``(date, drive, frame)`` of every sample of ``cache``, in the cache's order."""
    from contextlib import closing

    from semidepth.data.dataset import CacheDataset

    with closing(CacheDataset(cache)) as ds:
        return [ds.frame_id(i) for i in range(len(ds))]


def require_frames_of(cache: Path, reference: Path) -> None:
    """Remove ``cache`` and raise ValueError (the counts, the first differing sample) unless it holds
    ``reference``'s frames in its order: the ablation's rows pair by seed only then."""
    ours, theirs = cache_frames(cache), cache_frames(reference)
    if ours == theirs:
        return
    Path(cache).unlink()
    first = next((i for i, (a, b) in enumerate(zip(ours, theirs)) if a != b), min(len(ours), len(theirs)))
    raise ValueError(
        f"{cache}: {len(ours)} samples, {reference} {len(theirs)}; they differ from sample {first} "
        f"({' '.join(map(str, ours[first])) if first < len(ours) else 'none'} against "
        f"{' '.join(map(str, theirs[first])) if first < len(theirs) else 'none'}): its rows would not pair with the "
        "others' by seed (a frame without its scan, projection or flags is left out of a cache)"
    )


def train_params(options: dict) -> dict:
    """A training stage's parameters: ``options`` (TrainConfig's fields but ``out``, ``cache``) with what they
    leave to TrainConfig resolved, so that a change names both values (but those ``--resume`` may change)."""
    from semidepth.train.config import RESUMABLE, TrainConfig

    resolved = TrainConfig(out=Path("."), **options).to_dict()
    return {k: v for k, v in resolved.items() if k not in (*RESUMABLE, "out", "cache")} | options


def train_run(cache: Path, run_dir: Path, **options) -> Path:
    """Train on ``cache`` into ``run_dir`` and return the model file; a checkpointed run there is continued
    as ``semidepth train --resume`` would."""
    from semidepth.data.dataset import CacheDataset
    from semidepth.train.checkpoint import CHECKPOINT_NAME
    from semidepth.train.config import TrainConfig
    from semidepth.train.session import train

    config = TrainConfig(out=run_dir, cache=cache, **options)
    dataset = CacheDataset(cache)
    if len(dataset) < config.batch_size:
        raise ValueError(
            f"{cache}: {len(dataset)} training samples, fewer than one batch of {config.batch_size} (give a smaller --batch-size)"
        )
    return train(config, dataset, resume=(run_dir / CHECKPOINT_NAME).is_file(), tensorboard=True).model


def write_split(path: Path, drive_names: list[str], frames: dict[str, int]) -> None:
    """A monodepth2-style split naming every frame of the drives (left view)."""
    _write_lines(path, [split_line(FrameRef(DATE, name, f)) for name in drive_names for f in range(frames[name])])


def _write_lines(path: Path, lines: list[str]) -> None:
    # Atomic: concurrent ablation processes (disjoint --only) share the split files.
    write_text_atomic(path, "\n".join(lines) + "\n")


@dataclass(frozen=True)
class Scoring:
    """What a pipeline scores on; ``truth``: the dense truth root (None: none; a depth file is scored without it)."""

    raw: Path
    annotated: Path
    split: Path
    truth: Path | None = None
    protocol: Protocol = PROTOCOLS[DEFAULT_PROTOCOL]


def evaluate_run(model: Path, on: Scoring, out: Path, height: int, width: int, post_process: bool = False) -> dict:
    """Score a model as ``semidepth evaluate --protocol`` does; writes the metrics JSON ``out`` and returns it."""
    from semidepth.evaluation.frames import Frames, items_from_split
    from semidepth.evaluation.report import Evaluation, Running
    from semidepth.evaluation.run import evaluate_checkpoint

    gt = on.protocol.truth
    running = Running(height, width, post_process=post_process, progress=False)
    frames = Frames(*items_from_split(on.raw, on.annotated, on.split, on.truth, gt=gt))
    evaluate_checkpoint(model, frames, Evaluation(gt, on.protocol.settings, running=running), out)
    return json.loads(out.read_text())


def image_blind_baseline(projected: Path, split: Path, out: Path, cam: int = 2) -> int:
    """Write the image-blind baseline (:mod:`semidepth.evaluation.image_blind`) of ``split``'s camera-``cam``
    maps under ``projected`` as a (1, H, W) depth ``.npy``; returns the number of maps used.
    ValueError: no frame of ``split`` has a projected map."""
    import numpy as np

    from semidepth.evaluation.image_blind import baseline_from_files

    maps = (depth_maps(projected, f.drive, VELODYNE_RAW).path(cam, f.frame) for f in read_split(split).frames)
    paths = [p for p in maps if p.is_file()]
    if not paths:
        raise ValueError(f"{split}: none of its frames has a projected map of camera {cam} under {projected}")
    baseline, used = baseline_from_files(paths)
    with atomic_path(out) as tmp, open(tmp, "wb") as f:
        np.save(f, baseline[None])
    return used


def evaluate_depth_file(predictions: Path, on: Scoring, out: Path) -> dict:
    """Score a (1, H, W) or (N, H, W) depth ``.npy`` (m, unscaled) as a network is; writes and returns the metrics."""
    from semidepth.evaluation.files import PredictionFile
    from semidepth.evaluation.frames import Frames, line_items
    from semidepth.evaluation.protocol import Scaling
    from semidepth.evaluation.report import Evaluation, Running
    from semidepth.evaluation.run import evaluate_prediction_file

    gt = on.protocol.truth
    items, missing = line_items(on.raw, on.annotated, on.split, gt=gt)
    frames = Frames(items, missing, read_split(on.split).lines)
    scoring = Evaluation(gt, on.protocol.settings, Scaling("none"), running=Running(progress=False))
    evaluate_prediction_file(PredictionFile(predictions, "depth"), frames, scoring, out)
    return json.loads(out.read_text())


def cache_stage(name: str, build: Any, cache: Path, after: tuple[str, ...], params: dict, inputs=()) -> Stage:
    """The stage running ``build()`` to make ``cache``; it owns the cache and the partial file its unfinished
    build resumes from."""
    from kittiprep.cache.writer import partial_path

    return Stage(name, build, (cache,), after=after, inputs=inputs, params=params, clear=(cache, partial_path(cache)))


def train_stage(name: str, cache: Path, run_dir: Path, options: dict, after: tuple[str, ...]) -> Stage:
    """The stage training on ``cache`` into ``run_dir`` (:func:`train_run`); its output is the model."""
    from semidepth.train.session import MODEL_NAME

    run = partial(train_run, cache, run_dir, **options)
    return Stage(name, run, (run_dir / MODEL_NAME,), after=after, params=train_params(options), clear=(run_dir,))
