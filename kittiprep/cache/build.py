"""``kittiprep cache``: plan, compute samples in parallel, write them in order.

The parent writes the workers' chunks in sample order (:class:`~kittiprep.cache.writer.CacheWriter`),
so the same inputs give the same bytes whatever the job count, and a killed build resumes.

Caches that outgrow one machine (:func:`build_sharded`): one shard cache per drive, built by Dask workers
(joblib's Dask backend; the shard folder must be shared storage), joined into one file whose images and
targets are virtual datasets over the shards (relative paths) and whose small tables are copies; every
dataset reads exactly as in a single-machine build of the same plan.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import time
from dataclasses import dataclass, field, replace
from functools import partial
from pathlib import Path

import h5py
import numpy as np
from joblib import Parallel, delayed, parallel_config

from kitbase.atomic import atomic_path
from kitbase.errors import DiskFullError, KittiFormatError, is_disk_full
from kitbase.resize import IMAGE_RULE, INTRINSICS_RULE, RESIZE_RULES, TARGET_RULE
from kitbase.run_lock import lock_path_for, run_lock
from kittiprep import __version__
from kittiprep.cache.config import CacheConfig
from kittiprep.cache.file import create_file, open_cache
from kittiprep.cache.plan import BuildPlan, make_plan, make_samples
from kittiprep.cache.schema import CHECKSUM, SCHEMA_VERSION, SPARSE_DTYPES, VIEWS, per_sample_fields, sparse_names
from kittiprep.cache.writer import CacheWriter
from kittiprep.raw_drive import render_missing
from kittiprep.stage_runner import after_prefix, run_chunks

CHUNK = 4  # samples per worker task: ~4 MB of payload


@dataclass
class CacheSummary:
    """What a build did."""

    out: Path
    samples: int
    resumed_from: int
    missing: dict[str, str] = field(default_factory=dict)  # frame key -> the input it lacks
    selection: dict = field(default_factory=dict)
    seconds: float = 0.0
    bytes: int = 0
    notices: list[str] = field(default_factory=list)  # "<drive>: <notice>" (no usable OXTS)

    def render(self) -> str:
        built = self.samples - self.resumed_from
        fps = built / self.seconds if self.seconds > 0 else 0.0
        lines = [
            f"cache: {self.out}: {self.samples} frames cached, {len(self.missing)} selected frames skipped"
            + (" (listed below; --strict refuses any skip)" if self.missing else ""),
            f"  samples {self.samples}"
            + (f" ({self.resumed_from} kept from an interrupted build)" if self.resumed_from else ""),
            f"  selection: {json.dumps(self.selection)}",
            f"  frames without targets: {len(self.missing)}"
            + (f" ({render_missing(self.missing.items())})" if self.missing else ""),
            *(f"    {k}: {r}" for k, r in list(self.missing.items())[:10]),
        ]
        if len(self.missing) > 10:
            lines.append(f"    ... and {len(self.missing) - 10} more (all listed in the file's 'missing' attribute)")
        per = self.bytes / self.samples if self.samples else 0
        lines.append(f"  size: {self.bytes / 2**20:.1f} MiB ({per / 2**20:.3f} MiB per sample)")
        lines.append(f"  time: {self.seconds:.1f} s ({fps:.1f} samples/s)")
        lines += [f"  notice: {n}" for n in self.notices]
        return "\n".join(lines)


def root_attributes(cfg: CacheConfig, plan: BuildPlan) -> dict:
    split = plan.selection.get("split") or f"drives: {plan.selection.get('drives')}"
    deskew = {d: c.lidar.spec.deskew for d, c in sorted(plan.drives.items()) if c.lidar is not None}
    upstream = {d: c.upstream for d, c in sorted(plan.drives.items()) if c.upstream}
    return {
        "schema_version": SCHEMA_VERSION,
        "package_version": __version__,
        "created_by": "kittiprep cache",
        "source": cfg.source.name,
        "height": cfg.height,
        "width": cfg.width,
        "split": split,
        "config": json.dumps(cfg.resolved(), sort_keys=True),
        "selection": json.dumps(plan.selection, sort_keys=True),
        "missing": json.dumps(plan.missing),
        "image_ext": json.dumps(plan.image_ext, sort_keys=True),
        "n_missing": len(plan.missing),
        "deskew": json.dumps(deskew, sort_keys=True),
        "upstream": json.dumps(upstream, sort_keys=True),
        "target_resize": cfg.target_resize,
        "resize_rule": RESIZE_RULES[cfg.target_resize],
        "image_rule": IMAGE_RULE,
        "intrinsics_rule": INTRINSICS_RULE,
        "target_rule": TARGET_RULE,
    }


def write_plan(cfg: CacheConfig, plan: BuildPlan, out: Path, jobs: int, progress: bool = True) -> CacheSummary:
    """Write the samples of ``plan`` to ``out`` under ``<out>.lock``, resuming a matching ``out.partial``.
    Bad input (KittiFormatError, ValueError) removes the temporary file; any other interruption,
    a full disk (DiskFullError) included, keeps it for a rerun."""
    with run_lock(lock_path_for(out), out):
        try:
            return _write_locked(cfg, plan, out, jobs, progress)
        except OSError as exc:
            if is_disk_full(exc):
                raise DiskFullError(out) from None
            raise


def _write_locked(cfg: CacheConfig, plan: BuildPlan, out: Path, jobs: int, progress: bool) -> CacheSummary:
    t0 = time.perf_counter()
    writer = CacheWriter(out, cfg.height, cfg.width, plan.key, root_attributes(cfg, plan))
    todo = [(s, plan.drives[s.ref.drive]) for s in after_prefix(plan.samples, writer.done)]  # its drives only
    runs = {"chunk": CHUNK, "jobs": jobs, "desc": "cache", "progress": progress, "ordered": True, "done": writer.done}
    try:
        with run_chunks(partial(_make_chunk, cfg), todo, **runs) as results:
            for payloads in results:
                writer.append(payloads)
        writer.commit({"n_samples": writer.done})
    except (KittiFormatError, ValueError):
        writer.abort()
        raise
    finally:
        # closing a file on a full disk fails too: the first error is the one to report
        with contextlib.suppress(OSError):
            writer.close()
    return summarise(plan, out, writer.done, writer.resumed_from, t0, out.stat().st_size)


def summarise(plan: BuildPlan, out: Path, samples: int, resumed_from: int, t0: float, size: int) -> CacheSummary:
    """A finished build's summary (``t0``: its ``time.perf_counter()`` at the start)."""
    seconds = time.perf_counter() - t0
    drives = sorted(plan.drives.items())
    notices = [
        f"{d}: {c.lidar.inputs.notice}" for d, c in drives if c.lidar and c.lidar.inputs and c.lidar.inputs.notice
    ]
    return CacheSummary(out, samples, resumed_from, dict(plan.missing), plan.selection, seconds, size, notices)


