"""Caches that outgrow one machine: one shard cache per drive, built by Dask workers (joblib's
Dask backend; the shard folder must be shared storage), joined into one file whose images and
targets are virtual datasets over the shards (relative paths) and whose small tables are
copies; every dataset reads exactly as in a single-machine build of the same plan.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from dataclasses import replace
from pathlib import Path

import h5py
import numpy as np
from joblib import Parallel, delayed, parallel_config

from kitbase.atomic import atomic_path
from kitbase.errors import KittiFormatError
from kittiprep.cache.build import CacheSummary, prepare, root_attributes, summarise, write_plan
from kittiprep.cache.config import CacheConfig
from kittiprep.cache.file import create_file, open_cache
from kittiprep.cache.plan import BuildPlan
from kittiprep.cache.schema import CHECKSUM, SPARSE_DTYPES, VIEWS, per_sample_fields, sparse_names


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
