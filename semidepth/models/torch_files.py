"""Reading semidepth's ``torch.save`` files (checkpoints, model files) safely: always
``torch.load(weights_only=True)``, so a crafted pickle is refused before any object is built,
and every failure is one :class:`CheckpointError` line. torch's own message is not passed on:
it advises ``weights_only=False``, the unsafe step for a file one did not write.
"""

from __future__ import annotations

import pickle
import re
import warnings
import zipfile
from os import PathLike
from pathlib import Path
from typing import Any

import torch


class CheckpointError(ValueError):
    """A file that is not a semidepth checkpoint, or a damaged one; ``cause`` in a few words."""

    def __init__(self, path: str | PathLike, cause: str) -> None:
        self.path, self.cause = Path(path), cause
        super().__init__(f"not a semidepth checkpoint (or damaged): {self.path} ({cause})")


_GLOBAL = re.compile(r"GLOBAL (\S+)")


def _cause(exc: BaseException) -> str:
    if isinstance(exc, pickle.UnpicklingError):
        named = _GLOBAL.search(str(exc))
        if named:
            return f"it asks to build the Python object {named[1]}, which a weights-only load refuses; nothing was run"
        return "not a torch.save file of tensors and plain values"
    if isinstance(exc, EOFError):
        return "empty or truncated"
    if isinstance(exc, (RuntimeError, zipfile.BadZipFile)) and (
        "zip archive" in str(exc) or "central directory" in str(exc) or isinstance(exc, zipfile.BadZipFile)
    ):
        return "truncated, or not a torch.save file"
    if isinstance(exc, IsADirectoryError):
        return "a folder, not a file"
    if isinstance(exc, OSError):
        return f"cannot be read: {exc.strerror or exc}"
    return f"unreadable ({type(exc).__name__})"


def load_torch_file(path: str | PathLike, map_location: str | torch.device = "cpu") -> Any:
    """``torch.load(path, weights_only=True)``; FileNotFoundError, or a :class:`CheckpointError` for any failure."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{path}: checkpoint not found")
    try:
        with warnings.catch_warnings():  # e.g. "Detected pickle protocol 4": noise on top of the one line
            warnings.simplefilter("ignore")
            return torch.load(path, map_location=map_location, weights_only=True)
    except Exception as exc:  # noqa: BLE001 - any failure of an untrusted file is the same answer
        raise CheckpointError(path, _cause(exc)) from None


def require_format(path: str | PathLike, payload: Any, fmt: str, version: int, also: str = "") -> dict:
    """``payload`` when it is a dict of ``format`` ``fmt`` and ``version``; else a CheckpointError
    naming what was found (``also``: what else the expected format may be)."""
    if not isinstance(payload, dict):
        raise CheckpointError(path, f"holds a {type(payload).__name__}, expected a {fmt} dict")
    if payload.get("format") != fmt:
        raise CheckpointError(path, f"format {payload.get('format')!r}, expected {fmt!r}{also}")
    if payload.get("version") != version:
        raise CheckpointError(path, f"{fmt} version {payload.get('version')!r}, expected {version}")
    return payload
