"""The audit over a drive: per frame, camera and motion compensation; a drive summary."""

from __future__ import annotations

import os
import shutil
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from joblib import Parallel, delayed
from tqdm import tqdm

from kittiprep.audit.compare import AGREES, FARTHER, NEARER, compare_maps
from kittiprep.audit.config import AuditConfig
from kittiprep.audit.sources import annotated_folder, annotated_frames, projected_meta, read_projected
from kittiprep.errors import KittiFormatError
from kittiprep.io.images import read_depth_png
from kittiprep.metrics import METRIC_NAMES, DepthMetrics
from kittiprep.project.frame import project_frame
from kittiprep.project.inputs import DriveInputs, open_drive

DISTANCE_BINS = np.array([0, 5, 10, 15, 20, 30, 40, 60, 80], dtype=np.float64)
CHUNK = 10


@dataclass(frozen=True)
class FrameEntry:
    """One row of the report."""

    frame: int
    cam: int
    deskew: bool | None
    n_points: int
    n_overlap: int
    overlap_fraction: float
    metrics: DepthMetrics
    artifact_fraction: float
    counts: dict[str, int]
    overlap_by_distance: tuple[int, ...]
    artifacts_by_distance: tuple[int, ...]

    def row(self) -> dict:
        return {"frame": self.frame, "cam": self.cam, "deskew": self.deskew, "n_points": self.n_points, "n_overlap": self.n_overlap,
                "overlap_fraction": self.overlap_fraction, **self.metrics.as_dict(), "artifact_fraction": self.artifact_fraction,
                **{f"n_{k}": v for k, v in self.counts.items()}}


@dataclass(frozen=True)
class AuditResult:
    entries: list[FrameEntry]
    frames_without_annotation: dict[int, list[int]]  # per camera
    deskew_variants: tuple[bool | None, ...]
    seconds: float


def _raw_maps(cfg: AuditConfig, inputs: DriveInputs, frame: int, variants: tuple[bool | None, ...], meta_deskew) -> dict:
    """``{(deskew, cam): map}`` for the variants audited."""
    if cfg.projected is not None:
        return {(meta_deskew, c): read_projected(cfg.projected, inputs.paths.name, c, frame, inputs.calib.image_size) for c in cfg.cams}
    scan = inputs.scan(frame)
    maps = {}
    for deskew in variants:
        motion = inputs.motion(frame, "forward") if deskew else None
        for cam, depth in project_frame(scan, inputs.calib, cfg.cams, motion).items():
            maps[(deskew, cam)] = depth
    return maps


def _audit_chunk(cfg: AuditConfig, inputs: DriveInputs, ann_dir: Path, jobs: list[tuple[int, tuple[int, ...]]],
                 variants: tuple[bool | None, ...], meta_deskew, figure_frames: set[int], figure_dir: Path) -> list[FrameEntry]:
    from kittiprep.audit.figures import overlay_figure

    entries = []
    size = inputs.calib.image_size
    for frame, cams in jobs:
        maps = _raw_maps(cfg, inputs, frame, variants, meta_deskew)
        for cam in cams:
            annotated = read_depth_png(ann_dir / f"image_0{cam}" / f"{frame:010d}.png", size)
            for (deskew, c), raw in maps.items():
                if c != cam:
                    continue
                comparison, classes = compare_maps(raw, annotated, cfg.threshold, cfg.min_depth, cfg.max_depth)
                flat = classes.ravel()
                filled = np.flatnonzero(flat)
                codes, ann_depth = flat[filled], annotated.ravel()[filled]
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

    Raises:
        KittiFormatError: bad or missing inputs, naming the file.
        FileExistsError: the report folder exists and ``overwrite`` is off.
    """
    from kittiprep.audit.report import write_report

    t0 = time.perf_counter()
    if cfg.out.exists() and not cfg.overwrite:
        raise FileExistsError(f"{cfg.out}: report folder already exists (use --overwrite to replace it)")
    if not cfg.out.parent.is_dir():
        raise KittiFormatError(cfg.out.parent, "folder of the report does not exist")
    inputs, has_deskew = open_drive(cfg.drive, cfg.cams, None if cfg.projected is None else False)
    ann_dir = annotated_folder(cfg.annotated, inputs.paths.name)
    drive_frames = set(inputs.frames)
    per_cam = {c: set(annotated_frames(ann_dir, c, inputs.paths, drive_frames)) for c in cfg.cams}
    without = {c: sorted(drive_frames - per_cam[c]) for c in cfg.cams}
    meta_deskew = None
    if cfg.projected is not None:
        meta_deskew = projected_meta(cfg.projected, inputs.paths.name).get("deskew")
        variants: tuple[bool | None, ...] = (meta_deskew,)
    else:
        variants = (False, True) if has_deskew else (False,)
    frames = sorted(set().union(*per_cam.values()))
    work = [(f, tuple(c for c in cfg.cams if f in per_cam[c])) for f in frames]
    figure_frames = set(frames[:: max(1, len(frames) // cfg.figures)][: cfg.figures]) if cfg.figures and frames else set()
    tmp = cfg.out.with_name(f"{cfg.out.name}.tmp-{os.getpid()}")
    if tmp.exists():
        shutil.rmtree(tmp)
    (tmp / "figures").mkdir(parents=True)
    try:
        chunks = [work[i : i + CHUNK] for i in range(0, len(work), CHUNK)]
        tasks = Parallel(n_jobs=max(1, min(cfg.n_jobs, len(chunks))), return_as="generator_unordered")(
            delayed(_audit_chunk)(cfg, inputs, ann_dir, ch, variants, meta_deskew, figure_frames, tmp / "figures") for ch in chunks)
        entries: list[FrameEntry] = []
        with tqdm(total=len(work), desc="audit", unit="frame", disable=not progress) as bar:
            for part in tasks:
                entries.extend(part)
                bar.update(len({e.frame for e in part}))
        entries.sort(key=lambda e: (e.frame, e.cam, str(e.deskew)))
        result = AuditResult(entries, without, variants, time.perf_counter() - t0)
        write_report(tmp, cfg, inputs.paths.root, result)
        if cfg.out.exists():
            shutil.rmtree(cfg.out)
        os.replace(tmp, cfg.out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return result


def summarize(entries: list[FrameEntry]) -> dict:
    """Drive summary per (camera, deskew): metrics averaged per frame; fractions pooled."""
    groups: dict[tuple, list[FrameEntry]] = {}
    for e in entries:
        groups.setdefault((e.cam, e.deskew), []).append(e)
    out = []
    for (cam, deskew), group in sorted(groups.items(), key=lambda kv: (kv[0][0], str(kv[0][1]))):
        n_points = sum(e.n_points for e in group)
        n_overlap = sum(e.n_overlap for e in group)
        n_far = sum(e.counts["farther"] for e in group)
        mean = DepthMetrics.mean([e.metrics for e in group])
        out.append({"frame": "all", "cam": cam, "deskew": deskew, "frames": len(group), "n_points": n_points,
                    "overlap_fraction": n_overlap / n_points if n_points else float("nan"), **mean.as_dict(),
                    "artifact_fraction": n_far / n_overlap if n_overlap else float("nan")})
    return {"groups": out, "metric_names": list(METRIC_NAMES)}
