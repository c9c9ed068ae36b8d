"""The cache file's schema: datasets, their storage, the per-sample checksum (opening and
checking a file is :mod:`kittiprep.cache.file`'s).

Schema version 1 (``N`` samples at ``H x W``)::

    /left, /right                 (N, 3, H, W) uint8   RGB of cams 2 and 3, chunk = one sample, no filter
    /targets/<view>/index         (M,) uint32          flat target pixel row * W + col, ascending per sample
    /targets/<view>/rho           (M,) float32         inverse depth 1/m at those pixels (all > 0)
    /targets/<view>/offsets       (N + 1,) int64       sample i owns [offsets[i], offsets[i + 1])
    /bf                           (N,) float64         baseline * fx at cache resolution (disparity = bf * rho)
    /K_left, /K_right             (N, 3, 3) float64    intrinsics at cache resolution
    /original_size                (N, 2) int32         (height, width) of the original images
    /frame_id/date                (N,) |S10            2011_09_26
    /frame_id/drive               (N,) |S32            2011_09_26_drive_0001_sync
    /frame_id/frame               (N,) int32
    /provenance                   (N,) utf-8 str       JSON: input files (relative to their roots), source details
    /checksum                     (N,) |S32            BLAKE2b-128 (hex) of the sample's data, see sample_checksum

``<view>`` is ``left`` or ``right``; a target pixel is valid exactly when listed. No filter:
each one tried cost more decode time than it saved in bytes (``bench/results/cache.md``).
"""

from __future__ import annotations

import hashlib
from collections.abc import Mapping
from dataclasses import dataclass

import h5py
import numpy as np

from kitbase.resize import PAPER_SIZE

SCHEMA_VERSION = 1
VIEWS = ("left", "right")
SPARSE_CHUNK = 32768  # elements: ~ one view of one sample at 256 x 512 (20-30k targets)
TABLE_CHUNK = 1024  # samples, for the small per-sample tables
STR = h5py.string_dtype("utf-8")


@dataclass(frozen=True)
class Field:
    """One per-sample dataset: ``(N, *shape)`` of ``dtype``, ``per_chunk`` samples per chunk."""

    name: str
    dtype: object
    shape: tuple[int, ...]
    per_chunk: int = TABLE_CHUNK

    def create(self, f: h5py.Group, data: np.ndarray | None = None) -> None:
        """This dataset in ``f``, empty or holding ``data``; growable, ``per_chunk`` samples a chunk."""
        storage = {"chunks": (self.per_chunk, *self.shape), "maxshape": (None, *self.shape), "track_times": False}
        size = {"shape": (0, *self.shape)} if data is None else {"data": data}
        f.create_dataset(self.name, dtype=self.dtype, **size, **storage)


def per_sample_fields(height: int, width: int) -> tuple[Field, ...]:
    """The fixed-shape per-sample datasets, in checksum order."""
    image = (3, height, width)
    return (
        Field("left", np.uint8, image, 1),
        Field("right", np.uint8, image, 1),
        Field("bf", np.float64, ()),
        Field("K_left", np.float64, (3, 3)),
        Field("K_right", np.float64, (3, 3)),
        Field("original_size", np.int32, (2,)),
        Field("frame_id/date", "S10", ()),
        Field("frame_id/drive", "S32", ()),
        Field("frame_id/frame", np.int32, ()),
        Field("provenance", STR, ()),
    )


# Target share of the pixels of the real KITTI frame at 256 x 512 (``bench/results/cache.md``):
# what ``kittiprep inspect`` estimates a cache's size from.
MEASURED_TARGET_FRACTION = {"annotated": 340 * 1024 / 8 / (256 * 512), "raw": 130 * 1024 / 8 / (256 * 512)}
PROVENANCE_BYTES = 600  # a sample's provenance JSON, typically 300-600 bytes (paths relative to the roots)
# The distinct stereo frames (samples) of monodepth2's eigen_zhou training split.
EIGEN_ZHOU_FRAMES = 21_880


def sample_bytes(height: int, width: int, targets_per_view: float) -> float:
    """Bytes of one sample's fields, checksum, offsets and targets (HDF5's metadata excluded, < 1%)."""
    fixed = 0
    for f in per_sample_fields(height, width):
        n = int(np.prod(f.shape)) if f.shape else 1
        fixed += PROVENANCE_BYTES if f.dtype is STR else n * np.dtype(f.dtype).itemsize
    fixed += 32 + len(VIEWS) * np.dtype(np.int64).itemsize  # checksum, offsets
    return fixed + len(VIEWS) * targets_per_view * (np.dtype(np.uint32).itemsize + np.dtype(np.float32).itemsize)


