"""Labels that occlusion filters are scored against.

Synthetic world: the true visibility of every LiDAR point from each camera (``truth/<drive>/lidar/*.npz``),
carried to the pixel its point wins in the map. Real data: the artifacts the annotated map reveals
(class ``farther``), over the pixels that have an annotation.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from kitbase.errors import check_choice
from kittiprep.agreement import AGREES, FARTHER, NEARER, THRESHOLD, classify
from kittiprep.calibration import Calibration
from kittiprep.geometry.projection import depth_map_from_projection, project_to_camera
from kittiprep.geometry.sweep import SweepMotion
from kittiprep.io.layout import COLOR_CAMS, OCCLUDED, TruthDrive


def synthetic_pixel_truth(
    scan: np.ndarray, visibility: np.ndarray, calib: Calibration, cam: int, motion: SweepMotion | None
) -> tuple[np.ndarray, np.ndarray]:
    """``(depth, occluded)``: the (H, W) float32 raw map of one camera from an (N, 4) scan (deskewed by
    ``motion`` unless None) and (H, W) bool, whether each filled pixel's point is occluded by the (N,)
    ``visibility`` truth codes."""
    if len(scan) != len(visibility):
        raise ValueError(f"scan and visibility: expected the same length, got {len(scan)} and {len(visibility)}")
    if motion is not None:
        scan = motion.deskew(scan)
    uv, z, keep = project_to_camera(scan, calib.P_velo_to_image(cam))
    depth, winner = depth_map_from_projection(uv, z, *calib.image_size)
    occluded = np.zeros(depth.shape, dtype=bool)
    filled = winner >= 0
    occluded[filled] = visibility[keep[winner[filled]]] == OCCLUDED
    return depth, occluded


def annotated_pixel_truth(raw: np.ndarray, annotated: np.ndarray, threshold: float = THRESHOLD):
    """``(artifact, scored)``: (H, W) bool artifacts by the annotated map, and where it can tell."""
    classes = classify(raw, annotated, threshold)
    return classes == FARTHER, np.isin(classes, (AGREES, FARTHER, NEARER))


def precision_recall(flags: np.ndarray, truth: np.ndarray, scored: np.ndarray) -> tuple[float, float, int]:
    """Precision and recall of ``flags`` against ``truth`` over the ``scored`` pixels, and the positives."""
    f, t = flags & scored, truth & scored
    tp = int(np.count_nonzero(f & t))
    n_flag, n_true = int(np.count_nonzero(f)), int(np.count_nonzero(t))
    return (tp / n_flag if n_flag else float("nan")), (tp / n_true if n_true else float("nan")), n_true


def load_visibility(truth_dir: Path, frame: int, cam: int) -> np.ndarray:
    """(N,) visibility codes of one scan for a colour camera (ValueError for another camera)."""
    check_choice("cam", cam, COLOR_CAMS)
    with np.load(TruthDrive(Path(truth_dir)).lidar(frame)) as data:
        return data["visibility"][:, COLOR_CAMS.index(cam)]