def _make_chunk(cfg: CacheConfig, chunk: list[tuple]) -> list:
    return make_samples([s for s, _ in chunk], {s.ref.drive: c for s, c in chunk}, cfg)


def build_cache(cfg: CacheConfig, progress: bool = True, strict: bool = False) -> CacheSummary:
    """Build the cache ``cfg`` describes; a frame without its inputs is skipped and listed (with
    ``strict``, refused before anything is written). FileExistsError: exists, no ``overwrite``."""
    return write_plan(cfg, prepare(cfg, strict), cfg.out, cfg.n_jobs, progress)


def prepare(cfg: CacheConfig, strict: bool) -> BuildPlan:
    """The plan, the output checked and its folder created; with ``strict`` a skipped frame is an error."""
    out = cfg.out
    if out.is_dir():
        raise KittiFormatError(out, "output path is a folder; expected a file name such as data.h5")
    if out.exists() and not cfg.overwrite:
        raise FileExistsError(f"{out}: cache already exists (use --overwrite to replace it)")
    plan = make_plan(cfg)
    if strict and plan.missing:
        key, reason = next(iter(plan.missing.items()))
        raise KittiFormatError(
            cfg.split or cfg.raw,
            f"{len(plan.missing)} of its {len(plan.missing) + len(plan.samples)} "
            f"selected frames would be skipped (the first: {key}, {reason}); "
            "--strict refuses any skip",
        )
    cfg.out.parent.mkdir(parents=True, exist_ok=True)
    return plan


def shard_plans(plan: BuildPlan) -> dict[str, BuildPlan]:
    """The plan split by drive (first-appearance order; plan order within a drive)."""
    out: dict[str, BuildPlan] = {}
    for drive in dict.fromkeys(s.ref.drive for s in plan.samples):
        samples = tuple(s for s in plan.samples if s.ref.drive == drive)
        key = hashlib.sha256(f"{plan.key}/{drive}".encode()).hexdigest()
        drives, exts = {drive: plan.drives[drive]}, {drive: plan.image_ext[drive]}
        out[drive] = replace(plan, samples=samples, drives=drives, missing={}, key=key, image_ext=exts)
    return out


def build_shard(cfg: CacheConfig, plan: BuildPlan, path: Path) -> int:
    """Build (or keep, when finished with the same plan) one drive's shard, on a worker."""
    try:
        with open_cache(path, structure=False) as cache:
            finished = cache.attrs.complete and cache.attrs.build_key == plan.key
    except (KittiFormatError, OSError):
        finished = False
    if not finished:
        write_plan(replace(cfg, out=path, jobs=1), plan, path, jobs=1, progress=False)
    return len(plan.samples)


