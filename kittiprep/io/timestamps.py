"""KITTI timestamp files: one ``YYYY-MM-DD HH:MM:SS.nnnnnnnnn`` line per frame."""

from __future__ import annotations

import datetime as dt
from pathlib import Path

import numpy as np

from kitbase.errors import KittiFormatError
from kittiprep.io.text import read_text

_EPOCH = dt.datetime(1970, 1, 1)


def parse_timestamp(text: str, path: str | Path = "<string>", lineno: int = 0) -> float:
    """Parse one timestamp into seconds since 1970 (float64, ~100 ns resolution)."""
    text = text.strip()
    try:
        date_part, _, frac = text.partition(".")
        base = dt.datetime.strptime(date_part, "%Y-%m-%d %H:%M:%S")
        nanos = int(frac.ljust(9, "0")[:9]) if frac else 0
        if frac and not frac.isdigit():
            raise ValueError(frac)
    except ValueError:
        raise KittiFormatError(path, f"line {lineno}: not a KITTI timestamp: {text!r}") from None
    return (base - _EPOCH).total_seconds() + nanos * 1e-9


def read_timestamps(path: str | Path) -> np.ndarray:
    """(N,) float64 seconds since 1970."""
    path = Path(path)
    if not path.is_file():
        raise KittiFormatError(path, "timestamps file is missing")
    lines = [ln for ln in read_text(path).splitlines() if ln.strip()]
    return np.array([parse_timestamp(ln, path, i + 1) for i, ln in enumerate(lines)], dtype=np.float64)


def format_timestamp(seconds: float) -> str:
    """Seconds since 1970 with nanosecond digits, as KITTI writes them."""
    whole = int(np.floor(seconds))
    nanos = int(round((seconds - whole) * 1e9))
    if nanos >= 1_000_000_000:
        whole, nanos = whole + 1, nanos - 1_000_000_000
    stamp = _EPOCH + dt.timedelta(seconds=whole)
    return f"{stamp:%Y-%m-%d %H:%M:%S}.{nanos:09d}"


def write_timestamps(path: str | Path, seconds: np.ndarray) -> None:
    Path(path).write_text("".join(format_timestamp(float(s)) + "\n" for s in seconds))
