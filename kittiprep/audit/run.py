"""The audit over a drive: per frame, camera and motion compensation; the occlusion flags.

A drive's audit is one folder in KITTI's depth layout, ``<out>/<drive>/proj_depth/occlusion_flags/``
(:func:`kittiprep.io.layout.audit_folder`), written whole or not at all: the class of every
projected pixel, ``image_0X/%010d.png`` (uint8, the codes of :mod:`kittiprep.agreement`), with a
``meta.json`` of the projection settings audited, which the cache's ``audited`` source reads
(``cache --flags <out>``); and the report, ``report.json``, ``report.csv``, ``summary.txt``, ``figures/``.
"""

from __future__ import annotations

import shutil
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, replace
from functools import partial
from pathlib import Path

import numpy as np

from kitbase.atomic import atomic_path, remove_dead_temporaries
from kitbase.run_lock import lock_path_for, run_lock
from kittiprep import __version__
from kittiprep.agreement import AGREES, CODES, FARTHER, NEARER, compare_maps
from kittiprep.audit.config import AuditConfig
from kittiprep.audit.report import write_report
from kittiprep.audit.sources import annotated_folder, annotated_frames
from kittiprep.audit.summary import AuditResult, FrameEntry, distance_bins
from kittiprep.io.frame_selection import projected_missing
from kittiprep.io.images import read_depth_png
from kittiprep.io.layout import AUDIT_FIGURES, VELODYNE_FILTERED, VELODYNE_RAW, DepthMaps, audit_folder, audit_overlay
from kittiprep.io.stage_files import locate, projected_map_path, read_meta, read_projected, write_flags, write_meta
from kittiprep.lidar_maps import ProjectionSpec, agree_with_upstream, frame_maps
from kittiprep.raw_drive import DriveInputs, open_drive
from kittiprep.stage_runner import run_chunks

CHUNK = 10


@dataclass(frozen=True)
class _Drive:
    """What every chunk of one drive's audit shares; ``projected``: maps read instead of projected."""

    cfg: AuditConfig
    inputs: DriveInputs
    annotated: DepthMaps
    variants: tuple[bool | None, ...]  # deskew settings audited; the flags come from the last
    spec: ProjectionSpec
    projected: DepthMaps | None
    figure_frames: set[int]
    out: Path  # the audit folder under construction
    uncompensated_only: set[int]  # frames without an OXTS packet: audited without deskew only

    def raw_maps(self, frame: int) -> dict:
        """``{(deskew, cam): map}`` for the variants audited."""
        cams, calib = self.cfg.cams, self.inputs.calib
        if self.projected is not None:
            return {(self.variants[0], c): read_projected(self.projected, c, frame, calib.image_size) for c in cams}
        variants = (False,) if frame in self.uncompensated_only else self.variants
        maps = {}
        for deskew in variants:
            for cam, depth in frame_maps(self.inputs, frame, replace(self.spec, deskew=deskew), cams)[0].items():
                maps[(deskew, cam)] = depth
        return maps


def _audit_chunk(d: _Drive, jobs: list[tuple[int, tuple[int, ...]]]) -> list[FrameEntry]:
    from kittiprep.audit.figures import overlay_figure

    cfg, entries, flags = d.cfg, [], DepthMaps(d.out)
    size = d.inputs.calib.image_size
    bins = distance_bins(cfg.max_depth)
    for frame, cams in jobs:
        maps = d.raw_maps(frame)
        for cam in cams:
            ann = read_depth_png(d.annotated.path(cam, frame), size)
            for (deskew, c), raw in maps.items():
                if c != cam:
                    continue
                cmp, classes = compare_maps(raw, ann, cfg.threshold, cfg.min_depth, cfg.max_depth)
                if deskew == d.variants[-1]:
                    write_flags(flags, cam, frame, classes)
                flat = classes.ravel()
                filled = np.flatnonzero(flat)
                codes, ann_depth = flat[filled], ann.ravel()[filled]
                overlap = (codes == AGREES) | (codes == FARTHER) | (codes == NEARER)
                by_distance = [np.histogram(ann_depth[m], bins)[0] for m in (overlap, codes == FARTHER)]
                scores = (cmp.n_points, cmp.n_overlap, cmp.overlap_fraction, cmp.metrics, cmp.artifact_fraction)
                hists = (tuple(int(v) for v in h) for h in by_distance)
                entries.append(FrameEntry(frame, cam, deskew, *scores, cmp.counts, *hists))
                if frame in d.figure_frames and deskew == d.variants[-1]:
                    title = f"frame {frame}, camera {cam}, deskew {deskew}"
                    out = d.out / AUDIT_FIGURES / audit_overlay(frame, cam)
                    overlay_figure(out, d.inputs.paths.image(cam, frame), raw, classes, title)
    return entries


