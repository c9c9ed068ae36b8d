"""What a KITTI root holds, read from folder listings and file headers (``kittiprep inspect``).

Nothing is decoded: frames are numbers from the listings (real sync drives have gaps), image sizes
come from the PNG or JPEG header, calibrations are parsed. ``all_headers`` reads every image's
header instead of each camera's first and last (on a cold disk, the slow part).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

from kitbase.errors import KittiFormatError, require_roots
from kittiprep.calibration import load_calibration
from kittiprep.io.images import colour_image_header
from kittiprep.io.layout import (
    AUTO,
    CALIB_FILES,
    COLOR_CAMS,
    DATE_PATTERN,
    DEPTH_SUBSETS,
    DRIVE_NAME_RE,
    GROUNDTRUTH,
    VELODYNE_RAW,
    DrivePaths,
    detect_image_ext,
    find_depth_maps,
    frame_numbers,
    raw_drives,
)
from kittiprep.io.stage_files import MAP_FORMATS
from kittiprep.raw_drive import frame_gaps, oxts_unusable

DATE_RE = re.compile(rf"^{DATE_PATTERN}$")


@dataclass
class DateFacts:
    """One recording date's folder: its calibration files and what they say."""

    date: str
    calib_missing: list[str] = field(default_factory=list)
    calib_error: str = ""
    image_size: tuple[int, int] | None = None  # (width, height) of the rectified images, from the calibration
    fx: float | None = None


@dataclass
class DriveFacts:
    """One drive: which frame numbers have which files (``oxts``, ``annotated``, ``projected``: None
    without such a folder), the image extension, per camera the ``(width, height)`` sizes seen,
    and ``"<file>: <reason>"`` for each header unreadable, not 8-bit colour or of another size."""

    date: str
    name: str
    image_ext: str = "png"
    ext_error: str = ""
    scans: set[int] = field(default_factory=set)
    images: dict[int, set[int]] = field(default_factory=dict)
    oxts: set[int] | None = None
    sizes: dict[int, list[tuple[int, int]]] = field(default_factory=dict)
    header_problems: list[str] = field(default_factory=list)
    annotated: dict[int, set[int]] | None = None
    annotated_subset: str | None = None
    projected: dict[int, set[int]] | None = None

    @property
    def frames(self) -> set[int]:
        """Every frame number with a scan or an image."""
        return self.scans.union(*self.images.values())

    @property
    def oxts_unusable(self) -> str:
        """Why :func:`kittiprep.raw_drive.open_drive` would not compensate motion ("" where it would)."""
        return oxts_unusable(self.oxts, self.scans)

    def gaps(self) -> dict[int, str]:
        """Frame number -> the inputs it lacks, as ``project`` records them (deskewing if OXTS is usable)."""
        packets = None if self.oxts_unusable else self.oxts
        gaps = {frame: frame_gaps(frame, self.scans, self.images, packets) for frame in sorted(self.frames)}
        return {frame: why for frame, why in gaps.items() if why}


@dataclass
class Inventory:
    """A raw root (and optionally annotated and projected roots) as found."""

    root: Path
    annotated_root: Path | None
    projected_root: Path | None
    dates: dict[str, DateFacts]
    drives: dict[str, DriveFacts]
    all_headers: bool


def _date_facts(date_dir: Path) -> DateFacts:
    facts = DateFacts(date_dir.name, [n for n in CALIB_FILES if not (date_dir / n).is_file()])
    try:
        calib = load_calibration(date_dir)
        facts.image_size, facts.fx = calib.image_size, float(calib.K(2)[0, 0])
    except KittiFormatError as exc:
        facts.calib_error = str(exc)
    return facts


def _read_headers(facts: DriveFacts, paths: DrivePaths, expected: tuple[int, int] | None, all_headers: bool) -> None:
    for cam in COLOR_CAMS:
        frames = sorted(facts.images[cam])
        chosen = frames if all_headers else sorted({frames[0], frames[-1]}) if frames else []
        sizes = set()
        for frame in chosen:
            path = paths.image(cam, frame)
            header = colour_image_header(path)
            if header is None:
                facts.header_problems.append(f"{path}: not a complete .{paths.image_ext} file")
                continue
            w, h, colour = header
            sizes.add((w, h))
            if not colour:
                facts.header_problems.append(f"{path}: not an 8-bit colour image")
            elif expected is not None and (w, h) != tuple(expected):
                facts.header_problems.append(f"{path}: {w}x{h}, the calibration says {expected[0]}x{expected[1]}")
        facts.sizes[cam] = sorted(sizes)


