"""The cache file: the one place that opens it (``h5py.File``), checks it (:func:`open_cache`)
and reads its attributes and samples. The layout itself is :mod:`kittiprep.cache.schema`'s.

``kittiprep verify-cache`` (:func:`verify_cache`) checks the structure first (:func:`structure_problems`),
then each sample: readable, its checksum, no NaN/inf, values in range; each problem names the sample and its frame.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from kitbase.errors import KittiFormatError
from kittiprep.cache.schema import (
    CHECKSUM,
    SCHEMA_VERSION,
    SPARSE_DTYPES,
    SPARSE_FIELDS,
    VIEWS,
    decode_value,
    per_sample_fields,
    sample_checksum,
    sparse_names,
)
from kittiprep.geometry.projection import MIN_DEPTH  # not from cache.config: open3d is behind it

REQUIRED_ATTRS = ("schema_version", "package_version", "source", "height", "width", "split", "config")
REQUIRED_ATTRS += ("n_samples", "target_resize")


def create_file(path: str | Path) -> h5py.File:
    return h5py.File(path, "w")


def edit_file(path: str | Path) -> h5py.File:
    """Read-write, unchecked (for tests that damage a file on purpose)."""
    return h5py.File(path, "r+")


@dataclass(frozen=True)
class CacheAttributes:
    """A cache's root attributes, decoded; a missing one reads as its empty value (or None).
    ``values``: every root attribute."""

    schema_version: int
    height: int
    width: int
    source: str
    target_resize: str
    complete: bool
    n_samples: int | None
    samples_done: int | None
    build_key: str | None
    config: dict = field(default_factory=dict)
    values: dict = field(default_factory=dict)

    @property
    def resolution(self) -> tuple[int, int]:
        return self.height, self.width

    @classmethod
    def of(cls, attrs: Any) -> CacheAttributes:
        values = {k: decode_value(v) for k, v in attrs.items()}
        n_samples, samples_done = (int(values[k]) if k in values else None for k in ("n_samples", "samples_done"))
        return cls(
            schema_version=int(values.get("schema_version", -1)),
            height=int(values.get("height", 0)),
            width=int(values.get("width", 0)),
            source=str(values.get("source", "")),
            target_resize=str(values.get("target_resize", "")),
            complete=bool(values.get("complete", False)),
            n_samples=n_samples,
            samples_done=samples_done,
            build_key=str(values["build_key"]) if values.get("build_key") else None,
            config=json.loads(values.get("config") or "{}"),
            values=values,
        )


def structure_problems(f: h5py.File, height: int, width: int) -> list[str]:
    """Every problem of a file's structure at ``height x width`` (attributes, datasets, counts,
    sparse offsets, virtual sources); empty = none."""
    problems = [f"root attribute {a!r} is missing" for a in REQUIRED_ATTRS if a not in f.attrs]
    expected = {fld.name: (np.dtype(fld.dtype), fld.shape) for fld in per_sample_fields(height, width)}
    expected[CHECKSUM] = (np.dtype("S32"), ())
    counts = {}
    for name, (dtype, shape) in expected.items():
        if name not in f:
            problems.append(f"dataset {name!r} is missing")
            continue
        ds = f[name]
        if ds.shape[1:] != shape or (dtype.kind != "O" and ds.dtype != dtype):
            problems.append(
                f"dataset {name!r}: expected (N, {', '.join(map(str, shape))}) {dtype}, got {ds.shape} {ds.dtype}"
            )
        counts[name] = ds.shape[0]
    for view in VIEWS:
        index, rho, offsets = sparse_names(view)
        problems += [f"dataset {name!r} is missing" for name in (index, rho, offsets) if name not in f]
        if problems:
            continue
        if f[index].dtype != SPARSE_DTYPES[index] or f[rho].dtype != SPARSE_DTYPES[rho]:
            problems.append(f"targets of the {view} view: wrong dtype ({f[index].dtype}, {f[rho].dtype})")
        off = f[offsets][:]
        counts[offsets] = len(off) - 1
        if off[0] != 0 or np.any(np.diff(off) < 0) or off[-1] != len(f[index]) or len(f[index]) != len(f[rho]):
            problems.append(f"targets of the {view} view: offsets do not partition the {len(f[index])} stored targets")
    if len(set(counts.values())) > 1:
        problems.append("sample counts disagree: " + ", ".join(f"{k} {v}" for k, v in sorted(counts.items())))
    if counts and "n_samples" in f.attrs and int(f.attrs["n_samples"]) != counts.get("left"):
        problems.append(
            f"attribute n_samples = {int(f.attrs['n_samples'])}, but the file holds {counts.get('left')} samples"
        )
    for name in ("left", "right", *SPARSE_FIELDS):
        if name in f and f[name].is_virtual:
            for src in f[name].virtual_sources():
                source = Path(src.file_name)
                source = source if source.is_absolute() else Path(f.filename).parent / source
                if src.file_name != "." and not source.is_file():
                    problems.append(f"dataset {name!r}: virtual source file {src.file_name} is missing")
    return problems


def describe_sample(i: int, sample: dict) -> str:
    return f"sample {i} ({sample['frame_id/date']}/{sample['frame_id/drive']} frame {sample['frame_id/frame']})"


class CacheFile:
    """An open cache, read-only (made by :func:`open_cache`; a context manager)."""

    def __init__(self, h5: h5py.File, path: Path) -> None:
        self.h5, self.path = h5, path
        self.attrs = CacheAttributes.of(h5.attrs)
        self._offsets: dict[str, np.ndarray] = {}

    def __enter__(self) -> CacheFile:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        if self.h5.id.valid:
            self.h5.close()

    def __len__(self) -> int:
        return len(self.h5["left"])

    def images(self, view: str) -> h5py.Dataset:
        """The (N, 3, H, W) uint8 images of ``view``."""
        return self.h5[view]

    def offsets(self, view: str) -> np.ndarray:
        """(N + 1,) int64: sample i's targets of ``view`` are ``[offsets[i], offsets[i + 1])``."""
        if view not in self._offsets:
            self._offsets[view] = self.h5[sparse_names(view)[2]][:]
        return self._offsets[view]

    def sparse(self, view: str, i: int) -> tuple[np.ndarray, np.ndarray]:
        """Sample ``i``'s targets: (M,) intp flat pixel indices and (M,) float32 rho."""
        offsets = self.offsets(view)
        a, b = int(offsets[i]), int(offsets[i + 1])
        if a == b:
            return np.empty(0, np.intp), np.empty(0, np.float32)
        # Plain slicing, not read_direct, and intp indices, not uint32: both faster (bench/results/cache.md).
        index_name, rho_name, _ = sparse_names(view)
        return self.h5[index_name][a:b].astype(np.intp), self.h5[rho_name][a:b]

    def bf(self) -> np.ndarray:
        """(N,) float32 ``baseline * fx``, at cache resolution."""
        return self.h5["bf"][:].astype(np.float32)

    def checksums(self) -> np.ndarray:
        return self.h5[CHECKSUM][:]

    def frame_ids(self) -> list[tuple[str, str, int]]:
        dates, drives, frames = (self.h5[f"frame_id/{k}"][()] for k in ("date", "drive", "frame"))
        return [(d.decode(), r.decode(), int(x)) for d, r, x in zip(dates, drives, frames)]

    def frame_id(self, i: int) -> tuple[str, str, int]:
        f = self.h5
        return f["frame_id/date"][i].decode(), f["frame_id/drive"][i].decode(), int(f["frame_id/frame"][i])

    def read(self, i: int) -> dict[str, object]:
        """Sample ``i`` whole: field or sparse dataset name -> numpy value (strings decoded)."""
        out: dict[str, object] = {
            fld.name: decode_value(self.h5[fld.name][i]) for fld in per_sample_fields(*self.attrs.resolution)
        }
        for view in VIEWS:
            a, b = (int(x) for x in self.offsets(view)[i : i + 2])
            for name in sparse_names(view)[:2]:
                out[name] = self.h5[name][a:b]
        return out

    def checksum_problem(self, sample: dict, stored: bytes) -> str | None:
        same = sample_checksum(sample, *self.attrs.resolution).encode() == stored
        return None if same else "checksum mismatch (data changed since the build)"

    def read_checked(self, i: int, stored: bytes) -> dict[str, object]:
        """:meth:`read`, checked against its build-time checksum ``stored`` (KittiFormatError)."""
        sample = self.read(i)
        bad = self.checksum_problem(sample, stored)
        if bad:
            raise KittiFormatError(
                self.path,
                f"{describe_sample(i, sample)}: {bad}; `kittiprep verify-cache {self.path}` lists every problem",
            )
        return sample


