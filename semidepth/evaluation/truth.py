"""Which ground truth an evaluation scores against, and reading it for one image.

- ``annotated`` (the default): KITTI's annotated depth maps (Uhrig et al. 2017), 652 of
  the Eigen split's 697 frames: the SemiDepth paper's Table 1 and monodepth2's
  ``eigen_benchmark`` score against them, each with its own mask
  (:mod:`semidepth.evaluation.protocols`).
- ``lidar``: the raw scan projected into the image's camera without motion compensation,
  as depth the point's forward distance in the Velodyne frame (monodepth2's ``eigen``, the
  protocol of most published Eigen-split tables), at the nearest pixel centre with the
  nearest point per pixel, or as monodepth2's export places it
  (:func:`kittiprep.geometry.lidar_truth.lidar_truth_map`). Every frame with a scan has it.
- a monodepth2 ``gt_depths.npz`` (``--gt-depths``): its maps, one per split line, in the
  file's order (:func:`semidepth.evaluation.field_files.read_gt_depths`).

The depth range, crop and resolution are the protocol's (:class:`EvalSettings`); this
module only says where the truth of an image comes from.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from kittiprep.calibration import Calibration, load_calibration
from kittiprep.geometry.lidar_truth import LIDAR_DEPTHS, LIDAR_PIXELS, lidar_truth_map
from kittiprep.io.images import read_depth_png
from kittiprep.io.velodyne import read_scan

GROUND_TRUTHS = ("annotated", "lidar")
FROM_FILE = "gt_depths"


@dataclass(frozen=True)
class TruthSpec:
    """The ground truth of an evaluation.

    Attributes:
        kind: ``annotated``, ``lidar``, or ``gt_depths`` (a monodepth2 file, ``file``).
        lidar_depth: with ``lidar``: ``velodyne_x`` (monodepth2's) or ``camera_z``.
        lidar_pixels: with ``lidar``: ``centres`` or ``monodepth2`` (its exported file's rule).
        file: with ``gt_depths``: the ``.npz``.
        exported_for: with ``gt_depths``: the protocol whose truth the file holds, as the file
            records it (``semidepth export-gt``) or else as its user says
            (:mod:`semidepth.evaluation.protocols`; None: not said).
    """

    kind: str = "annotated"
    lidar_depth: str = "velodyne_x"
    lidar_pixels: str = "centres"
    file: Path | None = None
    exported_for: str | None = None

    def __post_init__(self) -> None:
        if self.kind not in (*GROUND_TRUTHS, FROM_FILE):
            raise ValueError(f"ground truth: expected one of {GROUND_TRUTHS} or a gt_depths file, got {self.kind!r}")
        if self.lidar_depth not in LIDAR_DEPTHS:
            raise ValueError(f"lidar depth: expected one of {LIDAR_DEPTHS}, got {self.lidar_depth!r}")
        if self.lidar_pixels not in LIDAR_PIXELS:
            raise ValueError(f"lidar pixels: expected one of {LIDAR_PIXELS}, got {self.lidar_pixels!r}")
        if (self.kind == FROM_FILE) != (self.file is not None):
            raise ValueError("ground truth: a gt_depths file goes with kind 'gt_depths', and only with it")
        if self.exported_for is not None and self.kind != FROM_FILE:
            raise ValueError("ground truth: the protocol a file was exported for goes with a gt_depths file only")

    def describe(self) -> dict:
        """What the metrics JSON records of the truth."""
        if self.kind == "annotated":
            return {"ground_truth": "annotated", "what": "KITTI's annotated depth maps (Uhrig et al. 2017)"}
        if self.kind == "lidar":
            depth = (
                "Velodyne forward distance (monodepth2's)"
                if self.lidar_depth == "velodyne_x"
                else "camera z, as kittiprep project writes"
            )
            pixels = (
                "nearest pixel centre, nearest point per pixel"
                if self.lidar_pixels == "centres"
                else "monodepth2's export_gt_depth.py pixels (one up-left) and merge"
            )
            return {
                "ground_truth": "lidar",
                "depth": self.lidar_depth,
                "pixels": self.lidar_pixels,
                "what": f"raw scan, no motion compensation, {depth}, {pixels}",
            }
        return {
            "ground_truth": "gt_depths",
            "file": str(self.file),
            "exported_for": self.exported_for,
            "what": "monodepth2's exported maps, one per split line",
        }

    def line(self) -> str:
        """The truth in a few words, for the printed protocol line."""
        if self.kind == "annotated":
            return "annotated maps"
        if self.kind == "lidar":
            depth = "Velodyne x" if self.lidar_depth == "velodyne_x" else "camera z"
            return f"raw LiDAR ({depth}, {'pixel centres' if self.lidar_pixels == 'centres' else 'monodepth2 export pixels'})"
        return f"monodepth2 gt_depths ({self.file})"


@lru_cache(maxsize=16)
def _calibration(date_dir: str) -> Calibration:
    return load_calibration(date_dir)


def lidar_truth(scan: Path, date_dir: Path, cam: int, depth: str, pixels: str = "centres") -> np.ndarray:
    """The ``lidar`` truth of one image: its frame's scan in camera ``cam`` (:data:`GROUND_TRUTHS`)."""
    return lidar_truth_map(read_scan(scan), _calibration(str(date_dir)), cam, depth, pixels)


def annotated_truth(path: Path) -> np.ndarray:
    """The ``annotated`` truth of one image: its map, in metres (0 = none)."""
    return read_depth_png(path)
