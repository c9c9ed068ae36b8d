"""Scan -> depth maps: the one projection of a drive's frame into the cameras.

``project``, ``audit-occlusions`` and ``cache`` all make their LiDAR maps here, each with a
:class:`ProjectionSpec` in its configuration; a stage reading another stage's maps checks the
folder's ``meta.json`` against its own spec (:func:`agree_with_upstream`).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from kitbase.errors import check_choice
from kitbase.options import option
from kittiprep.calibration import Calibration
from kittiprep.geometry import occlusion, sweep
from kittiprep.geometry.projection import MIN_DEPTH, project_scan
from kittiprep.geometry.sweep import DEFAULT_VELOCITY_MODEL, VELOCITY_MODELS, SweepMotion, sweep_motion
from kittiprep.raw_drive import DriveInputs

__all__ = ["DEFAULT_OCCLUSION_METHOD", "MIN_DEPTH", "OCCLUSION_METHODS", "ProjectionSpec", "SweepMotion"]
__all__ += ["VELOCITY_MODELS", "agree_with_upstream", "frame_maps", "project_frame", "sweep_motion"]

OCCLUSION_METHODS = ("scan", "window")
DEFAULT_OCCLUSION_METHOD = "scan"  # `project --filter-occlusions`, `cache --source filtered`


@dataclass(frozen=True)
class ProjectionSpec:
    """How a scan becomes depth maps. ``deskew`` None: where OXTS data exists (:meth:`resolved`).
    ``occlusion_method``: drop the points an annotation-free filter flags: ``scan`` (camera rays
    against the scan's own surface, :func:`~kittiprep.geometry.occlusion.flag_occluded_scan`),
    ``window`` (map only, :func:`~kittiprep.geometry.occlusion.filter_occluded`, with the
    ``occlusion_*`` parameters), or None (raw maps)."""

    deskew: bool | None = option(
        None,
        switch=True,
        group="deskew",
        help="motion-compensate the scans (default where OXTS exists; with --projected: as the maps' meta.json says)",
    )
    velocity_model: str = option(
        DEFAULT_VELOCITY_MODEL,
        choices=VELOCITY_MODELS,
        help="forward: OXTS vf + yaw rate (default, best on the official maps); full: also vl, vu",
    )
    occlusion_method: str | None = None
    occlusion_kernel: int = occlusion.DEFAULT_KERNEL
    occlusion_threshold: float = occlusion.DEFAULT_THRESHOLD
    occlusion_relative: float = occlusion.DEFAULT_RELATIVE

    def __post_init__(self) -> None:
        check_choice("velocity_model", self.velocity_model, VELOCITY_MODELS)
        if self.occlusion_method is not None and self.occlusion_method not in OCCLUSION_METHODS:
            expected = f"one of {OCCLUSION_METHODS} or None"
            raise ValueError(f"occlusion_method: expected {expected}, got {self.occlusion_method!r}")
        if self.occlusion_kernel < 1 or self.occlusion_kernel % 2 == 0:
            raise ValueError(f"occlusion_kernel: expected an odd size >= 1, got {self.occlusion_kernel}")
        if self.occlusion_threshold < 0 or self.occlusion_relative < 0:
            raise ValueError("occlusion_threshold and occlusion_relative must be >= 0")

    def resolved(self, has_oxts: bool) -> ProjectionSpec:
        """This spec with ``deskew`` decided for a drive (None -> whether it has OXTS data)."""
        return self if self.deskew is not None else replace(self, deskew=has_oxts)

    def occlusion_filter(self) -> dict | None:
        """The occlusion filter and its parameters (JSON-ready), None without one."""
        if self.occlusion_method is None:
            return None
        if self.occlusion_method == "scan":
            return occlusion.scan_filter_meta()
        window = {"kernel": self.occlusion_kernel, "threshold": self.occlusion_threshold}
        return {"method": "window", **window, "relative": self.occlusion_relative}

    def meta(self) -> dict:
        """What decides the maps (JSON-ready), as ``meta.json`` and the cache's attributes record it."""
        motion = {"deskew": self.deskew, "velocity_model": self.velocity_model}
        return motion | {"min_depth": MIN_DEPTH, "occlusion_filter": self.occlusion_filter()}


def project_frame(
    points: np.ndarray, calib: Calibration, cams: Iterable[int] = (2, 3), motion: SweepMotion | None = None
) -> dict[int, np.ndarray]:
    """``{cam: (H, W) float32 depth in metres}`` (0: no point) of an (N, 4) Velodyne scan in rectified
    cameras ``cams``; ``motion``: compensate the sweep's ego-motion first (None: plain projection)."""
    if motion is not None:
        cams = tuple(cams)
        near = sweep.near_view(points, calib, cams, sweep.max_shift(points, motion))
        points = motion.deskew(np.take(points, near, axis=0))
    return project_scan(points, calib, cams)


def frame_maps(
    inputs: DriveInputs, frame: int, spec: ProjectionSpec, cams: tuple[int, ...]
) -> tuple[dict[int, np.ndarray], dict]:
    """``({cam: (H, W) float32 depth}, details)`` of one frame, made as ``spec`` (``deskew`` resolved,
    else ValueError) says; ``details``: the scan size, whether deskewed and, with an occlusion
    filter, the pixels it emptied per camera. KittiFormatError: a bad scan, OXTS packet or timestamp."""
    if spec.deskew is None:
        raise ValueError("frame_maps: resolve the spec's deskew for the drive first (ProjectionSpec.resolved)")
    scan = inputs.scan(frame)
    motion = inputs.motion(frame, spec.velocity_model) if spec.deskew else None
    details: dict = {"points": int(len(scan)), "deskew": bool(spec.deskew)}
    if spec.occlusion_method == "scan":
        flagged = occlusion.flag_occluded_scan(scan, inputs.calib, cams, motion)
        details["occlusion_flagged"] = [int(np.count_nonzero(flagged[cam][1])) for cam in cams]
        return {cam: np.where(flags, np.float32(0.0), depth) for cam, (depth, flags) in flagged.items()}, details
    maps = project_frame(scan, inputs.calib, cams, motion)
    if spec.occlusion_method == "window":
        window = (spec.occlusion_kernel, spec.occlusion_threshold, spec.occlusion_relative)
        kept = {cam: occlusion.filter_occluded(maps[cam], *window) for cam in cams}
        details["occlusion_flagged"] = [int(np.count_nonzero(maps[c]) - np.count_nonzero(kept[c])) for c in cams]
        maps |= kept
    return maps, details


def agree_with_upstream(spec: ProjectionSpec, cams: Iterable[int], meta: dict, where: str | Path) -> ProjectionSpec:
    """``spec`` (and the ``cams`` a stage needs) checked against the upstream maps' ``meta.json``
    (``where``; empty ``meta``: KITTI's own maps, nothing to check), with upstream's ``deskew``
    where ``spec`` left it None. ValueError: one line naming both settings where they disagree."""
    if not meta:
        return spec
    up_deskew = meta.get("deskew")

    def refuse(what: str, ours, theirs) -> ValueError:
        return ValueError(f"{what}: this run asks for {ours!r} but {where} says the maps were made with {theirs!r}")

    if spec.deskew is not None and up_deskew is not None and bool(spec.deskew) != bool(up_deskew):
        flag = "--deskew" if up_deskew else "--no-deskew"
        raise ValueError(f"{refuse('deskew', spec.deskew, up_deskew)}; pass {flag} to read them")
    deskewed = spec.deskew if spec.deskew is not None else up_deskew
    if deskewed and meta.get("velocity_model") not in (None, spec.velocity_model):
        raise refuse("velocity model", spec.velocity_model, meta.get("velocity_model"))
    missing = [c for c in cams if "cams" in meta and c not in meta["cams"]]
    if missing:
        raise refuse("cameras", list(cams), meta["cams"])
    if "occlusion_filter" in meta and meta["occlusion_filter"] != spec.occlusion_filter():
        raise refuse("occlusion filter", spec.occlusion_filter(), meta["occlusion_filter"])
    return spec if spec.deskew is not None or up_deskew is None else replace(spec, deskew=bool(up_deskew))
