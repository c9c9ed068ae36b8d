"""``kittiprep verify-cache``: check a cache file against its schema and its checksums.

Checks, in order: schema version and root attributes; every dataset present with the
dtype and shape the schema gives at the file's resolution, and all of one sample count;
virtual datasets' source files present; sparse offsets consistent; then for each
sample: readable, its checksum (written at build time) matches, no NaN/inf, values in
range (rho in (0, 1/min_depth], pixel indices ascending and inside H x W, bf and focal
lengths positive, original size positive). Each problem names the sample and its frame.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np

from kittiprep.cache.schema import (CHECKSUM, SPARSE_DTYPES, SPARSE_FIELDS, VIEWS, SampleReader, open_cache, per_sample_fields,
                                    sample_checksum, sparse_names)
from kitbase.errors import KittiFormatError
from kittiprep.geometry.projection import MIN_DEPTH  # the home of the value (cache.config re-exports it, with open3d behind it)

REQUIRED_ATTRS = ("schema_version", "package_version", "source", "height", "width", "split", "config", "n_samples")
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


def _structure(f: h5py.File, height: int, width: int) -> list[str]:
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
            problems.append(f"dataset {name!r}: expected (N, {', '.join(map(str, shape))}) {dtype}, got {ds.shape} {ds.dtype}")
        counts[name] = ds.shape[0]
    for view in VIEWS:
        index, rho, offsets = sparse_names(view)
        for name in (index, rho, offsets):
            if name not in f:
                problems.append(f"dataset {name!r} is missing")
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
        problems.append(f"attribute n_samples = {int(f.attrs['n_samples'])}, but the file holds {counts.get('left')} samples")
    for name in ("left", "right", *SPARSE_FIELDS):
        if name in f and f[name].is_virtual:
            for src in f[name].virtual_sources():
                source = Path(src.file_name)
                source = source if source.is_absolute() else Path(f.filename).parent / source
                if src.file_name != "." and not source.is_file():
                    problems.append(f"dataset {name!r}: virtual source file {src.file_name} is missing")
    return problems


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
    for name in ("K_left", "K_right"):
        K = np.asarray(sample[name])
        if not (K[0, 0] > 0 and K[1, 1] > 0):
            problems.append(f"{name}: focal lengths must be positive")
    if np.any(np.asarray(sample["original_size"]) <= 0):
        problems.append(f"original size {sample['original_size']} is not positive")
    return problems


def _require_finished(f: h5py.File, path: Path) -> None:
    if not f.attrs.get("complete", False):
        raise KittiFormatError(path, "the build that wrote this cache did not finish (complete=False); "
                                     "rebuild it with `kittiprep cache`")


def check_at_open(f: h5py.File, path: str | Path) -> int:
    """What :func:`verify_cache` checks without reading the samples: a finished build, the
    root attributes, every dataset with its dtype and shape, one sample count, the sparse
    offsets, virtual sources present, at least one sample. For readers (the trainer,
    ``semidepth evaluate --cache``), on a file :func:`~kittiprep.cache.schema.open_cache`
    opened (schema version checked).

    Returns:
        The number of samples.

    Raises:
        KittiFormatError: the first problem found (one line; ``kittiprep verify-cache`` lists all).
    """
    path = Path(path)
    _require_finished(f, path)
    problems = _structure(f, int(f.attrs.get("height", 0)), int(f.attrs.get("width", 0)))
    if problems:
        more = f" (and {len(problems) - 1} more problems: run `kittiprep verify-cache {path}`)" if len(problems) > 1 else ""
        raise KittiFormatError(path, problems[0] + more)
    n = len(f["left"])
    if n == 0:
        raise KittiFormatError(path, "the cache holds no samples")
    return n


def describe_sample(i: int, sample: dict) -> str:
    """``sample I (DATE/DRIVE frame F)``."""
    return f"sample {i} ({sample['frame_id/date']}/{sample['frame_id/drive']} frame {sample['frame_id/frame']})"


def checksum_problem(sample: dict, stored: bytes, height: int, width: int) -> str | None:
    """None when ``sample`` (from :class:`~kittiprep.cache.schema.SampleReader`) matches its
    build-time checksum ``stored``, else the problem."""
    if sample_checksum(sample, height, width).encode() != stored:
        return "checksum mismatch (data changed since the build)"
    return None


def read_checked(reader: SampleReader, stored: np.ndarray, i: int, path: str | Path) -> dict:
    """Sample ``i`` read whole, after checking it against its build-time checksum ``stored[i]``
    (the readers' ``--verify``).

    Raises:
        KittiFormatError: it does not match (names the sample and its frame).
    """
    sample = reader.read(i)
    bad = checksum_problem(sample, stored[i], reader.height, reader.width)
    if bad:
        raise KittiFormatError(path, f"{describe_sample(i, sample)}: {bad}; `kittiprep verify-cache {path}` lists every problem")
    return sample


def verify_cache(path: str | Path) -> VerifyReport:
    """Verify a cache file.

    Raises:
        KittiFormatError: the file is missing, not HDF5, or of another schema version; its
            build did not finish (``complete`` is not true); it holds no samples.
    """
    path = Path(path)
    report = VerifyReport(path)
    with open_cache(path) as f:
        _require_finished(f, path)
        height, width = int(f.attrs.get("height", 0)), int(f.attrs.get("width", 0))
        report.problems = _structure(f, height, width)
        if report.problems:
            return report
        reader = SampleReader(f)
        if reader.n == 0:
            raise KittiFormatError(path, "the cache holds no samples")
        report.samples = reader.n
        stored = f[CHECKSUM][:]
        for i in range(reader.n):
            try:
                sample = reader.read(i)
            except (OSError, ValueError, RuntimeError) as exc:
                report.problems.append(f"sample {i}: unreadable ({exc})")
                continue
            where = describe_sample(i, sample)
            bad = checksum_problem(sample, stored[i], height, width)
            if bad:
                report.problems.append(f"{where}: {bad}")
            report.problems += [f"{where}: {p}" for p in _values(sample, height, width)]
    return report
