"""Velodyne ``.bin`` scans: float32 rows ``(x, y, z, reflectance)`` in metres, Velodyne frame."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from kitbase.atomic import write_bytes_atomic
from kitbase.errors import KittiFormatError

ROW_BYTES = 16


def read_scan(path: str | Path, allow_empty: bool = False) -> np.ndarray:
    """(N, 4) float32 ``x, y, z, reflectance`` (KittiFormatError: missing, truncated, empty, NaN/inf)."""
    path = Path(path)
    try:
        raw = np.fromfile(path, dtype=np.float32)
    except FileNotFoundError:
        raise KittiFormatError(path, "Velodyne scan is missing") from None
    except IsADirectoryError:
        raise KittiFormatError(path, "expected a .bin file, found a folder") from None
    size = path.stat().st_size
    if size % ROW_BYTES != 0 or raw.size * 4 != size:
        raise KittiFormatError(
            path, f"size {size} bytes is not a multiple of {ROW_BYTES} (x, y, z, r float32); truncated?"
        )
    if raw.size == 0 and not allow_empty:
        raise KittiFormatError(path, "scan is empty (0 points)")
    scan = raw.reshape(-1, 4)
    if not np.isfinite(scan).all():
        bad = int((~np.isfinite(scan).all(axis=1)).sum())
        raise KittiFormatError(path, f"{bad} points have NaN or inf values")
    return scan


def write_scan(path: str | Path, scan: np.ndarray) -> None:
    """Write an (N, 4) scan as float32, atomically."""
    scan = np.ascontiguousarray(scan, dtype=np.float32)
    if scan.ndim != 2 or scan.shape[1] != 4:
        raise ValueError(f"scan: expected shape (N, 4), got {scan.shape}")
    write_bytes_atomic(path, scan.tobytes())
