"""The build plan: every sample's input files, checked before the cache file is touched.

Headers, trailers and sizes are checked without decoding, so bad input stops the build before
any output exists. Frames whose inputs are absent are not errors: they are left out and
listed with the reason (``BuildPlan.missing``).

A sample (:func:`make_sample`) is the payload (field name -> numpy value) a build worker returns. Its depth
targets are read at the original resolution: the annotated maps, or LiDAR maps (projected here or read)
for ``raw``, ``filtered`` (the occlusion filter's points removed) and ``audited`` (the audit's ``farther``
pixels removed, from its flags or classed here).
"""

from __future__ import annotations

import hashlib
import json
import tempfile
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from kitbase.errors import KittiFormatError, require_roots
from kitbase.resize import resize_image, resize_sparse, scale_intrinsics, sparse_inverse_depth
from kittiprep import agreement
from kittiprep.cache.config import CacheConfig
from kittiprep.cache.schema import CHECKSUM, SCHEMA_VERSION, VIEWS, sample_checksum, sparse_names
from kittiprep.cache.source import TargetSource
from kittiprep.calibration import Calibration, load_calibration
from kittiprep.io.frame_selection import ANNOTATED_MISSING, SCAN_MISSING, find_frames, projected_missing, selected_refs
from kittiprep.io.images import colour_image_header, is_complete_depth_png, png_header, read_depth_png, read_rgb
from kittiprep.io.layout import COLOR_CAMS, OCCLUSION_FLAGS, DepthMaps, DrivePaths, annotated_maps
from kittiprep.io.splits import FrameRef, split_line
from kittiprep.io.stage_files import locate, projected_map_path, read_flags, read_meta, read_projected
from kittiprep.lidar_maps import ProjectionSpec, agree_with_upstream, frame_maps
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


def lidar_targets(
    lidar: LidarInputs, frame: int, size: tuple[int, int], annotated: tuple[Path, Path] | None = None
) -> tuple[dict[int, np.ndarray], dict]:
    """``({cam: (H0, W0) float32 depth}, details)`` of one frame; ``annotated``: the maps the audited
    source without flags classes against. ``details`` go into the sample's provenance."""
    if lidar.projected is not None:
        maps = {cam: read_projected(lidar.projected, cam, frame, size) for cam in COLOR_CAMS}
        details: dict = {"maps": [str(projected_map_path(lidar.projected, cam, frame)) for cam in COLOR_CAMS]}
    else:
        assert lidar.inputs is not None
        maps, details = frame_maps(lidar.inputs, frame, lidar.spec, COLOR_CAMS)
    if not lidar.source.audited:
        return maps, details
    removed = []
    for i, cam in enumerate(COLOR_CAMS):
        if lidar.flags is not None:
            classes = read_flags(lidar.flags, cam, frame, size)
            if np.any((classes != agreement.EMPTY) & ~(maps[cam] > 0)):
                raise KittiFormatError(
                    lidar.flags.path(cam, frame),
                    "the flags class pixels without a LiDAR point: they were made from other maps",
                )
        else:
            if annotated is None:
                raise ValueError("lidar_targets: the audited source without flags needs the annotated maps")
            classes = agreement.compare_maps(maps[cam], read_depth_png(annotated[i], size))[1]
        farther = classes == agreement.FARTHER
        maps[cam] = np.where(farther, np.float32(0.0), maps[cam])
        removed.append(int(np.count_nonzero(farther)))
    details["audit_removed"] = removed
    return maps, details


def _relative(path: Path, root: Path | None) -> str:
    try:
        return path.relative_to(root).as_posix() if root is not None else path.as_posix()
    except ValueError:
        return path.as_posix()


