"""The build plan: every sample's input files, checked before the cache file is touched.

Everything that can be checked without decoding is checked here (files present, PNG
headers and trailers, image and map sizes against the calibration, scans and OXTS for
the LiDAR sources), so bad input stops the build before any output exists. Frames whose
targets are absent (no annotated map for the ``annotated`` and ``audited`` sources, no
scan or projected map for the LiDAR sources) are not errors: they are counted and listed.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, replace
from pathlib import Path

from kittiprep.cache.config import CacheConfig
from kittiprep.cache.schema import SCHEMA_VERSION
from kittiprep.io.splits import FrameRef, Split, discover_frames, read_split
from kittiprep.cache.targets import CAMS, LidarInputs
from kittiprep.calibration import Calibration, load_calibration
from kittiprep.errors import KittiFormatError
from kittiprep.io.images import is_complete_depth_png, png_header, read_depth_png
from kittiprep.io.layout import OCCLUSION_FLAGS, VELODYNE_FILTERED, VELODYNE_RAW, DrivePaths, annotated_maps
from kittiprep.io.stage_files import locate, projected_map_path, read_meta
from kittiprep.lidar_maps import agree_with_upstream
from kittiprep.raw_drive import open_drive


@dataclass(frozen=True)
class DriveContext:
    """What the workers need of one drive.

    Attributes:
        calib: calibration of the drive's day.
        lidar: where the LiDAR sources' targets come from (deskew resolved for this drive), else None.
        upstream: the ``meta.json`` of the projected maps and flags read (provenance), by kind.
    """

    calib: Calibration
    lidar: LidarInputs | None = None
    upstream: dict | None = None


@dataclass(frozen=True)
class PlannedSample:
    """One stereo frame to cache.

    Attributes:
        ref: its identity.
        images: left (cam 2) and right (cam 3) image paths.
        annotated: the two annotated maps (``annotated`` and ``audited`` sources), else None.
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


def check_depth_map(path: Path, size: tuple[int, int], what: str = "annotated map") -> None:
    """Raise KittiFormatError unless ``path`` is a complete uint16 map of ``size`` (w, h)."""
    if not is_complete_depth_png(path, size):
        read_depth_png(path, size)  # raises with the precise reason where it can decode the file
        raise KittiFormatError(path, f"{what} is not a complete 16-bit PNG")


def _lidar_frame_missing(ctx: DriveContext, frame: int, size: tuple[int, int]) -> bool:
    """Whether the frame lacks projected maps (checking those that exist, and the flags)."""
    lidar = ctx.lidar
    assert lidar is not None
    if lidar.projected is not None:
        found = [projected_map_path(lidar.projected, cam, frame) for cam in CAMS]
        if any(p is None for p in found):
            return True
        for path in found:
            if path.suffix == ".png":
                check_depth_map(path, size, "projected map")
    if lidar.flags is not None:
        for cam in CAMS:
            flag = lidar.flags.path(cam, frame)
            header = png_header(flag) if flag.is_file() else None
            if header is None or header[2:] != (8, 0) or header[:2] != tuple(size):
                raise KittiFormatError(flag, f"occlusion flags of camera {cam}, frame {frame}: expected a complete 8-bit grey PNG of "
                                             f"{size[0]}x{size[1]}" + ("" if flag.is_file() else " (missing: audit this drive first)"))
    return False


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
    """The drive's LiDAR inputs: the opened drive, or the projected maps (their ``meta.json``
    checked against the request), and the audit's flags."""
    if not cfg.uses_lidar:
        return DriveContext(calib)
    name, spec, upstream = root.name, cfg.projection, {}
    inputs = projected = flags = None
    if cfg.projected is not None:
        kind = VELODYNE_FILTERED if cfg.source == "filtered" else VELODYNE_RAW
        projected = locate(cfg.projected, name, kind, "projected maps")
        upstream[kind] = read_meta(projected)
        spec = agree_with_upstream(spec, CAMS, upstream[kind], projected.meta)
    else:
        inputs, deskew = open_drive(root, CAMS, spec.deskew)
        spec = replace(spec, deskew=bool(deskew))
    if cfg.flags:
        flags = locate(cfg.flags, name, OCCLUSION_FLAGS, "occlusion flags")
        upstream[OCCLUSION_FLAGS] = read_meta(flags)
        spec = agree_with_upstream(spec, CAMS, upstream[OCCLUSION_FLAGS], flags.meta)
    return DriveContext(calib, LidarInputs(spec, inputs, projected, flags, cfg.source == "audited"), upstream or None)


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
        paths = DrivePaths.in_raw(cfg.raw, ref.date, ref.drive)
        root = paths.root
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
        if cfg.source in ("annotated", "audited"):
            assert cfg.annotated is not None
            annotated = annotated_maps(cfg.annotated, ref.drive, ref.frame, CAMS, ref.subset)
            if annotated is None:
                missing.append(ref.key)
                continue
            for path in annotated:
                check_depth_map(path, size)
        if cfg.uses_lidar:
            if cfg.projected is None and not paths.scan(ref.frame).is_file():
                missing.append(ref.key)
                continue
            if ref.drive not in drives:
                drives[ref.drive] = _open_drive(cfg, root, calibs[ref.date])
            if _lidar_frame_missing(drives[ref.drive], ref.frame, size):
                missing.append(ref.key)
                continue
        elif ref.drive not in drives:
            drives[ref.drive] = DriveContext(calibs[ref.date])
        samples.append(PlannedSample(ref, images, annotated))
    if not samples:
        raise ValueError(f"no frame to cache: none of the {len(refs)} selected frames has {cfg.source} targets"
                         + (f" (e.g. {missing[0]})" if missing else ""))
    return BuildPlan(tuple(samples), drives, tuple(missing), selection, plan_key(cfg, samples, drives))


def plan_key(cfg: CacheConfig, samples: list[PlannedSample], drives: dict[str, DriveContext]) -> str:
    """SHA-256 of the schema version, the content settings and every sample's input files."""
    content = {
        "schema": SCHEMA_VERSION, "content": cfg.content(),
        "deskew": {d: c.lidar.spec.deskew for d, c in drives.items() if c.lidar is not None},
        "samples": [[s.ref.key, *map(str, s.images), *(map(str, s.annotated) if s.annotated else ())] for s in samples],
    }
    return hashlib.sha256(json.dumps(content, sort_keys=True).encode()).hexdigest()
