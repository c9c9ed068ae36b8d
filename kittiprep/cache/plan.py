"""The build plan: every sample's input files, checked before the cache file is touched.

Headers, trailers and sizes are checked without decoding, so bad input stops the build before
any output exists. Frames whose inputs are absent are not errors: they are left out and
listed with the reason (``BuildPlan.missing``).
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field, replace
from pathlib import Path

from kitbase.errors import KittiFormatError, require_roots
from kittiprep.cache.config import CacheConfig
from kittiprep.cache.schema import SCHEMA_VERSION
from kittiprep.cache.source import TargetSource
from kittiprep.calibration import Calibration, load_calibration
from kittiprep.io.frame_selection import ANNOTATED_MISSING, SCAN_MISSING, find_frames, projected_missing, selected_refs
from kittiprep.io.images import colour_image_header, is_complete_depth_png, png_header, read_depth_png
from kittiprep.io.layout import COLOR_CAMS, OCCLUSION_FLAGS, DepthMaps, DrivePaths, annotated_maps
from kittiprep.io.splits import FrameRef
from kittiprep.io.stage_files import locate, projected_map_path, read_meta
from kittiprep.lidar_maps import ProjectionSpec, agree_with_upstream
from kittiprep.raw_drive import DriveInputs, open_drive


@dataclass(frozen=True)
class LidarInputs:
    """Where one drive's LiDAR targets come from: the opened drive (``inputs``) or ``projected`` maps,
    and the audit's ``flags``; ``spec`` with deskew resolved for the drive."""

    source: TargetSource
    spec: ProjectionSpec
    inputs: DriveInputs | None = None
    projected: DepthMaps | None = None
    flags: DepthMaps | None = None


@dataclass(frozen=True)
class DriveContext:
    """What the workers need of one drive; ``upstream``: the ``meta.json`` of the maps and flags read, by kind."""

    calib: Calibration
    lidar: LidarInputs | None = None
    upstream: dict | None = None


@dataclass(frozen=True)
class PlannedSample:
    """One stereo frame to cache: its images and annotated maps (cams 2, 3)."""

    ref: FrameRef
    images: tuple[Path, Path]
    annotated: tuple[Path, Path] | None = None


@dataclass(frozen=True)
class BuildPlan:
    """Samples in cache order, drive name -> context, and ``missing``: frame key -> why it is left out.
    ``key``: digest of everything that decides the datasets' bytes (a resumed build must match it)."""

    samples: tuple[PlannedSample, ...]
    drives: dict[str, DriveContext]
    missing: dict[str, str]
    selection: dict
    key: str
    image_ext: dict[str, str] = field(default_factory=dict)


def check_image(path: Path, size: tuple[int, int], what: str) -> None:
    """KittiFormatError unless ``path`` is a complete 8-bit colour PNG or JPEG of ``size`` (w, h)."""
    if not path.is_file():
        raise KittiFormatError(path, f"{what} is missing")
    kind = "PNG" if path.suffix == ".png" else "JPEG"
    header = colour_image_header(path)
    if header is None:
        raise KittiFormatError(path, f"{what} is unreadable: not a complete {kind} file")
    width, height, colour = header
    if not colour:
        if kind == "PNG":
            _, _, depth, colour_type = png_header(path)
            raise KittiFormatError(
                path, f"{what}: expected an 8-bit colour PNG, got bit depth {depth}, colour type {colour_type}"
            )
        raise KittiFormatError(path, f"{what}: expected an 8-bit colour JPEG (3 components)")
    if (width, height) != tuple(size):
        raise KittiFormatError(path, f"{what}: expected size {size[0]}x{size[1]} (calibration), got {width}x{height}")


def check_depth_map(path: Path, size: tuple[int, int], what: str = "annotated map") -> None:
    """KittiFormatError unless ``path`` is a complete uint16 map of ``size`` (w, h)."""
    if not is_complete_depth_png(path, size):
        read_depth_png(path, size)  # raises with the precise reason where it can decode the file
        raise KittiFormatError(path, f"{what} is not a complete 16-bit PNG")


def _lidar_frame_missing(ctx: DriveContext, frame: int, size: tuple[int, int]) -> str:
    """What LiDAR input the frame lacks, or "" (checking the projected maps and flags that exist)."""
    lidar = ctx.lidar
    assert lidar is not None
    if lidar.inputs is not None and frame not in lidar.inputs.frame_set:
        return lidar.inputs.missing_reasons.get(frame, SCAN_MISSING)
    if lidar.projected is not None:
        found = [projected_map_path(lidar.projected, cam, frame) for cam in COLOR_CAMS]
        if any(p is None for p in found):
            return ", ".join(projected_missing(cam) for cam, p in zip(COLOR_CAMS, found) if p is None)
        for path in found:
            if path.suffix == ".png":
                check_depth_map(path, size, "projected map")
    if lidar.flags is not None:
        for cam in COLOR_CAMS:
            flag = lidar.flags.path(cam, frame)
            header = png_header(flag) if flag.is_file() else None
            if header is None or header[2:] != (8, 0) or header[:2] != tuple(size):
                raise KittiFormatError(
                    flag,
                    f"occlusion flags of camera {cam}, frame {frame}: expected a complete 8-bit grey PNG of "
                    f"{size[0]}x{size[1]}" + ("" if flag.is_file() else " (missing: audit this drive first)"),
                )
    return ""


