"""Which of the selected frames exist: the one rule every stage that reads a split or drives uses.

A selection is a split file (:mod:`kittiprep.io.splits`) or a list of drives (all their
frames). :func:`select_frames` returns the frames whose images are there, with their
paths, and the others by name with the reason (``drive not in the raw root``, ``no
image_02``, ...), so a partial download is scored, cached or projected where it can be
and what is absent is listed, never fatal. What a stage needs beyond the images (an
annotated map, a scan) it checks itself and adds to the same ``missing`` mapping.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from kitbase.errors import KittiFormatError
from kittiprep.io.layout import AUTO, COLOR_CAMS, DrivePaths, camera_folder
from kittiprep.io.splits import FrameRef, discover_frames, read_split

# What a frame lacks, in the words every stage records (``missing``, ``kittiprep inspect``).
DRIVE_MISSING = "drive not in the raw root"
SCAN_MISSING = "no scan"
ANNOTATED_MISSING = "no annotated map"


def image_missing(cam: int) -> str:
    """The reason of a frame without its image of ``cam``."""
    return f"no {camera_folder(cam)}"


def projected_missing(cam: int) -> str:
    """The reason of a frame without its projected map of ``cam``."""
    return f"no projected map of camera {cam}"


@dataclass(frozen=True)
class FoundFrame:
    """A selected frame whose images exist.

    Attributes:
        ref: its identity (and, from a split, the cameras its lines name).
        paths: its drive's files.
        cams: the cameras whose images were required.
        images: those images, in ``cams`` order.
    """

    ref: FrameRef
    paths: DrivePaths
    cams: tuple[int, ...]
    images: tuple[Path, ...]

    def image(self, cam: int) -> Path:
        """The image of ``cam`` (one of :attr:`cams`)."""
        return self.images[self.cams.index(cam)]


@dataclass(frozen=True)
class FrameSelection:
    """The frames selected, split into those found and those missing.

    Attributes:
        found: in selection order.
        missing: ``<date>/<drive> <frame>`` -> reason, in selection order.
        selection: how the frames were chosen (JSON-ready: the split file and its line
            counts, or the drives).
    """

    found: tuple[FoundFrame, ...]
    missing: dict[str, str] = field(default_factory=dict)
    selection: dict = field(default_factory=dict)

    @property
    def count(self) -> int:
        """Frames selected."""
        return len(self.found) + len(self.missing)


def selected_refs(
    raw: Path, split: Path | None = None, drives: tuple[str, ...] = (), image_ext: str = AUTO
) -> tuple[list[FrameRef], dict]:
    """The frames a split file names (or every frame of ``drives``, or of every drive under
    ``raw``), and how they were chosen (JSON-ready).

    Raises:
        KittiFormatError: ``raw`` or the split file does not exist, a malformed split, a
            named drive that does not exist (drives only), no drive under ``raw``.
        ValueError: a malformed drive name.
    """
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
    """Split ``refs`` into the frames whose images exist and the others, with reasons.

    Args:
        raw: the raw root (``RAW/<date>/<drive>``).
        refs: the frames.
        cams: the cameras every frame needs an image of; None: the cameras each frame's
            split lines name (``FrameRef.cams``: ``l`` is camera 2, ``r`` camera 3).
        image_ext: ``png``, ``jpg`` or ``auto`` (per drive, :func:`kittiprep.io.layout.detect_image_ext`).

    Returns:
        The frames found, in order, and the others with their reasons, in order.

    Raises:
        KittiFormatError: a drive whose images are both .png and .jpg (with ``auto``).
    """
    layouts: dict[str, DrivePaths] = {}
    found: list[FoundFrame] = []
    missing: list[tuple[FrameRef, str]] = []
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


def select_frames(
    raw: Path,
    split: Path | None = None,
    drives: tuple[str, ...] = (),
    cams: tuple[int, ...] | None = COLOR_CAMS,
    image_ext: str = AUTO,
) -> FrameSelection:
    """:func:`selected_refs` then :func:`find_frames`: the selection's frames found and missing."""
    refs, selection = selected_refs(raw, split, drives, image_ext)
    found, missing = find_frames(raw, refs, cams, image_ext)
    return FrameSelection(tuple(found), {ref.key: reason for ref, reason in missing}, selection)