def _maps(root: Path | None, name: str, kind: str, subsets, suffixes: tuple) -> tuple[dict | None, str | None]:
    maps = None if root is None else find_depth_maps(root, name, kind, subsets)
    if maps is None:
        return None, None
    found = {c: set().union(*(frame_numbers(maps.cam_dir(c), s) for s in suffixes)) for c in COLOR_CAMS}
    subset = maps.folder.parents[2].name if maps.folder.parents[2] != Path(root) else None
    return found, subset


def _drive_facts(inv: Inventory, date: DateFacts, name: str, image_ext: str) -> DriveFacts:
    """What one drive holds (see :class:`DriveFacts`)."""
    root = inv.root / date.date / name
    facts = DriveFacts(date.date, name)
    try:
        facts.image_ext = detect_image_ext(root, COLOR_CAMS, image_ext)
    except KittiFormatError as exc:
        facts.ext_error = exc.reason
    paths = DrivePaths(root, facts.image_ext)
    facts.scans = set(paths.frames())
    facts.images = {c: set(paths.image_frames(c)) for c in COLOR_CAMS}
    facts.oxts = set(paths.oxts_frames()) if paths.oxts_dir.is_dir() else None
    if not facts.ext_error:
        _read_headers(facts, paths, date.image_size, inv.all_headers)
    facts.annotated, facts.annotated_subset = _maps(inv.annotated_root, name, GROUNDTRUTH, DEPTH_SUBSETS, (".png",))
    suffixes = tuple(f".{f}" for f in MAP_FORMATS)
    facts.projected, _ = _maps(inv.projected_root, name, VELODYNE_RAW, (None, *DEPTH_SUBSETS), suffixes)
    return facts


def scan_root(
    raw: str | Path,
    annotated: str | Path | None = None,
    projected: str | Path | None = None,
    image_ext: str = AUTO,
    all_headers: bool = False,
) -> Inventory:
    """Every date and drive under ``raw`` (``<date>/<date>_drive_<NNNN>_sync``); KittiFormatError if
    ``raw`` (or a given annotated or projected root) does not exist."""
    raw = Path(raw)
    require_roots((raw, "raw data root"), (annotated, "annotated maps' root"), (projected, "projected maps' root"))
    roots = (None if r is None else Path(r) for r in (annotated, projected))
    inv = Inventory(raw, *roots, {}, {}, all_headers)
    for date, name in raw_drives(raw):
        if date not in inv.dates:
            inv.dates[date] = _date_facts(raw / date)
        inv.drives[name] = _drive_facts(inv, inv.dates[date], name, image_ext)
    if not inv.drives:
        raise KittiFormatError(raw, _no_drive(raw))
    return inv


RAW_LAYOUT = "RAW/<date>/<date>_drive_NNNN_sync/"  # what a raw root holds


def _holds_drives(folder: Path) -> bool:
    """Whether ``folder`` is a raw root: some ``<date>/<date>_drive_NNNN_sync`` folder in it."""
    try:
        dates = (d for d in folder.iterdir() if d.is_dir() and DATE_RE.match(d.name))
        return any(any(DRIVE_NAME_RE.match(x.name) for x in d.iterdir() if x.is_dir()) for d in dates)
    except OSError:  # unreadable: not one to point to
        return False


def _no_drive(raw: Path) -> str:
    """Why ``raw`` is no raw root, in one line: what it holds, what was expected, and the folder the
    user may have meant (a raw root below it, or the one above a date or drive folder)."""
    found = sorted(p.name + ("/" if p.is_dir() else "") for p in raw.iterdir())
    holds = f"it holds {', '.join(found[:6])}{' ...' if len(found) > 6 else ''}" if found else "it is empty"
    if DRIVE_NAME_RE.match(raw.name):
        hint = f"; it is a drive's folder: give {raw.parent.parent}"
    elif DATE_RE.match(raw.name):
        hint = f"; it is a date's folder: give {raw.parent}"
    else:
        below = [d for d in sorted(raw.iterdir()) if d.is_dir() and _holds_drives(d)]
        hint = f"; the raw root is {below[0]}" if below else ""
    return f"no drive folder found: expected {RAW_LAYOUT} (the root above the dates), {holds}{hint}"
