"""Which stereo frames a cache or an evaluation uses: split files of the field, or whole drives.

Formats: monodepth2's ``<date>/<drive> <frame> [l|r]`` lines, and the SemiDepth authors'
four paths per line (left and right raw images, left and right annotated maps). A frame named
twice (``l`` and ``r``) is one sample, placed by its first mention.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

from kitbase.errors import KittiFormatError
from kittiprep.io.layout import (
    ANNOTATED_MAP_RE,
    AUTO,
    DATE_DRIVE_RE,
    DRIVE_NAME_RE,
    RAW_IMAGE_RE,
    DrivePaths,
    raw_drives,
)
from kittiprep.io.text import read_text

FORMATS = ("monodepth2", "semidepth")
SIDES = {2: "l", 3: "r"}  # the side a monodepth2 line names for each colour camera
CAM_OF_SIDE = {side: cam for cam, side in SIDES.items()}


@dataclass(frozen=True, order=True)
class FrameRef:
    """One stereo frame of a raw drive (``drive`` the folder name). ``subset``: the annotated maps'
    folder where the split names it; ``line``: the first line naming it (0: none); ``cams``: the
    cameras its lines name, in order (no side: camera 2)."""

    date: str
    drive: str
    frame: int
    subset: str | None = field(default=None, compare=False)
    line: int = field(default=0, compare=False)
    cams: tuple[int, ...] = field(default=(2,), compare=False)

    @property
    def key(self) -> str:
        return f"{self.date}/{self.drive} {self.frame}"


@dataclass(frozen=True)
class Split:
    """A parsed split file: its distinct ``frames`` by first line, and ``line_refs``, one per line
    with the one camera it names (the order of per-line files such as ``gt_depths.npz``)."""

    path: Path
    format: str
    frames: tuple[FrameRef, ...]
    lines: int
    duplicates: int
    line_refs: tuple[FrameRef, ...] = ()


def split_line(ref: FrameRef, cam: int = 2) -> str:
    """The monodepth2 split line naming ``ref``'s image of ``cam``."""
    return f"{ref.key} {SIDES[cam]}"


def parse_drive_name(name: str) -> tuple[str, str]:
    """``(date, drive)`` from ``<drive>`` or ``<date>/<drive>`` (ValueError if neither)."""
    name = name.strip().rstrip("/")
    m = DATE_DRIVE_RE.match(name) or DRIVE_NAME_RE.match(name)
    if not m or ("date2" in m.groupdict() and m["date2"] != m["date"]):
        raise ValueError(f"not a KITTI drive name: {name!r} (expected like 2011_09_26_drive_0001_sync)")
    return m["date"], m["drive"]


def _monodepth2_line(parts: list[str], where: str) -> FrameRef:
    m = DATE_DRIVE_RE.match(parts[0])
    if not m or m["date2"] != m["date"]:
        raise ValueError(f"{where}: expected '<date>/<date>_drive_<NNNN>_sync', got {parts[0]!r}")
    if not parts[1].isdigit():
        raise ValueError(f"{where}: frame index is not a number: {parts[1]!r}")
    if len(parts) == 3 and parts[2] not in CAM_OF_SIDE:
        raise ValueError(f"{where}: side must be {' or '.join(map(repr, CAM_OF_SIDE))}, got {parts[2]!r}")
    return FrameRef(m["date"], m["drive"], int(parts[1]), cams=(CAM_OF_SIDE[parts[2]] if len(parts) == 3 else 2,))


def _semidepth_line(parts: list[str], where: str) -> FrameRef:
    found = []
    for text, pattern, cam in zip(parts, (RAW_IMAGE_RE, RAW_IMAGE_RE, ANNOTATED_MAP_RE, ANNOTATED_MAP_RE), "2323"):
        m = pattern.search(text)
        if not m or m["cam"] != cam:
            raise ValueError(
                f"{where}: {text!r} is not a camera-{cam} {'image' if pattern is RAW_IMAGE_RE else 'annotated map'} path"
            )
        found.append(m)
    if len({(m["drive"], int(m["frame"])) for m in found}) != 1:
        raise ValueError(f"{where}: the four paths do not name one frame of one drive")
    if found[2]["subset"] != found[3]["subset"]:
        raise ValueError(f"{where}: the two annotated maps lie in different subsets")
    m = found[0]
    return FrameRef(m["date"], m["drive"], int(m["frame"]), found[2]["subset"])


def parse_split_text(text: str, path: str | Path = "<string>") -> Split:
    """Parse a split file's contents (KittiFormatError: empty, malformed line, or mixed formats)."""
    frames: dict[tuple[str, int], FrameRef] = {}
    per_line: list[FrameRef] = []
    lines, fmt = 0, None
    for lineno, line in enumerate(text.splitlines(), start=1):
        parts = line.split()
        if not parts or parts[0].startswith("#"):
            continue
        lines += 1
        kind = "semidepth" if len(parts) == 4 else "monodepth2" if len(parts) in (2, 3) else None
        try:
            if kind is None:
                raise ValueError(
                    f"line {lineno}: expected '<date>/<drive> <frame> <l|r>' or four image/map paths, got {len(parts)} fields"
                )
            if fmt is not None and kind != fmt:
                raise ValueError(f"line {lineno}: a {kind} line in a {fmt} split")
            fmt = kind
            ref = (_semidepth_line if kind == "semidepth" else _monodepth2_line)(parts, f"line {lineno}")
        except ValueError as exc:
            raise KittiFormatError(path, str(exc)) from None
        per_line.append(replace(ref, line=lineno))
        first = frames.setdefault((ref.drive, ref.frame), replace(ref, line=lineno))
        if ref.cams[0] not in first.cams:  # the frame's other side
            frames[(ref.drive, ref.frame)] = replace(first, cams=first.cams + ref.cams)
    if fmt is None:
        raise KittiFormatError(path, "split file names no frame")
    return Split(Path(path), fmt, tuple(frames.values()), lines, lines - len(frames), tuple(per_line))


def read_split(path: str | Path) -> Split:
    path = Path(path)
    if not path.is_file():
        raise KittiFormatError(path, "split file does not exist")
    return parse_split_text(read_text(path), path)


def discover_frames(raw: Path, drives: tuple[str, ...] = (), image_ext: str = AUTO) -> list[FrameRef]:
    """Every frame with an image of camera 2 or 3 (a frame lacking one is kept: the stage reports it) of the
    named drives (or of all under ``raw``), by drive then frame."""
    raw = Path(raw)
    if not raw.is_dir():
        raise KittiFormatError(raw, "raw data root does not exist")
    if drives:
        names = [parse_drive_name(d) for d in drives]
        for date, drive in names:
            if not (raw / date / drive).is_dir():
                raise KittiFormatError(raw / date / drive, "drive folder does not exist")
    else:
        names = raw_drives(raw)
        if not names:
            raise KittiFormatError(raw, "no drive folders (<date>/<date>_drive_<NNNN>_sync) under the raw root")
    out: dict[tuple[str, int], FrameRef] = {}
    for date, drive in names:
        paths = DrivePaths.in_raw(raw, date, drive, image_ext)
        if not paths.image_dir(2).is_dir():
            raise KittiFormatError(paths.image_dir(2), "not a raw drive: image_02/data is missing")
        for frame in sorted(set(paths.image_frames(2)) | set(paths.image_frames(3))):
            out.setdefault((drive, frame), FrameRef(date, drive, frame))
    return list(out.values())
