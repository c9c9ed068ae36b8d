"""A KITTI raw drive opened for reading scans: calibration, frames, sweep timing, OXTS.

The library every stage that reads scans uses (``project``, ``audit-occlusions``,
``cache``); it checks the drive before any work starts.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np

from kitbase.errors import KittiFormatError
from kittiprep.calibration import Calibration, load_calibration
from kittiprep.geometry.sweep import SweepMotion, sweep_motion
from kittiprep.io.frame_selection import SCAN_MISSING, image_missing
from kittiprep.io.layout import AUTO, DrivePaths
from kittiprep.io.oxts import read_oxts
from kittiprep.io.timestamps import read_timestamps
from kittiprep.io.velodyne import ROW_BYTES, read_scan


@dataclass(frozen=True)
class DriveInputs:
    """A raw drive opened for reading scans.

    Attributes:
        paths: file layout (the image extension resolved).
        calib: calibration of the day.
        frames: frame numbers with every input present (scan, images, OXTS packet when deskewing).
        t_start, t_mid, t_end: sweep timing indexed by frame number (None without OXTS deskew).
        has_oxts: whether ``oxts/data`` holds packets.
        bad: one ``"<file>: <reason>"`` per frame left out by ``skip_bad`` (sorted by frame).
        missing: ``(frame, reason)`` of the frames left out for a missing input (a gap:
            ``no scan``, ``no image_03``, ``no OXTS packet``), sorted by frame.
        notice: one line on what was done differently for this drive (no usable OXTS), else "".
    """

    paths: DrivePaths
    calib: Calibration
    frames: tuple[int, ...]
    t_start: np.ndarray | None
    t_mid: np.ndarray | None
    t_end: np.ndarray | None
    has_oxts: bool
    bad: tuple[str, ...] = ()
    missing: tuple[tuple[int, str], ...] = ()
    notice: str = ""

    @cached_property
    def frame_set(self) -> frozenset[int]:
        return frozenset(self.frames)

    @cached_property
    def missing_reasons(self) -> dict[int, str]:
        return dict(self.missing)

    def scan(self, frame: int) -> np.ndarray:
        return read_scan(self.paths.scan(frame))

    def motion(self, frame: int, model: str) -> SweepMotion:
        """Sweep motion of ``frame`` from its OXTS packet (compensated to mid-sweep)."""
        if self.t_start is None:
            raise KittiFormatError(self.paths.scan_timestamps(), "sweep timestamps are needed for motion compensation")
        packet = read_oxts(self.paths.oxts(frame))
        return sweep_motion(
            packet, float(self.t_start[frame]), float(self.t_end[frame]), float(self.t_mid[frame]), model
        )


def count_reasons(missing: Iterable[tuple[object, str]]) -> dict[str, int]:
    """How many frames lack each input: ``{"no scan": 3, "no image_03": 1}`` (a frame may count twice)."""
    counts: dict[str, int] = {}
    for _, reason in missing:
        for part in reason.split(", "):
            counts[part] = counts.get(part, 0) + 1
    return dict(sorted(counts.items()))


NO_PACKET = "no OXTS packet"
# A frame that lacks only its OXTS packet is still usable without motion compensation.
NO_PACKET_HINT = "--no-deskew keeps the frames without an OXTS packet"


def render_missing(missing: Iterable[tuple[object, str]]) -> str:
    """``"no scan 3, no image_03 1"`` (or ``"none"``), for one-screen summaries; where frames lack
    an OXTS packet, it says that ``--no-deskew`` keeps them."""
    counts = count_reasons(missing)
    text = ", ".join(f"{k} {v}" for k, v in counts.items()) or "none"
    return f"{text} ({NO_PACKET_HINT})" if NO_PACKET in counts else text


def _timing(paths: DrivePaths, n_needed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    out = []
    for which in ("start", "", "end"):
        path = paths.scan_timestamps(which)
        stamps = read_timestamps(path)
        if len(stamps) < n_needed:
            raise KittiFormatError(
                path, f"expected at least {n_needed} timestamps (one per frame number), got {len(stamps)}"
            )
        out.append(stamps)
    start, mid, end = out
    bad = np.nonzero(~(end[:n_needed] > start[:n_needed]))[0]
    if bad.size:
        raise KittiFormatError(paths.scan_timestamps("end"), f"sweep of frame {int(bad[0])} ends before it starts")
    return start, mid, end


def _scan_fault(paths: DrivePaths, frame: int) -> KittiFormatError | None:
    """What the pre-check finds wrong with a frame's scan that is there, or None."""
    size = paths.scan(frame).stat().st_size
    if size == 0 or size % ROW_BYTES:
        return KittiFormatError(
            paths.scan(frame), f"size {size} bytes: empty or not a multiple of {ROW_BYTES} (x, y, z, r float32)"
        )
    return None


