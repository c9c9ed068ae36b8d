"""The stages pipelines are made of, as functions over typed configurations."""

from __future__ import annotations

import json
import shutil
from dataclasses import dataclass
from pathlib import Path

from joblib import delayed

from kitbase.atomic import write_text_atomic
from kittiprep.io.splits import FrameRef, split_line
from kittiprep.lidar_maps import ProjectionSpec
from kittiprep.synth.kitti_calib import DEFAULT_DATE as DATE  # the synthetic drives' recording day
from semidepth.evaluation.protocol import DEFAULT_PROTOCOL, PROTOCOLS, Protocol


@dataclass(frozen=True)
class SynthDrive:
    """A synthetic drive to generate: number, frames, seed."""

    drive: str
    frames: int
    seed: int

    @property
    def name(self) -> str:
        from kittiprep.io.layout import drive_name

        return drive_name(DATE, self.drive)


def drive_dir(root: Path, drive: SynthDrive) -> Path:
    """The raw drive folder of a synthetic drive written under ``root``."""
    from kittiprep.io.layout import SynthRoot

    return SynthRoot(root).drive(DATE, drive.name).root


def sweep_timestamps(drive: Path) -> Path:
    """A raw drive's ``velodyne_points/timestamps.txt`` (written last by ``kittiprep synth``)."""
    from kittiprep.io.layout import DrivePaths

    return DrivePaths(drive).scan_timestamps()


def synth_drives(root: Path, drives: list[SynthDrive], jobs: int = 2, gray_cameras: bool = True) -> None:
    """Generate the drives into one root that it does not hold complete yet (:func:`sweep_timestamps`
    exists), one per worker (each worker single-process). A drive's generation cannot be resumed:
    an unfinished one is made again.

    ``gray_cameras``: as :class:`kittiprep.synth.config.SynthConfig` (off: no ``image_00``/``image_01``).
    """
    from kittiprep.stage_runner import worker_pool
    from kittiprep.synth.config import SynthConfig
    from kittiprep.synth.drive import generate

    drives = [d for d in drives if not sweep_timestamps(drive_dir(root, d)).is_file()]
    if not drives:
        return
    cfgs = [
        SynthConfig(
            out=root,
            frames=d.frames,
            seed=d.seed,
            drive=d.drive,
            jobs=1 if len(drives) > 1 else 0,
            overwrite=True,
            gray_cameras=gray_cameras,
        )
        for d in drives
    ]
    with worker_pool(min(jobs, len(cfgs))) as pool:
        pool(delayed(generate)(c, False) for c in cfgs)


def projected_folder(root: Path, drive_name: str) -> Path:
    """``root/<drive>/proj_depth/velodyne_raw``: a drive's maps from :func:`project_drives`."""
    from kittiprep.io.layout import VELODYNE_RAW, depth_maps

    return depth_maps(root, drive_name, VELODYNE_RAW).folder


def project_drives(drives: list[Path], out: Path, jobs: int = 0, projection: ProjectionSpec = ProjectionSpec()) -> None:
    """``kittiprep project`` of each drive into one root (``projection``: motion compensation and the rest);
    the frames an earlier run of the same settings finished are kept, as the command's rerun keeps them."""
    from kittiprep.project.config import ProjectConfig
    from kittiprep.project.run import run_projection

    for d in drives:
        run_projection(ProjectConfig(drive=d, out=out, jobs=jobs, projection=projection), progress=False)


def flags_folder(audit_root: Path, drive_name: str) -> Path:
    """A drive's audit from :func:`audit_drives`, its occlusion flags and its report:
    ``audit_root/<drive>/proj_depth/occlusion_flags``."""
    from kittiprep.io.layout import audit_folder

    return audit_folder(audit_root, drive_name).folder


def audit_report(audit_root: Path, drive_name: str) -> Path:
    """A drive's ``report.json`` from :func:`audit_drives` (it exists once the drive's audit is complete)."""
    from kittiprep.io.layout import audit_report as report

    return report(audit_root, drive_name)


