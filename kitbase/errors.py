"""Errors raised on bad input: each names the file and the reason."""

from __future__ import annotations

import errno
from pathlib import Path


class KittiFormatError(ValueError):
    """A KITTI file (``path``) is missing, malformed or inconsistent; ``reason``: expected and found."""

    def __init__(self, path: str | Path, reason: str) -> None:
        self.path = Path(path)
        self.reason = reason
        super().__init__(f"{self.path}: {reason}")

    def __reduce__(self):
        # Rebuild from (path, reason), so the error crosses joblib's process boundary.
        return (type(self), (self.path, self.reason))


class DiskFullError(OSError):
    """A write of ``path`` failed because the disk (or quota) is full."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        super().__init__(errno.ENOSPC, "no space left on device")

    def __str__(self) -> str:
        return f"no space left on device: {self.path} (free some space and rerun: the build resumes)"

    def __reduce__(self):
        return (type(self), (self.path,))


def check_choice(what: str, value: object, choices) -> None:
    """Refuse (ValueError, naming ``what`` and the choices) a ``value`` not among ``choices``."""
    if value not in choices:
        raise ValueError(f"{what}: expected one of {choices}, got {value!r}")


def require_roots(*roots: tuple[str | Path | None, str]) -> None:
    """KittiFormatError ``ROOT: <what> does not exist`` for the first given root that is no folder."""
    for root, what in roots:
        if root is not None and not Path(root).is_dir():
            raise KittiFormatError(root, f"{what} does not exist")


def is_disk_full(exc: BaseException) -> bool:
    """Whether ``exc`` is a full disk or quota (h5py's errors carry the errno in the text only)."""
    if isinstance(exc, OSError) and exc.errno in (errno.ENOSPC, errno.EDQUOT):
        return True
    return isinstance(exc, OSError) and ("No space left on device" in str(exc) or "errno = 28" in str(exc))
