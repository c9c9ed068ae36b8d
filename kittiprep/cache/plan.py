"""The build plan: every sample's input files, checked before the cache file is touched.

Everything that can be checked without decoding is checked here (files present, PNG
headers and trailers, image and map sizes against the calibration, scans and OXTS for
the LiDAR sources), so bad input stops the build before any output exists. Frames whose
targets are absent (no annotated map for the ``annotated`` source, no scan for the LiDAR
sources) are not errors: they are counted and listed.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

from kittiprep.cache.config import CacheConfig
from kittiprep.cache.schema import SCHEMA_VERSION
from kittiprep.cache.splits import FrameRef, Split, discover_frames, read_split
from kittiprep.cache.targets import CAMS, LidarSpec
from kittiprep.calibration import Calibration, load_calibration
from kittiprep.errors import KittiFormatError
from kittiprep.io.images import is_complete_depth_png, png_header, read_depth_png
from kittiprep.io.layout import DrivePaths, depth_map_path
from kittiprep.project.inputs import DriveInputs, open_drive

ANNOTATED_SUBSETS = ("train", "val")


@dataclass(frozen=True)
class DriveContext:
    """What the workers need of one drive.

    Attributes:
        calib: calibration of the drive's day.
        inputs: the opened drive for the LiDAR sources, else None.
        lidar: how the LiDAR targets are made (deskew resolved for this drive), else None.
    """

    calib: Calibration
    inputs: DriveInputs | None = None
    lidar: LidarSpec | None = None


@dataclass(frozen=True)
class PlannedSample:
    """One stereo frame to cache.

    Attributes:
        ref: its identity.
        images: left (cam 2) and right (cam 3) image paths.
        annotated: the two annotated maps (``annotated`` source), else None.
    """

    ref: FrameRef
    images: tuple[Path, Path]
    annotated: tuple[Path, Path] | None = None


@dataclass(frozen=True)
class BuildPlan:
    """Samples in cache order, their drives, and the frames left out.

    Attributes:
        samples: in cache order.
        drives: drive name -> context.
        missing: ``<date>/<drive> <frame>`` of the selected frames without targets.
        selection: how the frames were chosen (JSON-ready: split file, its line counts, drives).
        key: digest of everything that decides the datasets' bytes (a resumed build must match it).
    """

    samples: tuple[PlannedSample, ...]
    drives: dict[str, DriveContext]
    missing: tuple[str, ...]
    selection: dict
    key: str


def check_image(path: Path, size: tuple[int, int], what: str) -> None:
    """Raise KittiFormatError unless ``path`` is a complete 8-bit colour PNG of ``size`` (w, h)."""
    if not path.is_file():
        raise KittiFormatError(path, f"{what} is missing")
    header = png_header(path)
    if header is None:
        raise KittiFormatError(path, f"{what} is unreadable: not a complete PNG file")
    width, height, depth, colour = header
    if depth != 8 or colour not in (2, 6):
        raise KittiFormatError(path, f"{what}: expected an 8-bit colour PNG, got bit depth {depth}, colour type {colour}")
    if (width, height) != tuple(size):
        raise KittiFormatError(path, f"{what}: expected size {size[0]}x{size[1]} (calibration), got {width}x{height}")


def check_annotated_map(path: Path, size: tuple[int, int]) -> None:
    """Raise KittiFormatError unless ``path`` is a complete uint16 map of ``size`` (w, h)."""
    if not is_complete_depth_png(path, size):
        read_depth_png(path, size)  # raises with the precise reason where it can decode the file
        raise KittiFormatError(path, "annotated map is not a complete 16-bit PNG")


def _annotated_paths(cfg: CacheConfig, ref: FrameRef) -> tuple[Path, Path] | None:
    assert cfg.annotated is not None
    subsets = (ref.subset,) if ref.subset else ANNOTATED_SUBSETS
    for subset in subsets:
        paths = tuple(depth_map_path(cfg.annotated, ref.drive, "groundtruth", cam, ref.frame, subset) for cam in CAMS)
        if all(p.is_file() for p in paths):
            return paths  # type: ignore[return-value]
    return None


def _select(cfg: CacheConfig) -> tuple[list[FrameRef], dict]:
    if not cfg.raw.is_dir():
        raise KittiFormatError(cfg.raw, "raw data root does not exist")
    if cfg.split is not None:
        split: Split = read_split(cfg.split)
        selection = {"split": str(cfg.split.resolve()), "format": split.format, "lines": split.lines,
                     "duplicates": split.duplicates, "frames": len(split.frames)}
        return list(split.frames), selection
    frames = discover_frames(cfg.raw, cfg.drives)
    selection = {"drives": list(cfg.drives) or "all drives under the raw root", "frames": len(frames)}
    return frames, selection


def _frame_missing(cfg: CacheConfig, ref: FrameRef, image: Path, what: str) -> KittiFormatError:
    if ref.line and cfg.split is not None:
        return KittiFormatError(cfg.split, f"line {ref.line}: names frame {ref.frame} of {ref.date}/{ref.drive}, "
                                           f"which does not exist ({image}: {what} is missing)")
    return KittiFormatError(image, f"{what} is missing")


def _open_drive(cfg: CacheConfig, root: Path, calib: Calibration) -> DriveContext:
    if not cfg.uses_lidar:
        return DriveContext(calib)
    inputs, deskew = open_drive(root, CAMS, cfg.deskew)
    if cfg.source != "filtered":
        spec = LidarSpec(bool(deskew), cfg.velocity_model)
    else:
        window = (cfg.occlusion_kernel, cfg.occlusion_threshold, cfg.occlusion_relative)
        spec = LidarSpec(bool(deskew), cfg.velocity_model, cfg.occlusion_method, window)
    return DriveContext(calib, inputs, spec)


def make_plan(cfg: CacheConfig) -> BuildPlan:
    """Select the frames, check their inputs and resolve every path.

    Raises:
        KittiFormatError: a missing root, split file or drive, a split line naming a frame
            that does not exist, a missing/unreadable/wrong-size image or annotated map, a
            bad scan or OXTS packet (LiDAR sources).
        ValueError: no selected frame has the targets the source needs.
    """
    if cfg.annotated is not None and not cfg.annotated.is_dir():
        raise KittiFormatError(cfg.annotated, "annotated maps' root does not exist")
    refs, selection = _select(cfg)
    calibs: dict[str, Calibration] = {}
    drives: dict[str, DriveContext] = {}
    samples, missing = [], []
    for ref in refs:
        root = cfg.raw / ref.date / ref.drive
        paths = DrivePaths(root)
        images = (paths.image(2, ref.frame), paths.image(3, ref.frame))
        for cam, image in zip(CAMS, images):
            if not image.is_file():
                raise _frame_missing(cfg, ref, image, f"image of camera {cam}")
        if ref.date not in calibs:
            calibs[ref.date] = load_calibration(root.parent)
        size = calibs[ref.date].image_size
        for cam, image in zip(CAMS, images):
            check_image(image, size, f"image of camera {cam}")
        annotated = None
        if cfg.source == "annotated":
            annotated = _annotated_paths(cfg, ref)
            if annotated is None:
                missing.append(ref.key)
                continue
            for path in annotated:
                check_annotated_map(path, size)
        elif not paths.scan(ref.frame).is_file():
            missing.append(ref.key)
            continue
        if ref.drive not in drives:
            drives[ref.drive] = _open_drive(cfg, root, calibs[ref.date])
        samples.append(PlannedSample(ref, images, annotated))
    if not samples:
        raise ValueError(f"no frame to cache: none of the {len(refs)} selected frames has {cfg.source} targets"
                         + (f" (e.g. {missing[0]})" if missing else ""))
    return BuildPlan(tuple(samples), drives, tuple(missing), selection, plan_key(cfg, samples, drives))


def plan_key(cfg: CacheConfig, samples: list[PlannedSample], drives: dict[str, DriveContext]) -> str:
    """SHA-256 of the schema version, the content settings and every sample's input files."""
    content = {
        "schema": SCHEMA_VERSION, "content": cfg.content(),
        "deskew": {d: c.lidar.deskew for d, c in drives.items() if c.lidar is not None},
        "samples": [[s.ref.key, *map(str, s.images), *(map(str, s.annotated) if s.annotated else ())] for s in samples],
    }
    return hashlib.sha256(json.dumps(content, sort_keys=True).encode()).hexdigest()
