"""Crash-safe, resumable writing of a cache file.

The cache is assembled under ``<out>.partial`` and renamed to ``<out>`` only when every
sample is in. After each batch the writer records ``samples_done`` in the temporary
file and flushes it. A rerun with the same plan (same ``build_key``) reopens the
temporary file, checks the checksum of every sample it claims to hold, cuts each
dataset back to ``samples_done`` (dropping what a killed run wrote after its last
flush) and appends from there; a temporary file that cannot be opened, belongs to
another plan or fails its checksums is discarded and the build starts again. Either
way the finished datasets are those of an uninterrupted build.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import h5py
import numpy as np

from kittiprep.cache.schema import (CHECKSUM, SCHEMA_VERSION, VIEWS, SampleReader, create_datasets, per_sample_fields,
                                    sample_checksum, sparse_names)

PARTIAL_SUFFIX = ".partial"


def partial_path(out: Path) -> Path:
    """The temporary name a cache is assembled under."""
    return out.with_name(out.name + PARTIAL_SUFFIX)


def _resumable(path: Path, key: str) -> int | None:
    """Samples a temporary file validly holds for plan ``key``, or None to start again."""
    try:
        with h5py.File(path, "r") as f:
            if f.attrs.get("build_key") != key or int(f.attrs.get("schema_version", -1)) != SCHEMA_VERSION:
                return None
            done = int(f.attrs["samples_done"])
            reader = SampleReader(f)
            if reader.n < done or any(len(reader.offsets[v]) < done + 1 for v in VIEWS):
                return None
            stored = f[CHECKSUM][:done]
            for i in range(done):
                if sample_checksum(reader.read(i), reader.height, reader.width).encode() != stored[i]:
                    return None
            return done
    except (OSError, KeyError, ValueError, RuntimeError):
        return None


class CacheWriter:
    """Appends samples, in order, to ``<out>.partial``; :meth:`commit` renames it to ``out``.

    Args:
        out: final cache path.
        height, width: cache resolution.
        key: the build plan's key (see :class:`kittiprep.cache.plan.BuildPlan`).
        attrs: root attributes written when the file is created.
    """

    def __init__(self, out: Path, height: int, width: int, key: str, attrs: dict) -> None:
        self.out, self.tmp = Path(out), partial_path(Path(out))
        self.height, self.width, self.key = height, width, key
        self.fields = per_sample_fields(height, width)
        done = _resumable(self.tmp, key) if self.tmp.exists() else None
        if done is None:
            self.tmp.unlink(missing_ok=True)
            self.f = h5py.File(self.tmp, "w")
            self.f.attrs.update(attrs)
            self.f.attrs["build_key"] = key
            self.f.attrs["samples_done"] = 0
            create_datasets(self.f, height, width)
            self.f.flush()
            done = 0
        else:
            self.f = h5py.File(self.tmp, "r+")
            self._truncate(done)
        self.resumed_from = done
        self.done = done

    def _truncate(self, n: int) -> None:
        for fld in self.fields:
            self.f[fld.name].resize(n, axis=0)
        self.f[CHECKSUM].resize(n, axis=0)
        for view in VIEWS:
            index, rho, offsets = (self.f[name] for name in sparse_names(view))
            offsets.resize(n + 1, axis=0)
            end = int(offsets[n])
            index.resize(end, axis=0)
            rho.resize(end, axis=0)
        self.f.flush()

    def append(self, payloads: Sequence[dict]) -> None:
        """Write samples ``done .. done + len(payloads) - 1`` and record the progress."""
        if not payloads:
            return
        n0, n1 = self.done, self.done + len(payloads)
        for fld in self.fields:
            ds = self.f[fld.name]
            ds.resize(n1, axis=0)
            if fld.name in ("left", "right"):
                for k, p in enumerate(payloads):  # one chunk per sample: write each directly
                    ds[n0 + k] = p[fld.name]
            else:
                ds[n0:n1] = np.array([p[fld.name] for p in payloads], dtype=ds.dtype if fld.name != "provenance" else object)
        checksum = self.f[CHECKSUM]
        checksum.resize(n1, axis=0)
        checksum[n0:n1] = np.array([p[CHECKSUM].encode() for p in payloads], dtype="S32")
        for view in VIEWS:
            index_name, rho_name, offsets_name = sparse_names(view)
            offsets = self.f[offsets_name]
            start = int(offsets[n0])
            ends = start + np.cumsum([p[index_name].size for p in payloads], dtype=np.int64)
            for name in (index_name, rho_name):
                ds = self.f[name]
                ds.resize(int(ends[-1]), axis=0)
                if ends[-1] > start:
                    ds[start : int(ends[-1])] = np.concatenate([p[name] for p in payloads])
            offsets.resize(n1 + 1, axis=0)
            offsets[n0 + 1 : n1 + 1] = ends
        self.done = n1
        self.f.attrs["samples_done"] = n1
        self.f.flush()

    def commit(self, attrs: dict) -> None:
        """Record the final attributes, close, and rename the file to its final name."""
        self.f.attrs.update(attrs)
        self.f.attrs["samples_done"] = self.done
        self.f.attrs["complete"] = True
        self.f.close()
        os.replace(self.tmp, self.out)

    def close(self) -> None:
        """Close without finishing (the temporary file stays for a resumed run)."""
        if self.f.id.valid:
            self.f.close()

    def abort(self) -> None:
        """Close and delete the temporary file (bad input: nothing is left behind)."""
        self.close()
        self.tmp.unlink(missing_ok=True)