def require_finished(cache: CacheFile) -> None:
    if not cache.attrs.complete:
        raise KittiFormatError(
            cache.path,
            "the build that wrote this cache did not finish (complete=False); rebuild it with `kittiprep cache`",
        )


def require_samples(cache: CacheFile) -> int:
    n = len(cache)
    if n == 0:
        raise KittiFormatError(cache.path, "the cache holds no samples")
    return n


def open_cache(path: str | Path, structure: bool = True) -> CacheFile:
    """Open a cache read-only, checking its schema version and, with ``structure``, a finished
    build, a sound structure and a sample (KittiFormatError naming the first problem)."""
    path = Path(path)
    if not path.is_file():
        raise KittiFormatError(path, "cache file does not exist")
    try:
        h5 = h5py.File(path, "r")
    except OSError as exc:
        raise KittiFormatError(path, f"not a readable HDF5 file ({exc})") from None
    cache = CacheFile(h5, path)
    try:
        attrs = cache.attrs
        if "schema_version" not in attrs.values:
            raise KittiFormatError(path, "not a kittiprep cache (no schema_version attribute)")
        if attrs.schema_version != SCHEMA_VERSION:
            raise KittiFormatError(
                path,
                f"cache schema version {attrs.schema_version}, but this version of kittiprep reads "
                f"version {SCHEMA_VERSION} only; rebuild the cache with `kittiprep cache`",
            )
        if structure:
            require_finished(cache)
            problems = structure_problems(cache.h5, attrs.height, attrs.width)
            if problems:
                more = f" (and {len(problems) - 1} more problems: run `kittiprep verify-cache {path}`)"
                raise KittiFormatError(path, problems[0] + (more if len(problems) > 1 else ""))
            require_samples(cache)
    except BaseException:
        cache.close()
        raise
    return cache