def run_audit(cfg: AuditConfig, progress: bool = True) -> AuditResult:
    """Audit ``cfg.drive`` into its folder under the root ``cfg.out`` (whole or not at all), holding
    ``<folder>.lock`` (:mod:`kitbase.run_lock`). Annotated frames whose scan, image, OXTS packet (when
    deskewing) or projected map is missing are left out and listed in the result's ``skipped``.

    Raises:
        KittiFormatError: bad inputs, or missing ones the whole drive needs, naming the file.
        FileExistsError: the drive's audit folder exists and ``overwrite`` is off.
        ValueError: ``cfg.projection`` disagrees with the ``meta.json`` of ``cfg.projected``.
        OutputLockedError: another live run is writing the same drive's audit folder.
    """
    t0 = time.perf_counter()
    folder = audit_folder(cfg.out, cfg.drive.name).folder
    _refuse_existing(folder, cfg.overwrite)
    deskew = cfg.projection.deskew if cfg.projected is None else False
    inputs, has_deskew = open_drive(cfg.drive, cfg.cams, deskew, image_ext=cfg.image_ext)
    annotated = annotated_folder(cfg.annotated, inputs.paths.name)
    drive_frames, gaps = set(inputs.frames), dict(inputs.missing)
    uncompensated_only: set[int] = set()
    if cfg.projected is None and cfg.projection.deskew is None and has_deskew:
        # Both variants are audited: a frame without an OXTS packet still has its uncompensated rows.
        every, _ = open_drive(cfg.drive, cfg.cams, False, image_ext=cfg.image_ext)
        uncompensated_only = set(every.frames) - drive_frames
        drive_frames, gaps = set(every.frames), dict(every.missing)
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
            lacking = [projected_missing(c) for c in cfg.cams if projected_map_path(projected, c, f) is None]
            if lacking:
                skipped[f] = ", ".join(lacking)
        skipped = dict(sorted(skipped.items()))
    else:
        variants = (False, True) if cfg.projection.deskew is None and has_deskew else (bool(has_deskew),)
        spec = replace(cfg.projection, deskew=variants[-1])
    frames = sorted(set().union(*per_cam.values()) - set(skipped))
    work = [(f, tuple(c for c in cfg.cams if f in per_cam[c])) for f in frames]
    step = max(1, len(frames) // cfg.figures) if cfg.figures else 1
    figure_frames = set(frames[::step][: cfg.figures])
    with _created_folders_removed_on_failure(folder.parent), run_lock(lock_path_for(folder), folder):
        _refuse_existing(folder, cfg.overwrite)  # written by a run that held the lock meanwhile
        remove_dead_temporaries(folder.parent)  # a killed audit's folder under construction
        with atomic_path(folder) as tmp:
            (tmp / AUDIT_FIGURES).mkdir(parents=True)
            drive = _Drive(cfg, inputs, annotated, variants, spec, projected, figure_frames, tmp, uncompensated_only)
            audit = partial(_audit_chunk, drive)
            with run_chunks(audit, work, chunk=CHUNK, jobs=cfg.n_jobs, desc="audit", progress=progress) as results:
                entries = sorted((e for part in results for e in part), key=lambda e: (e.frame, e.cam, str(e.deskew)))
            no_packet = (
                f"frames {sorted(uncompensated_only)} have no OXTS packet: audited without motion compensation only"
            )
            notice = "; ".join(filter(None, [inputs.notice, no_packet if uncompensated_only & set(frames) else ""]))
            result = AuditResult(entries, without, variants, time.perf_counter() - t0, skipped, notice)
            write_meta(DepthMaps(tmp), _flags_meta(cfg, spec, upstream))
            write_report(tmp, cfg, inputs.paths.root, result, spec.meta())
            if folder.exists():
                shutil.rmtree(folder)
    return result


@contextmanager
def _created_folders_removed_on_failure(folder: Path) -> Iterator[None]:
    """Create ``folder`` and its missing parents; if the block fails, remove those of them left empty."""
    created = [p for p in (folder, *folder.parents) if not p.exists()]  # deepest first
    folder.mkdir(parents=True, exist_ok=True)
    try:
        yield
    except BaseException:
        for p in created:
            try:
                p.rmdir()
            except OSError:  # not empty: another run's, or this one's lock still there
                break
        raise


def _refuse_existing(folder: Path, overwrite: bool) -> None:
    if folder.exists() and not overwrite:
        raise FileExistsError(f"{folder}: the drive's audit already exists (use --overwrite to replace it)")


def _flags_meta(cfg: AuditConfig, spec: ProjectionSpec, upstream: dict | None) -> dict:
    """The flags' ``meta.json``: the codes, the comparison and the projection audited."""
    maps = "projected by the audit" if cfg.projected is None else str(cfg.projected.resolve())
    meta = {"generator": "kittiprep audit-occlusions", "version": __version__, **spec.meta(), "cams": list(cfg.cams)}
    meta |= {"codes": CODES, "threshold": cfg.threshold, "min_depth_scored": cfg.min_depth}
    meta |= {"max_depth_scored": cfg.max_depth, "maps": maps, "upstream": upstream}
    return meta | {"annotated": str(cfg.annotated.resolve())}