def _open_drive(cfg: CacheConfig, root: Path, calib: Calibration, image_ext: str) -> DriveContext:
    """A LiDAR source's drive: its opened scans, or projected maps, and flags (upstream meta.json checked)."""
    name, spec, upstream = root.name, cfg.projection, {}
    inputs = projected = flags = None
    if cfg.source.projected:
        kind = cfg.source.projected_kind
        projected = locate(cfg.projected, name, kind, "projected maps")
        upstream[kind] = read_meta(projected)
        spec = agree_with_upstream(spec, COLOR_CAMS, upstream[kind], projected.meta)
    else:
        inputs, deskew = open_drive(root, COLOR_CAMS, spec.deskew, image_ext=image_ext)
        spec = replace(spec, deskew=bool(deskew))
    if cfg.flags:
        flags = locate(cfg.flags, name, OCCLUSION_FLAGS, "occlusion flags")
        upstream[OCCLUSION_FLAGS] = read_meta(flags)
        spec = agree_with_upstream(spec, COLOR_CAMS, upstream[OCCLUSION_FLAGS], flags.meta)
    return DriveContext(calib, LidarInputs(cfg.source, spec, inputs, projected, flags), upstream or None)


def make_plan(cfg: CacheConfig) -> BuildPlan:
    """Select the frames, check their inputs and resolve every path (ValueError: no frame usable)."""
    require_roots((cfg.annotated, "annotated maps' root"))
    refs, selection = selected_refs(cfg.raw, cfg.split, cfg.drives, cfg.image_ext)
    found, lacking = find_frames(cfg.raw, refs, COLOR_CAMS, cfg.image_ext)  # the rule evaluation uses too
    missing = {ref.key: reason for ref, reason in lacking}
    calibs: dict[str, Calibration] = {}
    drives: dict[str, DriveContext] = {}
    layouts: dict[str, DrivePaths] = {}
    samples = []
    for frame in found:
        ref, paths, images = frame.ref, frame.paths, frame.images
        root = layouts.setdefault(ref.drive, paths).root
        if ref.date not in calibs:
            calibs[ref.date] = load_calibration(root.parent)
        size = calibs[ref.date].image_size
        for cam, image in zip(COLOR_CAMS, images):
            check_image(image, size, f"image of camera {cam}")
        annotated = None
        if cfg.source.needs_annotated:
            assert cfg.annotated is not None
            annotated = annotated_maps(cfg.annotated, ref.drive, ref.frame, COLOR_CAMS, ref.subset)
            if annotated is None:
                missing[ref.key] = ANNOTATED_MISSING
                continue
            for path in annotated:
                check_depth_map(path, size)
        if cfg.source.uses_lidar:
            if not cfg.source.projected and not paths.scan(ref.frame).is_file():
                missing[ref.key] = SCAN_MISSING
                continue
            if ref.drive not in drives:
                drives[ref.drive] = _open_drive(cfg, root, calibs[ref.date], paths.image_ext)
            reason = _lidar_frame_missing(drives[ref.drive], ref.frame, size)
            if reason:
                missing[ref.key] = reason
                continue
        elif ref.drive not in drives:
            drives[ref.drive] = DriveContext(calibs[ref.date])
        samples.append(PlannedSample(ref, images, annotated))
    missing = {ref.key: missing[ref.key] for ref in refs if ref.key in missing}  # in selection order
    if not samples:
        first = next(iter(missing.items()), None)
        raise ValueError(
            f"no frame to cache: none of the {len(refs)} selected frames has {cfg.source} targets and images"
            + (f" (e.g. {first[0]}: {first[1]})" if first else "")
        )
    image_ext = {d: layouts[d].image_ext for d in sorted(drives)}
    return BuildPlan(tuple(samples), drives, missing, selection, plan_key(cfg, samples, drives), image_ext)


def plan_key(cfg: CacheConfig, samples: list[PlannedSample], drives: dict[str, DriveContext]) -> str:
    """SHA-256 of the schema version, the content settings and every sample's input files."""
    content = {
        "schema": SCHEMA_VERSION,
        "content": cfg.content(),
        "deskew": {d: c.lidar.spec.deskew for d, c in drives.items() if c.lidar is not None},
        "samples": [[s.ref.key, *map(str, s.images), *(map(str, s.annotated) if s.annotated else ())] for s in samples],
    }
    return hashlib.sha256(json.dumps(content, sort_keys=True).encode()).hexdigest()
