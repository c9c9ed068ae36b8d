"""Strict reader and writer for KITTI's ``key: v1 v2 ...`` calibration files: unlike pykitti's,
it refuses values that do not parse, so a damaged calibration never gives a wrong projection."""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from pathlib import Path

import numpy as np

from kitbase.errors import KittiFormatError
from kittiprep.io.text import read_text

# Keys whose values are text, not numbers.
TEXT_KEYS = frozenset({"calib_time"})


def parse_calib_text(text: str, path: str | Path = "<string>") -> dict[str, np.ndarray | str]:
    """Key -> float64 vector (the string for ``calib_time``); ``path`` names the file in errors."""
    out: dict[str, np.ndarray | str] = {}
    for lineno, line in enumerate(text.splitlines(), start=1):
        if not line.strip():
            continue
        key, sep, value = line.partition(":")
        key = key.strip()
        if not sep or not key:
            raise KittiFormatError(path, f"line {lineno}: expected 'key: values', got {line!r}")
        if key in out:
            raise KittiFormatError(path, f"key {key!r} appears twice (line {lineno})")
        if key in TEXT_KEYS:
            out[key] = value.strip()
            continue
        try:
            values = np.array([float(v) for v in value.split()], dtype=np.float64)
        except ValueError:
            raise KittiFormatError(path, f"key {key!r}: values are not numbers: {value.strip()!r}") from None
        if not np.all(np.isfinite(values)):
            raise KittiFormatError(path, f"key {key!r}: non-finite value in {value.strip()!r}")
        out[key] = values
    return out


def read_calib_file(path: str | Path) -> dict[str, np.ndarray | str]:
    path = Path(path)
    if not path.is_file():
        raise KittiFormatError(path, "calibration file is missing")
    return parse_calib_text(read_text(path), path)


def require(calib: Mapping[str, np.ndarray | str], key: str, size: int, path: str | Path) -> np.ndarray:
    """``calib[key]``, a float64 vector of exactly ``size`` values (KittiFormatError otherwise)."""
    if key not in calib:
        raise KittiFormatError(path, f"required key {key!r} is missing")
    value = calib[key]
    if isinstance(value, str) or value.size != size:
        got = "text" if isinstance(value, str) else f"{value.size} values"
        raise KittiFormatError(path, f"key {key!r}: expected {size} values, got {got}")
    return value


def format_calib_text(entries: Iterable[tuple[str, str | Iterable[float]]]) -> str:
    """``(key, values)`` pairs as KITTI's files are written (``%e``)."""
    text = ((k, v if isinstance(v, str) else " ".join(f"{float(x):e}" for x in v)) for k, v in entries)
    return "\n".join(f"{key}: {values}" for key, values in text) + "\n"


def write_calib_file(path: str | Path, entries: Iterable[tuple[str, str | Iterable[float]]]) -> None:
    Path(path).write_text(format_calib_text(entries))