def oxts_unusable(packets: set[int] | None, scans: set[int]) -> str:
    """Why a drive's OXTS cannot compensate motion ("" where it can).

    Args:
        packets: frame numbers with an OXTS packet; None without an ``oxts/data`` folder.
        scans: frame numbers with a scan.
    """
    if packets is None:
        return "no OXTS data (oxts/data is missing)"
    if not packets & scans:
        return "no usable OXTS data (oxts/data holds no packet of a scanned frame)"
    return ""


def frame_gaps(frame: int, scans: set[int], images: dict[int, set[int]], packets: set[int] | None) -> str:
    """The inputs ``frame`` lacks, as the stages record them (``"no scan, no image_03"``), or "".

    Args:
        images: camera -> frame numbers with an image.
        packets: frame numbers with an OXTS packet, or None when not deskewing.
    """
    gaps = ([] if frame in scans else [SCAN_MISSING]) + [
        image_missing(c) for c, have in images.items() if frame not in have
    ]
    if packets is not None and frame in scans and frame not in packets:
        gaps.append(NO_PACKET)
    return ", ".join(gaps)


def open_drive(
    drive: str | Path, cams: tuple[int, ...], deskew: bool | None, skip_bad: bool = False, image_ext: str = AUTO
) -> tuple[DriveInputs, bool]:
    """Open and validate a drive.

    Frames are numbers (the union of those with a scan or an image of ``cams``): a frame
    whose scan, image or (when deskewing) OXTS packet is missing is a gap, left out and
    listed in ``inputs.missing`` with the reason; it never stops the run. A frame whose
    files are present but malformed (a ``.bin`` that is empty or not a multiple of 16
    bytes) raises, unless ``skip_bad``.

    Args:
        deskew: None = where the drive has usable OXTS data; without it the drive is
            projected without motion compensation and ``inputs.notice`` says so.
        skip_bad: leave frames with a malformed file out of ``inputs.frames`` and record them
            in ``inputs.bad`` instead of raising. Faults of the drive as a whole
            (calibration, timestamps, no scans) still raise.
        image_ext: ``png``, ``jpg`` or ``auto`` (see :func:`kittiprep.io.layout.detect_image_ext`).

    Returns:
        ``(inputs, deskew)`` with ``deskew`` resolved.

    Raises:
        KittiFormatError: naming the first bad file and why.
    """
    paths = DrivePaths.from_folder(drive, image_ext, cams)
    calib = load_calibration(paths.date_dir)
    scans = set(paths.frames())
    if not scans:
        raise KittiFormatError(paths.scan_dir, "no .bin scans in the drive")
    images = {cam: set(paths.image_frames(cam)) for cam in cams}
    packets = set(paths.oxts_frames())
    unusable = oxts_unusable(packets if paths.oxts_dir.is_dir() else None, scans)
    notice = ""
    if deskew is None:
        deskew = not unusable
        if unusable:
            notice = f"{unusable}: projected without motion compensation"
    if deskew and unusable:
        raise KittiFormatError(paths.oxts_dir, f"motion compensation needs OXTS data (or pass --no-deskew): {unusable}")
    frames, bad, missing = [], [], []
    for frame in sorted(scans.union(*images.values())):
        gaps = frame_gaps(frame, scans, images, packets if deskew else None)
        if gaps:
            missing.append((frame, gaps))
            continue
        fault = _scan_fault(paths, frame)
        if fault is None:
            frames.append(frame)
        elif skip_bad:
            bad.append(str(fault))
        else:
            raise fault
    if not frames:
        first = bad[0] if bad else f"frame {missing[0][0]}: {missing[0][1]}"
        raise KittiFormatError(paths.root, f"no frame has all its inputs (first: {first})")
    timing = _timing(paths, max(frames) + 1) if deskew else (None, None, None)
    return DriveInputs(paths, calib, tuple(frames), *timing, bool(packets), tuple(bad), tuple(missing), notice), deskew