def make_sample(item: PlannedSample, drive: DriveContext, cfg: CacheConfig) -> dict:
    """One sample's payload at ``cfg``'s size: every field, both views' sparse targets, the checksum
    (provenance paths relative to the raw and annotated roots)."""
    calib = drive.calib
    w0, h0 = calib.image_size
    height, width, raw_root, annotated_root = cfg.height, cfg.width, cfg.raw, cfg.annotated
    payload: dict = {}
    for view, path in zip(VIEWS, item.images):
        rgb = read_rgb(path)
        if rgb.shape[:2] != (h0, w0):
            raise KittiFormatError(path, f"image is {rgb.shape[1]}x{rgb.shape[0]}, the calibration says {w0}x{h0}")
        payload[view] = resize_image(rgb, height, width)
    provenance: dict = {"images": [_relative(p, raw_root) for p in item.images]}
    if drive.lidar is None:
        assert item.annotated is not None
        depth = {cam: read_depth_png(path, calib.image_size) for cam, path in zip(COLOR_CAMS, item.annotated)}
        provenance["source"] = "annotated"
        provenance["targets"] = [_relative(p, annotated_root) for p in item.annotated]
    else:
        lidar = drive.lidar
        depth, details = lidar_targets(lidar, item.ref.frame, calib.image_size, item.annotated)
        provenance["source"] = lidar.source.name
        if lidar.projected is None:
            assert lidar.inputs is not None
            provenance["targets"] = [_relative(lidar.inputs.paths.scan(item.ref.frame), raw_root)]
        else:
            provenance["targets"] = [_relative(Path(p), lidar.projected.folder.parents[2]) for p in details.pop("maps")]
        if lidar.flags is not None:
            provenance["flags"] = [
                _relative(lidar.flags.path(cam, item.ref.frame), lidar.flags.folder.parents[2]) for cam in COLOR_CAMS
            ]
        provenance.update(details)
    counts = []
    for view, cam in zip(VIEWS, COLOR_CAMS):
        index_name, rho_name, _ = sparse_names(view)
        small = resize_sparse(depth[cam], height, width, cfg.target_resize)
        payload[index_name], payload[rho_name] = sparse_inverse_depth(small)
        payload[f"K_{view}"] = scale_intrinsics(calib.K(cam), calib.image_size, (width, height))
        counts.append([int(np.count_nonzero(depth[cam])), int(payload[index_name].size)])
    provenance["valid_pixels"] = {"original": [c[0] for c in counts], "cache": [c[1] for c in counts]}
    payload["bf"] = np.float64(calib.baseline * payload["K_left"][0, 0])
    payload["original_size"] = np.array([h0, w0], np.int32)
    payload["frame_id/date"] = item.ref.date
    payload["frame_id/drive"] = item.ref.drive
    payload["frame_id/frame"] = np.int32(item.ref.frame)
    payload["provenance"] = json.dumps(provenance, sort_keys=True, separators=(",", ":"))
    payload[CHECKSUM] = sample_checksum(payload, height, width)
    return payload


class WorkerFormatError(KittiFormatError):
    """A :class:`KittiFormatError` that survives pickling (from a worker to the parent)."""

    def __reduce__(self):
        return type(self), (str(self.path), self.reason)


def make_samples(items: list[PlannedSample], drives: dict[str, DriveContext], cfg: CacheConfig) -> list[dict]:
    """:func:`make_sample` over a chunk of consecutive samples (one worker task)."""
    try:
        return [make_sample(item, drives[item.ref.drive], cfg) for item in items]
    except KittiFormatError as exc:
        raise WorkerFormatError(exc.path, exc.reason) from None


DENSITY_FRAMES = 3  # frames measured: a frame's density varies by a few percent along a drive


def measured_density(cfg: CacheConfig, frames: list[FrameRef], count: int = DENSITY_FRAMES) -> tuple[float, int]:
    """``(density, frames measured)``: the mean share of target pixels per view of ``count`` of
    ``frames`` (evenly spaced), made as ``cfg`` would make them; (0.0, 0) without frames. Measured, not
    computed: under ``zbuffer`` density rises as the resolution falls, by how much depends on how the
    points cluster. For ``kittiprep inspect``'s disk estimate."""
    if not frames or count < 1:
        return 0.0, 0
    step = max(1, len(frames) // count)
    chosen = frames[step // 2 :: step][:count]
    with tempfile.TemporaryDirectory() as tmp:
        split = Path(tmp) / "frames.txt"
        split.write_text("".join(split_line(f) + "\n" for f in chosen))
        plan = make_plan(replace(cfg, split=split, drives=()))
        payloads = make_samples(list(plan.samples), plan.drives, cfg)
    targets = sum(p[sparse_names(v)[0]].size for p in payloads for v in VIEWS)
    return targets / (len(payloads) * len(VIEWS) * cfg.height * cfg.width), len(payloads)
