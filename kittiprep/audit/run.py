"""The audit over a drive: per frame, camera and motion compensation; the occlusion flags.

Besides the report (``report.json``, ``report.csv``, ``summary.txt``, ``figures/``), the
report folder holds the class of every projected pixel in KITTI's depth layout,
``<out>/<drive>/proj_depth/occlusion_flags/image_0X/%010d.png`` (uint8, the codes of
:mod:`kittiprep.agreement`: 0 no point, 1 agrees, 2 farther = artifact, 3 nearer,
4 unsupported) with a ``meta.json`` of the projection settings audited; the cache's
``audited`` source reads them.
"""

from __future__ import annotations

import shutil
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
from joblib import Parallel, delayed
from tqdm import tqdm

from kittiprep import __version__
from kittiprep.agreement import AGREES, CODES, FARTHER, NEARER, compare_maps
from kittiprep.audit.config import AuditConfig
from kittiprep.audit.report import write_report
from kittiprep.audit.sources import annotated_folder, annotated_frames
from kittiprep.audit.summary import DISTANCE_BINS, AuditResult, FrameEntry
from kitbase.atomic import atomic_path, remove_dead_temporaries
from kittiprep.io.images import read_depth_png
from kittiprep.io.layout import OCCLUSION_FLAGS, VELODYNE_FILTERED, VELODYNE_RAW, DepthMaps, depth_maps
from kitbase.run_lock import lock_path_for, run_lock
from kittiprep.io.stage_files import locate, projected_map_path, read_meta, read_projected, write_flags, write_meta
from kittiprep.lidar_maps import ProjectionSpec, agree_with_upstream, frame_maps
from kittiprep.raw_drive import DriveInputs, open_drive
from kittiprep.workers import shutdown_workers

CHUNK = 10


def flags_folder(out: Path, drive_name: str) -> DepthMaps:
    """``out/<drive>/proj_depth/occlusion_flags``: where the audit leaves its flags."""
    return depth_maps(out, drive_name, OCCLUSION_FLAGS)


def _raw_maps(cfg: AuditConfig, inputs: DriveInputs, frame: int, variants: tuple[bool | None, ...], spec: ProjectionSpec,
              projected: DepthMaps | None) -> dict:
    """``{(deskew, cam): map}`` for the variants audited."""
    if projected is not None:
        return {(variants[0], c): read_projected(projected, c, frame, inputs.calib.image_size) for c in cfg.cams}
    maps = {}
    for deskew in variants:
        for cam, depth in frame_maps(inputs, frame, replace(spec, deskew=deskew), cfg.cams)[0].items():
            maps[(deskew, cam)] = depth
    return maps


def _audit_chunk(cfg: AuditConfig, inputs: DriveInputs, annotated: DepthMaps, jobs: list[tuple[int, tuple[int, ...]]],
                 variants: tuple[bool | None, ...], spec: ProjectionSpec, projected: DepthMaps | None, figure_frames: set[int],
                 figure_dir: Path, flags: DepthMaps) -> list[FrameEntry]:
    from kittiprep.audit.figures import overlay_figure

    entries = []
    size = inputs.calib.image_size
    for frame, cams in jobs:
        maps = _raw_maps(cfg, inputs, frame, variants, spec, projected)
        for cam in cams:
            ann = read_depth_png(annotated.path(cam, frame), size)
            for (deskew, c), raw in maps.items():
                if c != cam:
                    continue
                comparison, classes = compare_maps(raw, ann, cfg.threshold, cfg.min_depth, cfg.max_depth)
                if deskew == variants[-1]:
                    write_flags(flags, cam, frame, classes)
                flat = classes.ravel()
                filled = np.flatnonzero(flat)
                codes, ann_depth = flat[filled], ann.ravel()[filled]
                overlap = (codes == AGREES) | (codes == FARTHER) | (codes == NEARER)
                overlap_hist = np.histogram(ann_depth[overlap], DISTANCE_BINS)[0]
                artifact_hist = np.histogram(ann_depth[codes == FARTHER], DISTANCE_BINS)[0]
                entries.append(FrameEntry(frame, cam, deskew, comparison.n_points, comparison.n_overlap, comparison.overlap_fraction, comparison.metrics,
                                          comparison.artifact_fraction, comparison.counts, tuple(int(v) for v in overlap_hist),
                                          tuple(int(v) for v in artifact_hist)))
                if frame in figure_frames and deskew == variants[-1]:
                    overlay_figure(figure_dir / f"overlay_{frame:010d}_cam{cam}.png", inputs.paths.image(cam, frame), raw, classes,
                                   f"frame {frame}, camera {cam}, deskew {deskew}")
    return entries