FILE_BYTES = 64 * 1024  # HDF5's superblock, object headers and the root's attributes
VLEN_BYTES = 16  # a variable-length string's entry in its chunk (length and heap id); the string is in the heap


def _whole_chunks(count: int, chunk: int) -> int:
    return -(-count // chunk) * chunk


def cache_bytes(n_samples: int, height: int, width: int, targets_per_view: float) -> float:
    """Bytes of a cache on disk: :func:`sample_bytes`' fields in whole chunks, strings in the heap, and
    :data:`FILE_BYTES`."""
    total = FILE_BYTES
    for f in per_sample_fields(height, width):
        n = int(np.prod(f.shape)) if f.shape else 1
        if f.dtype is STR:
            total += _whole_chunks(n_samples, f.per_chunk) * VLEN_BYTES + n_samples * PROVENANCE_BYTES
        else:
            total += _whole_chunks(n_samples, f.per_chunk) * n * np.dtype(f.dtype).itemsize
    total += _whole_chunks(n_samples, TABLE_CHUNK) * 32  # checksum
    total += len(VIEWS) * _whole_chunks(n_samples + 1, TABLE_CHUNK) * np.dtype(np.int64).itemsize  # offsets
    targets = _whole_chunks(int(np.ceil(n_samples * targets_per_view)), SPARSE_CHUNK)
    return total + len(VIEWS) * targets * (np.dtype(np.uint32).itemsize + np.dtype(np.float32).itemsize)


def eigen_zhou_size() -> str:
    """The eigen_zhou cache at the paper's size and annotated density, in words ("about 30 GiB")."""
    height, width = PAPER_SIZE
    total = cache_bytes(EIGEN_ZHOU_FRAMES, height, width, MEASURED_TARGET_FRACTION["annotated"] * height * width)
    return f"about {total / 2**30:.0f} GiB"


def sparse_names(view: str) -> tuple[str, str, str]:
    base = f"targets/{view}"
    return f"{base}/index", f"{base}/rho", f"{base}/offsets"


SPARSE_FIELDS = tuple(name for v in VIEWS for name in sparse_names(v)[:2])
SPARSE_DTYPES = {name: (np.uint32 if name.endswith("/index") else np.float32) for name in SPARSE_FIELDS}
CHECKSUM = "checksum"


def _canonical(value: object, dtype: object) -> bytes:
    if dtype is STR:
        return (value.decode() if isinstance(value, bytes) else str(value)).encode("utf-8")
    return np.ascontiguousarray(np.asarray(value, dtype=dtype)).tobytes()


def sample_checksum(sample: Mapping[str, object], height: int, width: int) -> str:
    """BLAKE2b-128 (hex) of a sample (name -> value): every per-sample field, then the sparse targets."""
    h = hashlib.blake2b(digest_size=16)
    fields = [(f.name, f.dtype) for f in per_sample_fields(height, width)] + list(SPARSE_DTYPES.items())
    for name, dtype in fields:
        data = _canonical(sample[name], dtype)
        h.update(len(data).to_bytes(8, "little"))
        h.update(data)
    return h.hexdigest()


def create_datasets(f: h5py.Group, height: int, width: int) -> None:
    for fld in per_sample_fields(height, width):
        fld.create(f)
    table = {"maxshape": (None,), "track_times": False}
    for view in VIEWS:
        index, rho, offsets = sparse_names(view)
        for name in (index, rho):
            f.create_dataset(name, shape=(0,), dtype=SPARSE_DTYPES[name], chunks=(SPARSE_CHUNK,), **table)
        f.create_dataset(offsets, data=np.zeros(1, np.int64), chunks=(TABLE_CHUNK,), **table)
    f.create_dataset(CHECKSUM, shape=(0,), dtype="S32", chunks=(TABLE_CHUNK,), **table)


def decode_value(value: object) -> object:
    """h5py scalars to plain Python (bytes -> str, numpy scalars -> int/float)."""
    if isinstance(value, bytes):
        return value.decode()
    if isinstance(value, np.generic):
        return value.item()
    return value