def read_attributes(path: str | Path, structure: bool = True) -> CacheAttributes:
    with open_cache(path, structure) as cache:
        return cache.attrs


RHO_MAX = 1.0 / MIN_DEPTH * (1 + 1e-6)
MAX_LISTED = 50


@dataclass
class VerifyReport:
    """Outcome of :func:`verify_cache`."""

    path: Path
    samples: int = 0
    problems: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.problems

    def render(self) -> str:
        head = f"verify-cache: {self.path}: {self.samples} samples, "
        if self.ok:
            return head + "OK (schema, counts, shapes, values, checksums)"
        lines = [head + f"{len(self.problems)} problem(s)"] + [f"  {p}" for p in self.problems[:MAX_LISTED]]
        if len(self.problems) > MAX_LISTED:
            lines.append(f"  ... and {len(self.problems) - MAX_LISTED} more")
        return "\n".join(lines)


def _values(sample: dict, height: int, width: int) -> list[str]:
    problems = []
    for view in VIEWS:
        index_name, rho_name, _ = sparse_names(view)
        index, rho = np.asarray(sample[index_name]), np.asarray(sample[rho_name])
        if not np.all(np.isfinite(rho)):
            problems.append(f"{view} targets hold NaN or inf")
        elif rho.size and (rho.min() <= 0 or rho.max() > RHO_MAX):
            problems.append(f"{view} inverse depth outside (0, {1 / MIN_DEPTH:g}] 1/m: [{rho.min():g}, {rho.max():g}]")
        if index.size and (index.max() >= height * width or np.any(np.diff(index.astype(np.int64)) <= 0)):
            problems.append(f"{view} target pixels not ascending inside {height}x{width}")
    for name in ("bf", "K_left", "K_right"):
        if not np.all(np.isfinite(sample[name])):
            problems.append(f"{name} holds NaN or inf")
    if not sample["bf"] > 0:
        problems.append(f"bf = {sample['bf']}, expected > 0")
    focal = {name: np.diag(np.asarray(sample[name]))[:2] for name in ("K_left", "K_right")}
    problems += [f"{name}: focal lengths must be positive" for name, f in focal.items() if not np.all(f > 0)]
    if np.any(np.asarray(sample["original_size"]) <= 0):
        problems.append(f"original size {sample['original_size']} is not positive")
    return problems


def verify_cache(path: str | Path) -> VerifyReport:
    """Every problem of a cache file (KittiFormatError: unreadable, other schema, unfinished, empty)."""
    path = Path(path)
    report = VerifyReport(path)
    with open_cache(path, structure=False) as cache:
        require_finished(cache)
        height, width = cache.attrs.resolution
        report.problems = structure_problems(cache.h5, height, width)
        if report.problems:
            return report
        n = report.samples = require_samples(cache)
        stored = cache.checksums()
        for i in range(n):
            try:
                sample = cache.read(i)
            except (OSError, ValueError, RuntimeError) as exc:
                report.problems.append(f"sample {i}: unreadable ({exc})")
                continue
            found = [cache.checksum_problem(sample, stored[i]), *_values(sample, height, width)]
            report.problems += [f"{describe_sample(i, sample)}: {p}" for p in found if p]
    return report
