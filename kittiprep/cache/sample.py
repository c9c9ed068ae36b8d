"""One cache sample from its input files: the payload (field name -> numpy value) a build worker returns.

Depth targets are read at the original resolution: the annotated maps, or LiDAR maps (projected here
or read) for ``raw``, ``filtered`` (the occlusion filter's points removed) and ``audited`` (the
audit's ``farther`` pixels removed, from its flags or classed here).
"""

from __future__ import annotations

import json
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np

from kitbase.errors import KittiFormatError
from kitbase.resize import resize_image, resize_sparse, scale_intrinsics, sparse_inverse_depth
from kittiprep import agreement
from kittiprep.cache.config import CacheConfig
from kittiprep.cache.plan import DriveContext, LidarInputs, PlannedSample, make_plan
from kittiprep.cache.schema import CHECKSUM, VIEWS, sample_checksum, sparse_names
from kittiprep.io.images import read_depth_png, read_rgb
from kittiprep.io.layout import COLOR_CAMS
from kittiprep.io.splits import FrameRef, split_line
from kittiprep.io.stage_files import projected_map_path, read_flags, read_projected
from kittiprep.lidar_maps import frame_maps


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
