"""Errors raised on bad input: each names the file and the reason."""

from __future__ import annotations

from pathlib import Path


class KittiFormatError(ValueError):
    """A KITTI file is missing, malformed or inconsistent.

    Args:
        path: the offending file or folder.
        reason: what was expected and what was found.
    """

    def __init__(self, path: str | Path, reason: str) -> None:
        self.path = Path(path)
        self.reason = reason
        super().__init__(f"{self.path}: {reason}")

    def __reduce__(self):
        # Rebuild from (path, reason), so the error crosses joblib's process boundary.
        return (type(self), (self.path, self.reason))
