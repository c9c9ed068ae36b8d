"""Test helpers: long drives made cheaply from a short one, by linking its frames (for
throughput, memory and resumption tests; the scene jumps back every ``len(src)`` frames),
damaged copies of a cache (for the readers' and verify-cache's fault tests), and the loky
workers a process has left running."""

from __future__ import annotations

import os
import shutil
from functools import partial
from pathlib import Path

import h5py
import numpy as np

from kittiprep.cache.file import edit_file
from kittiprep.io.layout import CALIB_FILES, COLOR_CAMS, DrivePaths, drive_name
from kittiprep.io.splits import FrameRef, split_line
from kittiprep.io.timestamps import read_timestamps, write_timestamps
from kittiprep.synth.timeline import PERIOD


def replicate_drive(src: DrivePaths, dst_raw: Path, n_frames: int) -> DrivePaths:
    """A drive of ``n_frames`` whose frame k links to ``src`` frame ``k % len(src)``; calibration
    copied, timestamps continued at the sweep period, so every file is as ``project`` expects."""
    src_frames = src.frames()
    dst = DrivePaths.in_raw(dst_raw, src.date, src.name)
    if dst.root.exists():
        shutil.rmtree(dst.root)
    dst.date_dir.mkdir(parents=True, exist_ok=True)
    for name in CALIB_FILES:
        shutil.copy(src.date_dir / name, dst.date_dir / name)
    files = [DrivePaths.scan, DrivePaths.oxts, *(partial(DrivePaths.image, cam=c) for c in COLOR_CAMS)]
    for path_of in files:
        path_of(dst, frame=0).parent.mkdir(parents=True)
        for k in range(n_frames):
            os.symlink(path_of(src, frame=src_frames[k % len(src_frames)]), path_of(dst, frame=k))
    idx = np.arange(n_frames)
    for src_stamps, dst_stamps in zip(src.timestamp_files(COLOR_CAMS), dst.timestamp_files(COLOR_CAMS)):
        stamps = read_timestamps(src_stamps)
        write_timestamps(dst_stamps, stamps[idx % len(stamps)] + (idx // len(stamps)) * len(stamps) * PERIOD)
    return dst


def link_copy_drive(src: DrivePaths, dst_raw: Path, drive: str) -> DrivePaths:
    """``dst_raw/<date>/<date>_drive_<drive>_sync``: every file a link to ``src``'s (calibration
    copied), so a test can delete, convert or replace files without touching the source."""
    dst = DrivePaths(Path(dst_raw) / src.date / drive_name(src.date, drive))
    dst.date_dir.mkdir(parents=True, exist_ok=True)
    for name in CALIB_FILES:
        if not (dst.date_dir / name).exists():
            shutil.copy(src.date_dir / name, dst.date_dir / name)
    shutil.copytree(src.root, dst.root, copy_function=os.symlink)
    return dst


def convert_images_to_jpg(drive: DrivePaths, cams: tuple[int, ...] = COLOR_CAMS, quality: int = 95) -> DrivePaths:
    """Replace a drive's ``.png`` images by ``.jpg`` ones, as monodepth2's instructions do."""
    from kittiprep.io.images import png_to_jpeg

    for cam in cams:
        for png in sorted(drive.image_dir(cam).glob("*.png")):
            png_to_jpeg(png, quality)
    return DrivePaths(drive.root, "jpg")


def write_split(path: Path, drives: list[DrivePaths], frames: tuple[int, ...]) -> Path:
    """A monodepth2 split file naming ``frames`` of each of ``drives`` (left side)."""
    Path(path).write_text("".join(split_line(FrameRef(d.date, d.name, k)) + "\n" for d in drives for k in frames))
    return Path(path)


def empty_cache(path: Path) -> None:
    """Resize every dataset of a cache to 0 samples (offsets to the single 0), in place."""
    with edit_file(path) as f:
        names = []
        f.visititems(lambda name, obj: names.append(name) if isinstance(obj, h5py.Dataset) else None)
        for name in names:
            f[name].resize(1 if name.endswith("offsets") else 0, axis=0)
            if name.endswith("offsets"):
                f[name][0] = 0
        f.attrs["n_samples"] = 0
        f.attrs["samples_done"] = 0


def flip_pixel(path: Path, sample: int, view: str = "left") -> None:
    """Change one pixel of a sample's image in place (its checksum no longer matches)."""
    with edit_file(path) as f:
        f[view][sample, 0, 0, 0] = (int(f[view][sample, 0, 0, 0]) + 128) % 256


def loky_workers(parent: int | None = None) -> list[int]:
    """Pids of the live loky workers (not the resource tracker) of ``parent`` (default: this process)."""
    parent = os.getpid() if parent is None else parent
    found = []
    for status in Path("/proc").glob("[0-9]*/status"):
        try:
            lines = status.read_text().splitlines()
            ppid = int(next(ln for ln in lines if ln.startswith("PPid:")).split()[1])
            state = next(ln for ln in lines if ln.startswith("State:")).split()[1]
            cmdline = (status.parent / "cmdline").read_bytes()
        except (OSError, StopIteration, ValueError):
            continue
        if ppid == parent and state != "Z" and b"resource_tracker" not in cmdline and b"loky" in cmdline:
            found.append(int(status.parent.name))
    return found
