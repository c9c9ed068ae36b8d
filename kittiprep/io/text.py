"""Reading KITTI's text files (calibration, timestamps, OXTS, splits, meta.json) as UTF-8."""

from __future__ import annotations

from pathlib import Path

from kitbase.errors import KittiFormatError


def read_text(path: str | Path) -> str:
    """The contents of a text file (KittiFormatError naming the line and byte where it is not UTF-8)."""
    path = Path(path)
    data = path.read_bytes()
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data[: exc.start].count(b"\n") + 1
        raise KittiFormatError(
            path, f"line {line}: not UTF-8 text (byte 0x{data[exc.start]:02x} at offset {exc.start})"
        ) from None
