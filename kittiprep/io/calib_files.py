"""Strict reader and writer for KITTI's ``key: v1 v2 ...`` calibration text files.

pykitti's parser silently drops lines whose values do not parse as floats; this one
refuses them, naming the file and the key, so a damaged calibration never yields a
silently wrong projection.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from pathlib import Path

import numpy as np

from kitbase.errors import KittiFormatError
from kittiprep.io.text import read_text

# Keys whose values are text, not numbers.
TEXT_KEYS = frozenset({"calib_time"})


def parse_calib_text(text: str, path: str | Path = "<string>") -> dict[str, np.ndarray | str]:
    """Parse the contents of a KITTI calibration file.

    Args:
        text: file contents.
        path: used in error messages only.

    Returns:
        Mapping from key to a float64 vector (or the raw string for ``calib_time``).

    Raises:
        KittiFormatError: a line without ``:``, an empty key, a repeated key, or a
            value that is not a finite float.
    """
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
    """Read a KITTI calibration file (see :func:`parse_calib_text`)."""
    path = Path(path)
    if not path.is_file():
        raise KittiFormatError(path, "calibration file is missing")
    return parse_calib_text(read_text(path), path)


def require(calib: Mapping[str, np.ndarray | str], key: str, size: int, path: str | Path) -> np.ndarray:
    """Return ``calib[key]`` as a float64 vector of exactly ``size`` values.

    Raises:
        KittiFormatError: the key is missing or has the wrong number of values.
    """
    if key not in calib:
        raise KittiFormatError(path, f"required key {key!r} is missing")
    value = calib[key]
    if isinstance(value, str) or value.size != size:
        got = "text" if isinstance(value, str) else f"{value.size} values"
        raise KittiFormatError(path, f"key {key!r}: expected {size} values, got {got}")
    return value


def format_calib_text(entries: Iterable[tuple[str, str | Iterable[float]]]) -> str:
    """Format ``(key, values)`` pairs the way KITTI's files are written (``%e``)."""
    lines = []
    for key, values in entries:
        if isinstance(values, str):
            lines.append(f"{key}: {values}")
        else:
            lines.append(f"{key}: " + " ".join(f"{float(v):e}" for v in values))
    return "\n".join(lines) + "\n"


def write_calib_file(path: str | Path, entries: Iterable[tuple[str, str | Iterable[float]]]) -> None:
    """Write a KITTI calibration file."""
    Path(path).write_text(format_calib_text(entries))