def audit_drives(
    drives: list[Path],
    annotated: Path,
    projected: Path | None,
    out: Path,
    jobs: int = 0,
    projection: ProjectionSpec = ProjectionSpec(),
) -> None:
    """Every drive's audit into the one root ``out`` (:func:`flags_folder`; projected on the fly
    when ``projected`` is None, with ``projection``; else ``projection`` is what the maps must agree with).
    A drive whose audit is there is kept (an audit folder is written whole or not at all)."""
    from kittiprep.audit.config import AuditConfig
    from kittiprep.audit.run import run_audit

    for d in drives:
        if not flags_folder(out, d.name).exists():
            run_audit(
                AuditConfig(
                    drive=d, annotated=annotated, out=out, projected=projected, jobs=jobs, projection=projection
                ),
                progress=False,
            )


def build_cache(
    raw: Path,
    annotated: Path,
    drives: list[str],
    out: Path,
    source: str,
    height: int,
    width: int,
    jobs: int = 0,
    split: Path | None = None,
    projected: Path | None = None,
    audits: Path | None = None,
    target_resize: str | None = None,
    projection: ProjectionSpec = ProjectionSpec(),
) -> None:
    """Cache ``drives`` whole, or only the frames ``split`` names (then ``drives`` is ignored). An
    interrupted build of ``out`` is resumed; a complete ``out`` is kept.

    Args:
        projected: :func:`project_drives`' root, to read the LiDAR maps from (LiDAR sources).
        audits: :func:`audit_drives`' root, to read the occlusion flags from (``audited``).
        target_resize: the sparse targets' resize rule (None: the cache's default).
        projection: how the LiDAR sources' maps are made (motion compensation), as ``projected``'s were.
    """
    from kittiprep.cache.build import build_cache as build
    from kittiprep.cache.config import CacheConfig

    if out.exists():
        return
    flags = (audits,) if audits is not None and source == "audited" else ()
    build(
        CacheConfig(
            raw=raw,
            out=out,
            annotated=annotated,
            drives=() if split else tuple(drives),
            split=split,
            source=source,
            height=height,
            width=width,
            jobs=jobs,
            projected=projected,
            flags=flags,
            projection=projection,
            **({} if target_resize is None else {"target_resize": target_resize}),
        ),
        progress=False,
    )


def cache_files(cache: Path) -> tuple[Path, Path]:
    """A cache file and the temporary file an unfinished build of it resumes from: what a stage
    that builds it owns."""
    from kittiprep.cache.writer import partial_path

    return cache, partial_path(cache)


def merged_root(roots: list[Path], view: Path) -> Path:
    """One root that holds what several KITTI roots hold: ``roots[0]`` when it is the only one,
    else ``view``, made of links to each root's second-level entries (a raw root's
    ``<date>/<drive>`` folders and ``<date>/calib_*.txt``; an annotated root's ``<subset>/<drive>``).
    The view is rebuilt only when the roots' entries changed, so that it never looks newer than
    what was made from it.

    Raises:
        KittiFormatError: a root does not exist.
        ValueError: an entry in two roots (a drive must be in one; a date's calibration files
            may repeat only with the same bytes), naming both.
    """
    import filecmp
    import os

    from kitbase.atomic import atomic_path
    from kitbase.errors import KittiFormatError

    if len(roots) == 1:
        return roots[0]
    links: dict[Path, Path] = {}
    for root in roots:
        if not root.is_dir():
            raise KittiFormatError(root, "root does not exist")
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
    from semidepth.data.dataset import CacheDataset

    ds = CacheDataset(cache)
    try:
        return [ds.frame_id(i) for i in range(len(ds))]
    finally:
        ds.close()


def require_frames_of(cache: Path, reference: Path) -> None:
    """Refuse ``cache`` (and remove it) unless it holds ``reference``'s frames in its order: the
    ablation's rows pair by seed only if a seed's data order and augmentation, functions of the
    sample index, fall on the same frames in every row.

    Raises:
        ValueError: the counts, or the first sample that differs, naming both caches.
    """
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
    """A training stage's parameters: ``options`` (the TrainConfig arguments besides ``out`` and
    ``cache``) with every setting they leave to TrainConfig resolved, so that a changed setting is
    named with both values whoever set it (the settings ``--resume`` may change are left to
    ``options``)."""
    from semidepth.train.config import RESUMABLE, TrainConfig

    resolved = TrainConfig(out=Path("."), **options).to_dict()
    return {k: v for k, v in resolved.items() if k not in (*RESUMABLE, "out", "cache")} | options


