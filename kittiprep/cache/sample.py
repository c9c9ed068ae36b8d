"""One cache sample from its input files: the payload (field name -> numpy value) a build worker returns."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from kitbase.errors import KittiFormatError
from kitbase.resize import resize_image, resize_sparse, scale_intrinsics, sparse_inverse_depth
from kittiprep.cache.config import CacheConfig
from kittiprep.cache.plan import DriveContext, PlannedSample
from kittiprep.cache.schema import CHECKSUM, VIEWS, sample_checksum, sparse_names
from kittiprep.cache.targets import annotated_targets, lidar_targets
from kittiprep.io.images import read_rgb
from kittiprep.io.layout import COLOR_CAMS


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
        depth = annotated_targets(item.annotated, calib.image_size)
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