def run_audit(cfg: AuditConfig, progress: bool = True) -> AuditResult:
    """Audit ``cfg.drive`` and write the report folder ``cfg.out`` (whole or not at all).

    Annotated frames whose scan, image, OXTS packet (when deskewing) or projected map is
    missing are left out and listed in the result's ``skipped`` (and the report).

    One run at a time writes a report folder: it holds ``<out>.lock`` beside it
    (:mod:`kitbase.run_lock`), as ``project`` and ``cache`` do for theirs.

    Raises:
        KittiFormatError: bad inputs, or missing ones the whole drive needs, naming the file.
        FileExistsError: the report folder exists and ``overwrite`` is off.
        ValueError: ``cfg.projection`` disagrees with the ``meta.json`` of ``cfg.projected``.
        OutputLockedError: another live run is writing the same report folder.
    """
    t0 = time.perf_counter()
    if cfg.out.exists() and not cfg.overwrite:
        raise FileExistsError(f"{cfg.out}: report folder already exists (use --overwrite to replace it)")
    inputs, has_deskew = open_drive(cfg.drive, cfg.cams, cfg.projection.deskew if cfg.projected is None else False, image_ext=cfg.image_ext)
    annotated = annotated_folder(cfg.annotated, inputs.paths.name)
    drive_frames, gaps = set(inputs.frames), dict(inputs.missing)
    per_cam = {c: set(annotated_frames(annotated, c, inputs.paths, drive_frames | set(gaps))) for c in cfg.cams}
    without = {c: sorted(drive_frames - per_cam[c]) for c in cfg.cams}
    skipped = {f: gaps[f] for f in sorted(set().union(*per_cam.values()) - drive_frames)}
    projected, upstream = None, None
    if cfg.projected is not None:
        kind = VELODYNE_RAW if cfg.projection.occlusion_method is None else VELODYNE_FILTERED
        projected = locate(cfg.projected, inputs.paths.name, kind, "projected maps")
        upstream = read_meta(projected)
        spec = agree_with_upstream(cfg.projection, cfg.cams, upstream, projected.meta)
        variants: tuple[bool | None, ...] = (spec.deskew,)
        for f in sorted(set().union(*per_cam.values()) - set(skipped)):
            lacking = [f"no projected map of camera {c}" for c in cfg.cams if projected_map_path(projected, c, f) is None]
            if lacking:
                skipped[f] = ", ".join(lacking)
        skipped = dict(sorted(skipped.items()))
    else:
        variants = (False, True) if cfg.projection.deskew is None and has_deskew else (bool(has_deskew),)
        spec = replace(cfg.projection, deskew=variants[-1])
    frames = sorted(set().union(*per_cam.values()) - set(skipped))
    work = [(f, tuple(c for c in cfg.cams if f in per_cam[c])) for f in frames]
    figure_frames = set(frames[:: max(1, len(frames) // cfg.figures)][: cfg.figures]) if cfg.figures and frames else set()
    cfg.out.parent.mkdir(parents=True, exist_ok=True)
    with run_lock(lock_path_for(cfg.out), cfg.out):
        if cfg.out.exists() and not cfg.overwrite:  # written by a run that held the lock meanwhile
            raise FileExistsError(f"{cfg.out}: report folder already exists (use --overwrite to replace it)")
        remove_dead_temporaries(cfg.out.parent)  # a killed audit's report folder under construction
        try:
            with atomic_path(cfg.out) as tmp:
                (tmp / "figures").mkdir(parents=True)
                flags = flags_folder(tmp, inputs.paths.name)
                flags.folder.mkdir(parents=True)
                chunks = [work[i : i + CHUNK] for i in range(0, len(work), CHUNK)]
                tasks = Parallel(n_jobs=max(1, min(cfg.n_jobs, len(chunks))), return_as="generator_unordered")(
                    delayed(_audit_chunk)(cfg, inputs, annotated, ch, variants, spec, projected, figure_frames, tmp / "figures",
                                          flags) for ch in chunks)
                entries: list[FrameEntry] = []
                with tqdm(total=len(work), desc="audit", unit="frame", disable=not progress) as bar:
                    for part in tasks:
                        entries.extend(part)
                        bar.update(len({e.frame for e in part}))
                entries.sort(key=lambda e: (e.frame, e.cam, str(e.deskew)))
                result = AuditResult(entries, without, variants, time.perf_counter() - t0, skipped, inputs.notice)
                write_meta(flags, _flags_meta(cfg, spec, upstream))
                write_report(tmp, cfg, inputs.paths.root, result, spec.meta())
                if cfg.out.exists():
                    shutil.rmtree(cfg.out)
        finally:
            shutdown_workers()  # no loky worker outlives an in-process run
    return result


def _flags_meta(cfg: AuditConfig, spec: ProjectionSpec, upstream: dict | None) -> dict:
    """The flags' ``meta.json``: the codes, the comparison and the projection audited."""
    return {"generator": "kittiprep audit-occlusions", "version": __version__, **spec.meta(), "cams": list(cfg.cams),
            "codes": CODES, "threshold": cfg.threshold, "min_depth_scored": cfg.min_depth, "max_depth_scored": cfg.max_depth,
            "maps": "projected by the audit" if cfg.projected is None else str(cfg.projected.resolve()),
            "upstream": upstream, "annotated": str(cfg.annotated.resolve())}
