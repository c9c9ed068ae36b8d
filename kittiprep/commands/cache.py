"""``kittiprep cache`` and ``kittiprep verify-cache``."""

from __future__ import annotations

import argparse
import contextlib
from dataclasses import dataclass
from pathlib import Path

from kitbase.options import given, option
from kittiprep.cache.config import SELECTION, CacheConfig
from kittiprep.commands.common import add_config_options, add_projection_options
from kittiprep.lidar_maps import OCCLUSION_METHODS, ProjectionSpec


def _dask_client(address: str, workers: int):
    """A ``distributed.Client`` for ``--dask`` (``local`` starts a local cluster)."""
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        missing = "--dask needs the optional dependency dask[distributed]: pip install 'semidepth-kit[cluster]'"
        raise ValueError(missing) from None
    if address == "local":
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None)
        return contextlib.closing(cluster), Client(cluster)
    return contextlib.nullcontext(), Client(address)


@dataclass(frozen=True)
class CacheCommand:
    """The flags of ``kittiprep cache`` that are no field of its configuration: the filtered
    source's filter (``projection.occlusion_method``), where the build runs, what it tolerates and prints."""

    occlusion_method: str | None = option(
        None,
        choices=OCCLUSION_METHODS,
        help="filter of --source filtered: rays against the scan's surface (default, as `project "
        "--filter-occlusions`) or the map-only window",
    )
    dask: str | None = option(
        None,
        metavar="SCHEDULER",
        help="build one shard per drive on a Dask cluster (address, or 'local') and join them",
    )
    shards: Path | None = option(
        None, help="shard folder for --dask (default: <out>.shards beside the output; must be shared storage)"
    )
    strict: bool = option(
        False,
        switch=True,
        help="a selected frame without its inputs (a split line naming a missing frame) is an error; by default it "
        "is skipped, counted on the first line and listed in the file's 'missing' attribute",
    )
    quiet: bool = option(False, switch=True, help="no progress bar")


def run_cache(args: argparse.Namespace) -> int:
    from kittiprep.cache.build import build_cache

    command = CacheCommand(**given(args, CacheCommand))
    fields = given(args, CacheConfig)
    filtered = fields.get("source", CacheConfig.source) == "filtered"  # --occlusion-method: the filtered source's only
    method = command.occlusion_method if filtered else None
    projection = ProjectionSpec(**given(args, ProjectionSpec), occlusion_method=method)
    cfg = CacheConfig(**fields, projection=projection)
    if command.dask is None:
        summary = build_cache(cfg, progress=not command.quiet, strict=command.strict)
    else:
        from kittiprep.cache.shards import build_sharded

        cluster, client = _dask_client(command.dask, cfg.n_jobs)
        with cluster, client:
            summary = build_sharded(cfg, command.shards, progress=not command.quiet, strict=command.strict)
    print(summary.render())
    return 0


def run_verify(args: argparse.Namespace) -> int:
    from kittiprep.cache.verify import verify_cache

    report = verify_cache(args.cache)
    print(report.render())
    return 0 if report.ok else 1


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "cache", help="build the HDF5 cache of stereo images and inverse-depth targets the trainer reads"
    )
    add_config_options(p, CacheConfig, exclusive=(SELECTION,))
    add_projection_options(p)
    add_config_options(p, CacheCommand)
    p.set_defaults(func=run_cache)

    v = sub.add_parser("verify-cache", help="check a cache: schema, counts, shapes, values, per-sample checksums")
    v.add_argument("cache", help="the .h5 file")
    v.set_defaults(func=run_verify)
