"""The ``project`` stage over a whole drive: parallel, resumable, crash-safe.

Outputs are written under a temporary name and renamed, so a final name is always complete;
a rerun skips frames whose outputs are valid. Workers return statistics, never maps.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from functools import partial
from pathlib import Path

import numpy as np

from kitbase.atomic import remove_dead_temporaries
from kitbase.errors import KittiFormatError
from kitbase.run_lock import run_lock
from kittiprep import __version__
from kittiprep.io.images import is_complete_depth_png, read_depth_npz, write_depth_npz, write_depth_png
from kittiprep.io.layout import DepthMaps, depth_maps
from kittiprep.io.stage_files import write_meta
from kittiprep.lidar_maps import ProjectionSpec, frame_maps
from kittiprep.project.config import ProjectConfig
from kittiprep.raw_drive import DriveInputs, open_drive, render_missing
from kittiprep.stage_runner import SKIPPED, SkipFinished, run_chunks

CHUNK = 25
LOCK_NAME = ".project.lock"  # in the drive's output folder, held while a run writes it


@dataclass(frozen=True)
class FrameResult:
    frame: int
    status: str  # "done" or "bad" (a frame whose outputs existed is SKIPPED, not a FrameResult)
    n_points: int = 0
    filled: tuple[int, ...] = ()
    error: str = ""


@dataclass
class ProjectSummary:
    drive: str
    deskew: bool
    frames: int = 0
    done: int = 0
    skipped: int = 0
    bad: list[str] = field(default_factory=list)
    missing: dict[int, str] = field(default_factory=dict)
    notice: str = ""
    points_per_scan: float = 0.0
    filled_per_camera: dict[int, float] = field(default_factory=dict)
    seconds: float = 0.0
    image_size: tuple[int, int] = (1242, 375)

    def render(self) -> str:
        fps = self.done / self.seconds if self.seconds > 0 else 0.0
        lines = [
            f"project: {self.drive}",
            f"  frames {self.frames}: {self.done} projected, {self.skipped} already done, {len(self.bad)} bad, "
            f"{len(self.missing)} with inputs missing",
            f"  motion compensation: {'on' if self.deskew else 'off'}" + (f" ({self.notice})" if self.notice else ""),
            f"  points per scan: {self.points_per_scan:,.0f}",
        ]
        w, h = self.image_size
        for cam, filled in sorted(self.filled_per_camera.items()):
            lines.append(
                f"  camera {cam}: {filled:,.0f} pixels filled per frame ({100 * filled / (w * h):.2f}% of {w}x{h})"
            )
        lines.append(f"  time: {self.seconds:.1f} s ({fps:.1f} frames/s)")
        if self.missing:
            frames = sorted(self.missing)
            some = ", ".join(map(str, frames[:5])) + (" ..." if len(frames) > 5 else "")
            lines.append(
                f"  skipped, inputs missing: {render_missing(self.missing.items())} (frames {some}; "
                "all in meta.json missing_frames)"
            )
        lines += [f"  bad: {b}" for b in self.bad[:10]]
        if len(self.bad) > 10:
            lines.append(f"  ... and {len(self.bad) - 10} more bad frames")
        return "\n".join(lines)


def _outputs(cfg: ProjectConfig, inputs: DriveInputs, frame: int) -> dict[int, Path]:
    maps = depth_maps(cfg.out, inputs.paths.name, cfg.kind)
    return {c: maps.path(c, frame, cfg.format) for c in cfg.cams}


def _is_done(cfg: ProjectConfig, inputs: DriveInputs, frame: int) -> bool:
    size, paths = inputs.calib.image_size, _outputs(cfg, inputs, frame).values()
    if cfg.format == "png":
        return all(is_complete_depth_png(path, size) for path in paths)
    try:
        for path in paths:
            read_depth_npz(path, size)
    except KittiFormatError:
        return False
    return True


def _project_frame(cfg: ProjectConfig, inputs: DriveInputs, spec: ProjectionSpec, frame: int) -> FrameResult:
    try:
        maps, details = frame_maps(inputs, frame, spec, cfg.cams)
    except KittiFormatError as exc:
        if not cfg.skip_bad:
            raise
        return FrameResult(frame, "bad", error=str(exc))
    for cam, path in _outputs(cfg, inputs, frame).items():
        (write_depth_png if cfg.format == "png" else write_depth_npz)(path, maps[cam])
    return FrameResult(frame, "done", details["points"], tuple(int(np.count_nonzero(maps[c])) for c in cfg.cams))


def run_projection(cfg: ProjectConfig, progress: bool = True) -> ProjectSummary:
    """Project every frame of ``cfg.drive``, one run at a time per drive folder (OutputLockedError).
    Bad input raises KittiFormatError, or with ``skip_bad`` is recorded (``bad_frames``) and skipped."""
    t0 = time.perf_counter()
    inputs, deskew = open_drive(cfg.drive, cfg.cams, cfg.projection.deskew, cfg.skip_bad, cfg.image_ext)
    spec = replace(cfg.projection, deskew=deskew)
    if cfg.out.exists() and not cfg.out.is_dir():
        raise KittiFormatError(cfg.out, "output path is a file; expected a folder")
    maps = depth_maps(cfg.out, inputs.paths.name, cfg.kind)
    cam_dirs = [maps.cam_dir(cam) for cam in cfg.cams]
    for folder in cam_dirs:
        folder.mkdir(parents=True, exist_ok=True)
    with run_lock(maps.folder / LOCK_NAME, maps.folder):
        for folder in cam_dirs:
            remove_dead_temporaries(folder)  # left by a killed run
        frames = list(inputs.frames)
        summary = ProjectSummary(
            drive=str(inputs.paths.root),
            deskew=spec.deskew,
            frames=len(frames) + len(inputs.bad) + len(inputs.missing),
            bad=list(inputs.bad),
            missing=dict(inputs.missing),
            notice=inputs.notice,
            image_size=inputs.calib.image_size,
        )
        work = SkipFinished(
            partial(_project_frame, cfg, inputs, spec), None if cfg.overwrite else partial(_is_done, cfg, inputs)
        )
        try:
            with run_chunks(work, frames, chunk=CHUNK, jobs=cfg.n_jobs, desc="project", progress=progress) as results:
                rows = [r for part in results for r in part]
        finally:
            for folder in cam_dirs:
                remove_dead_temporaries(folder)
        done = [r for r in rows if r != SKIPPED and r.status == "done"]
        summary.skipped, summary.done = rows.count(SKIPPED), len(done)
        summary.bad = sorted(summary.bad + [r.error for r in rows if r != SKIPPED and r.status == "bad"])
        if done:
            summary.points_per_scan = float(np.mean([r.n_points for r in done]))
            summary.filled_per_camera = {c: float(np.mean([r.filled[i] for r in done])) for i, c in enumerate(cfg.cams)}
        _write_meta(maps, cfg, inputs, spec, summary.bad)  # missing frames and the notice come from inputs
        summary.seconds = time.perf_counter() - t0
        return summary


def _write_meta(maps: DepthMaps, cfg: ProjectConfig, inputs: DriveInputs, spec: ProjectionSpec, bad: list[str]) -> None:
    """``meta.json``: how the maps were made (read by audit and cache) and the frames left out."""
    meta = {
        "generator": "kittiprep project",
        "version": __version__,
        **spec.meta(),
        "deskew_reference": "velodyne_points/timestamps.txt (mid-sweep)",
        "cams": list(cfg.cams),
        "format": cfg.format,
        "pixel": "(round(u), round(v)), nearest point per pixel",
        "depth": "camera z in metres",
        "image_ext": inputs.paths.image_ext,
        "bad_frames": list(bad),
        "missing_frames": {str(f): r for f, r in inputs.missing},
        "notice": inputs.notice or None,
    }
    write_meta(maps, meta)