def _runs(plan: BuildPlan, shards: dict[str, BuildPlan]) -> list[tuple[str, int, int, int]]:
    """``(drive, first shard sample, count, first joined sample)`` of each run of consecutive samples."""
    position = {drive: {s.ref: j for j, s in enumerate(sub.samples)} for drive, sub in shards.items()}
    runs: list[list] = []
    for i, s in enumerate(plan.samples):
        j = position[s.ref.drive][s.ref]
        if runs and runs[-1][0] == s.ref.drive and runs[-1][1] + runs[-1][2] == j:
            runs[-1][2] += 1
        else:
            runs.append([s.ref.drive, j, 1, i])
    return [tuple(r) for r in runs]


def _virtual(f: h5py.Group, name: str, shape: tuple, dtype, pieces: list[tuple[str, tuple, slice, slice]]) -> None:
    if shape[0] == 0:
        f.create_dataset(name, shape=shape, dtype=dtype, maxshape=(None, *shape[1:]))
        return
    layout = h5py.VirtualLayout(shape=shape, dtype=dtype)
    for source, source_shape, src, dst in pieces:
        if src.stop > src.start:
            layout[dst] = h5py.VirtualSource(source, name, shape=source_shape)[src]
    f.create_virtual_dataset(name, layout, fillvalue=0)


def join_shards(cfg: CacheConfig, plan: BuildPlan, paths: dict[str, Path], out: Path) -> None:
    """Write ``out``: one logical cache over the shards, in ``plan`` order (atomic rename)."""
    shards = shard_plans(plan)
    runs = _runs(plan, shards)
    rel = {d: os.path.relpath(p, out.parent) for d, p in paths.items()}
    handles = {d: open_cache(p, structure=False).h5 for d, p in paths.items()}
    try:
        n = len(plan.samples)
        with atomic_path(out) as tmp, create_file(tmp) as f:
            f.attrs.update(root_attributes(cfg, plan))
            f.attrs["shards"] = json.dumps([rel[d] for d in shards])
            for fld in per_sample_fields(cfg.height, cfg.width):
                if fld.name in ("left", "right"):
                    pieces = [
                        (rel[d], handles[d][fld.name].shape, slice(j, j + k), slice(i, i + k)) for d, j, k, i in runs
                    ]
                    _virtual(f, fld.name, (n, *fld.shape), fld.dtype, pieces)
                else:
                    fld.create(f, np.concatenate([handles[d][fld.name][j : j + k] for d, j, k, _ in runs]))
            checksums = np.concatenate([handles[d][CHECKSUM][j : j + k] for d, j, k, _ in runs])
            f.create_dataset(CHECKSUM, data=checksums, track_times=False)
            for view in VIEWS:
                index, rho, offsets = sparse_names(view)
                shard_off = {d: h[offsets][:] for d, h in handles.items()}
                pieces, lengths, start = [], [], 0
                for d, j, k, _ in runs:
                    a, b = int(shard_off[d][j]), int(shard_off[d][j + k])
                    pieces.append((d, slice(a, b), slice(start, start + b - a)))
                    lengths.append(np.diff(shard_off[d][j : j + k + 1]))
                    start += b - a
                for name in (index, rho):
                    sources = [(rel[d], handles[d][name].shape, s, t) for d, s, t in pieces]
                    _virtual(f, name, (start,), SPARSE_DTYPES[name], sources)
                data = np.concatenate([[0], np.cumsum(np.concatenate(lengths))]).astype(np.int64)
                f.create_dataset(offsets, data=data, track_times=False)
            f.attrs["n_samples"] = n
            f.attrs["samples_done"] = n
            f.attrs["complete"] = True
    finally:
        for h in handles.values():
            h.close()


def build_sharded(
    cfg: CacheConfig, shard_dir: Path | None = None, progress: bool = True, strict: bool = False
) -> CacheSummary:
    """Build one shard per drive on the caller's ``distributed.Client``, whose workers see ``shard_dir``
    (default ``<out without suffix>.shards/``), then join them into ``cfg.out``; raises as ``build_cache``."""
    t0 = time.perf_counter()
    plan = prepare(cfg, strict)
    shard_dir = Path(shard_dir) if shard_dir is not None else cfg.out.with_suffix(".shards")
    shard_dir.mkdir(exist_ok=True)
    shards = shard_plans(plan)
    paths = {d: shard_dir / f"{d}.h5" for d in shards}
    with parallel_config(backend="dask"):
        Parallel(n_jobs=-1, verbose=5 if progress else 0)(
            delayed(build_shard)(cfg, sub, paths[d]) for d, sub in shards.items()
        )
    join_shards(cfg, plan, paths, cfg.out)
    size = cfg.out.stat().st_size + sum(p.stat().st_size for p in paths.values())
    return summarise(plan, cfg.out, len(plan.samples), 0, t0, size)
