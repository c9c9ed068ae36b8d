"""Crash-safe, resumable writing of a cache file.

The cache is assembled under ``<out>.partial`` (``samples_done`` recorded and flushed after each
batch) and renamed when complete. HDF5 is not journaled, so a killed file's structures must not
be written again: a rerun starts a fresh file, copies in the old one's samples that pass their
checksum (up to ``samples_done``; same plan and schema only) and replaces the old file with it.
"""

from __future__ import annotations

import contextlib
import itertools
import os
from collections.abc import Iterator, Sequence
from pathlib import Path

import h5py
import numpy as np

from kitbase.errors import KittiFormatError
from kittiprep.cache.file import create_file, open_cache
from kittiprep.cache.schema import CHECKSUM, VIEWS, create_datasets, per_sample_fields, sample_checksum, sparse_names

PARTIAL_SUFFIX = ".partial"
SALVAGE_BATCH = 32


def partial_path(out: Path) -> Path:
    return out.with_name(out.name + PARTIAL_SUFFIX)


def verified_samples(path: Path, key: str) -> Iterator[dict]:
    """The samples of a temporary file of plan ``key`` that pass their checksum, in order, up to the
    first that does not (never raising; nothing for another plan or schema)."""
    try:
        with open_cache(path, structure=False) as cache:
            if cache.attrs.build_key != key or cache.attrs.samples_done is None:
                return
            stored = cache.checksums()
            for i in range(min(cache.attrs.samples_done, len(cache), len(stored))):
                sample = cache.read(i)
                checksum = sample_checksum(sample, *cache.attrs.resolution)
                if checksum.encode() != stored[i]:
                    return
                sample[CHECKSUM] = checksum
                yield sample
    except (KittiFormatError, OSError, KeyError, ValueError, IndexError, RuntimeError):
        return


class CacheWriter:
    """Appends samples, in order, to ``<out>.partial``; :meth:`commit` renames it to ``out``.
    ``resumed_from``: samples kept from an interrupted build; ``done``: samples written."""

    def __init__(self, out: Path, height: int, width: int, key: str, attrs: dict) -> None:
        self.out, self.tmp = Path(out), partial_path(Path(out))
        self.fields = per_sample_fields(height, width)
        fresh = self.tmp.with_name(self.tmp.name + ".new")
        fresh.unlink(missing_ok=True)  # left by a run killed while salvaging
        self.f: h5py.Group | None = None
        try:
            self.f = create_file(fresh)
            self.f.attrs.update(attrs, build_key=key, samples_done=0)
            create_datasets(self.f, height, width)
            self.done = 0
            if self.tmp.exists():
                salvaged = verified_samples(self.tmp, key)
                while batch := list(itertools.islice(salvaged, SALVAGE_BATCH)):
                    self.append(batch)
            self.resumed_from = self.done
            self.f.flush()
            os.replace(fresh, self.tmp)  # the open handle follows the file
        except BaseException:  # e.g. a full disk: leave no fresh file beside the old one
            if self.f is not None:
                with contextlib.suppress(OSError):
                    self.f.close()
            fresh.unlink(missing_ok=True)
            raise

    def append(self, payloads: Sequence[dict]) -> None:
        if not payloads:
            self.f.flush()
            return
        n0, n1 = self.done, self.done + len(payloads)
        for name in (*(fld.name for fld in self.fields), CHECKSUM):
            ds = self.f[name]
            ds.resize(n1, axis=0)
            if name in ("left", "right"):
                for k, p in enumerate(payloads):  # one chunk per sample: write each directly
                    ds[n0 + k] = p[name]
            else:  # strings: "S" datasets take ASCII str as bytes
                ds[n0:n1] = np.array([p[name] for p in payloads], dtype=object if name == "provenance" else ds.dtype)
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
        self.f.attrs.update(attrs)
        self.f.attrs["samples_done"] = self.done
        self.f.attrs["complete"] = True
        self.f.close()
        os.replace(self.tmp, self.out)

    def close(self) -> None:
        """Close without finishing (the temporary file stays for a rerun)."""
        if self.f.id.valid:
            self.f.close()

    def abort(self) -> None:
        """Close and delete the temporary file."""
        self.close()
        self.tmp.unlink(missing_ok=True)
