"""Which of the selected frames exist: the one rule every stage that reads a split or drives uses.

A selection is a split file or a list of drives. Frames without their images are listed with
the reason, never fatal, so a partial download is used where it can be; what a stage needs
beyond the images it checks itself and adds to the same ``missing`` mapping.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from kitbase.errors import KittiFormatError
from kittiprep.io.layout import AUTO, COLOR_CAMS, DrivePaths, camera_folder
from kittiprep.io.splits import FrameRef, discover_frames, read_split

# What a frame lacks, in the words every stage records (``missing``, ``kittiprep inspect``).
DRIVE_MISSING = "drive not in the raw root"
SCAN_MISSING = "no scan"
ANNOTATED_MISSING = "no annotated map"


def image_missing(cam: int) -> str:
    return f"no {camera_folder(cam)}"


def projected_missing(cam: int) -> str:
    return f"no projected map of camera {cam}"


@dataclass(frozen=True)
class FoundFrame:
    """A selected frame whose images of ``cams`` exist (``images`` in ``cams`` order)."""

    ref: FrameRef
    paths: DrivePaths
    cams: tuple[int, ...]
    images: tuple[Path, ...]

    def image(self, cam: int) -> Path:
        return self.images[self.cams.index(cam)]


def selected_refs(
    raw: Path, split: Path | None = None, drives: tuple[str, ...] = (), image_ext: str = AUTO
) -> tuple[list[FrameRef], dict]:
    """The frames a split file names (or every frame of ``drives``, or of all under ``raw``), and
    how they were chosen (JSON-ready)."""
    if not Path(raw).is_dir():
        raise KittiFormatError(raw, "raw data root does not exist")
    if split is not None:
        parsed = read_split(split)
        return list(parsed.frames), {
            "split": str(Path(split).resolve()),
            "format": parsed.format,
            "lines": parsed.lines,
            "duplicates": parsed.duplicates,
            "frames": len(parsed.frames),
        }
    refs = discover_frames(Path(raw), tuple(drives), image_ext)
    return refs, {"drives": list(drives) or "all drives under the raw root", "frames": len(refs)}


def find_frames(
    raw: Path, refs: list[FrameRef], cams: tuple[int, ...] | None = COLOR_CAMS, image_ext: str = AUTO
) -> tuple[list[FoundFrame], list[tuple[FrameRef, str]]]:
    """``refs`` split into the frames whose images of ``cams`` exist (None: the cameras each frame's
    split lines name) and the others with their reasons, in order."""
    layouts: dict[str, DrivePaths] = {}
    found, missing = [], []
    for ref in refs:
        if ref.drive not in layouts:
            layouts[ref.drive] = DrivePaths.in_raw(raw, ref.date, ref.drive, image_ext, COLOR_CAMS)
        paths = layouts[ref.drive]
        if not paths.root.is_dir():
            missing.append((ref, DRIVE_MISSING))
            continue
        need = tuple(cams) if cams is not None else ref.cams
        images = tuple(paths.image(cam, ref.frame) for cam in need)
        lacking = [image_missing(cam) for cam, image in zip(need, images) if not image.is_file()]
        if lacking:
            missing.append((ref, ", ".join(lacking)))
            continue
        found.append(FoundFrame(ref, paths, need, images))
    return found, missing