def train_run(cache: Path, run_dir: Path, **options) -> Path:
    """Train on ``cache`` into ``run_dir`` and return the final model file. A run there with a
    checkpoint is continued from it, as ``semidepth train --resume`` continues it (the same
    steps, bit for bit); its config must be ``options``' (else ValueError, from the trainer)."""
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
    result = train(config, dataset, resume=(run_dir / CHECKPOINT_NAME).is_file(), tensorboard=True)
    return result.model


def write_split(path: Path, drive_names: list[str], frames: dict[str, int]) -> None:
    """A monodepth2-style split naming every frame of the drives (left view)."""
    _write_lines(path, [split_line(FrameRef(DATE, name, f)) for name in drive_names for f in range(frames[name])])


def _write_lines(path: Path, lines: list[str]) -> None:
    # Atomic: concurrent ablation processes (disjoint --only) share the split files.
    write_text_atomic(path, "\n".join(lines) + "\n")


def evaluate_run(
    model: Path,
    raw: Path,
    annotated: Path,
    split: Path,
    truth: Path | None,
    out: Path,
    height: int,
    width: int,
    post_process: bool = False,
    protocol: Protocol = PROTOCOLS[DEFAULT_PROTOCOL],
) -> dict:
    """Evaluate a model on a split on ``protocol`` (its truth and pixels, as ``semidepth evaluate
    --protocol`` scores them; with Monodepth's post-processing if asked); writes the metrics JSON
    and returns it."""
    from semidepth.evaluation.frames import Frames, items_from_split
    from semidepth.evaluation.report import Evaluation, Running
    from semidepth.evaluation.run import evaluate_checkpoint

    gt = protocol.truth
    running = Running(height, width, post_process=post_process, progress=False)
    evaluate_checkpoint(
        model,
        Frames(*items_from_split(raw, annotated, split, truth, gt=gt)),
        Evaluation(gt, protocol.settings, running=running),
        out,
    )
    return json.loads(out.read_text())


def image_blind_baseline(projected: Path, split: Path, out: Path, cam: int = 2) -> int:
    """The image-blind baseline (:mod:`semidepth.evaluation.image_blind`) of the training frames
    ``split`` names, from their maps of camera ``cam`` under ``projected`` (:func:`project_drives`'
    root), written as a (1, H, W) depth ``.npy``: the prediction of every test line.

    At most :data:`~semidepth.evaluation.image_blind.MAX_FRAMES` maps, evenly spaced, enter it;
    maps of another size than the first's (KITTI's days differ by a few pixels) are resized
    to it (nearest). Returns the number of maps used.

    Raises:
        ValueError: no frame of ``split`` has a projected map.
    """
    import numpy as np

    from kitbase.atomic import atomic_path
    from kittiprep.io.layout import VELODYNE_RAW, depth_maps
    from kittiprep.io.splits import read_split
    from semidepth.evaluation.image_blind import baseline_from_files

    paths = [
        p
        for f in read_split(split).frames
        if (p := depth_maps(projected, f.drive, VELODYNE_RAW).path(cam, f.frame)).is_file()
    ]
    if not paths:
        raise ValueError(f"{split}: none of its frames has a projected map of camera {cam} under {projected}")
    baseline, used = baseline_from_files(paths)
    with atomic_path(out) as tmp, open(tmp, "wb") as f:
        np.save(f, baseline[None])
    return used


def evaluate_depth_file(
    predictions: Path,
    raw: Path,
    annotated: Path,
    split: Path,
    out: Path,
    protocol: Protocol = PROTOCOLS[DEFAULT_PROTOCOL],
) -> dict:
    """Score a (1, H, W) or per-line (N, H, W) depth ``.npy`` (metres, no scaling) on a split on
    ``protocol``, as a network is scored; writes the metrics JSON and returns it."""
    from kittiprep.io.splits import read_split
    from semidepth.evaluation.files import PredictionFile
    from semidepth.evaluation.frames import Frames, line_items
    from semidepth.evaluation.protocol import Scaling
    from semidepth.evaluation.report import Evaluation, Running
    from semidepth.evaluation.run import evaluate_prediction_file

    gt = protocol.truth
    items, missing = line_items(raw, annotated, split, gt=gt)
    evaluate_prediction_file(
        PredictionFile(predictions, "depth"),
        Frames(items, missing, read_split(split).lines),
        Evaluation(gt, protocol.settings, Scaling("none"), running=Running(progress=False)),
        out,
    )
    return json.loads(out.read_text())
