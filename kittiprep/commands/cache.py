"""``kittiprep cache`` and ``kittiprep verify-cache``."""

from __future__ import annotations

import argparse
import contextlib

from kitbase.console import positive_int
from kittiprep.commands.common import add_image_ext_option, add_jobs_option, add_projection_options, projection_spec


def _dask_client(address: str, workers: int):
    """A ``distributed.Client`` for ``--dask`` (``local`` starts a local cluster)."""
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise ValueError(
            "--dask needs the optional dependency dask[distributed]: pip install 'semidepth-kit[cluster]'"
        ) from None
    if address == "local":
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None)
        return contextlib.closing(cluster), Client(cluster)
    return contextlib.nullcontext(), Client(address)


def run_cache(args: argparse.Namespace) -> int:
    from kittiprep.cache.build import build_cache
    from kittiprep.cache.config import CacheConfig

    spec = projection_spec(args, args.occlusion_method if args.source == "filtered" else None)
    cfg = CacheConfig(
        raw=args.raw,
        out=args.out,
        annotated=args.annotated,
        split=args.split,
        drives=tuple(args.drives or ()),
        source=args.source,
        height=args.height,
        width=args.width,
        jobs=args.jobs,
        overwrite=args.overwrite,
        target_resize=args.target_resize,
        projection=spec,
        projected=args.projected,
        flags=tuple(args.flags or ()),
        image_ext=args.image_ext,
    )
    if args.dask is None:
        summary = build_cache(cfg, progress=not args.quiet, strict=args.strict)
    else:
        from kittiprep.cache.shards import build_sharded

        cluster, client = _dask_client(args.dask, cfg.n_jobs)
        with cluster, client:
            summary = build_sharded(cfg, args.shards, progress=not args.quiet, strict=args.strict)
    print(summary.render())
    return 0


def run_verify(args: argparse.Namespace) -> int:
    from kittiprep.cache.verify import verify_cache

    report = verify_cache(args.cache)
    print(report.render())
    return 0 if report.ok else 1


def register(sub: argparse._SubParsersAction) -> None:
    from kitbase.resize import TARGET_RESIZES
    from kittiprep.cache.config import CacheConfig
    from kittiprep.cache.source import SOURCES
    from kittiprep.lidar_maps import DEFAULT_OCCLUSION_METHOD, OCCLUSION_METHODS

    p = sub.add_parser(
        "cache", help="build the HDF5 cache of stereo images and inverse-depth targets the trainer reads"
    )
    p.add_argument(
        "--raw", required=True, help="KITTI raw root (RAW/<date>/<date>_drive_<NNNN>_sync, calibration in RAW/<date>)"
    )
    p.add_argument("--out", required=True, help="cache file to write, e.g. data.h5 (its folder is created if missing)")
    p.add_argument(
        "--annotated",
        help="annotated maps' root ({train,val}/<drive>/proj_depth/groundtruth); needed by --source annotated and audited",
    )
    g = p.add_mutually_exclusive_group()
    g.add_argument(
        "--split", help="split file: monodepth2 lines '<date>/<drive> <frame> <l|r>' or SemiDepth's 4-column lists"
    )
    g.add_argument(
        "--drives",
        nargs="+",
        metavar="DRIVE",
        help="drive names (2011_09_26_drive_0001_sync); default: all under --raw",
    )
    p.add_argument(
        "--source",
        choices=SOURCES,
        default=CacheConfig.source,
        help="targets: KITTI's annotated maps, projected raw LiDAR, raw minus the occlusion filter's points, "
        f"or raw minus the audit's 'farther' pixels (the annotated frames); default: {CacheConfig.source}",
    )
    p.add_argument(
        "--projected",
        metavar="ROOT",
        help="read the LiDAR maps from ROOT/[train|val/]<drive>/proj_depth/velodyne_raw (`kittiprep project` output or "
        "KITTI's data_depth_velodyne) instead of projecting the scans",
    )
    p.add_argument(
        "--flags",
        nargs="+",
        metavar="ROOT",
        help="--source audited: `audit-occlusions` outputs with <drive>/proj_depth/occlusion_flags (default: audit on the fly)",
    )
    p.add_argument(
        "--occlusion-method",
        choices=OCCLUSION_METHODS,
        default=DEFAULT_OCCLUSION_METHOD,
        help="filter of --source filtered: rays against the scan's surface (default, as `project --filter-occlusions`) or the map-only window",
    )
    p.add_argument(
        "--height",
        type=positive_int,
        default=CacheConfig.height,
        help=f"cache height in pixels (default {CacheConfig.height})",
    )
    p.add_argument(
        "--width",
        type=positive_int,
        default=CacheConfig.width,
        help=f"cache width in pixels (default {CacheConfig.width})",
    )
    p.add_argument(
        "--target-resize",
        choices=TARGET_RESIZES,
        default=CacheConfig.target_resize,
        help="sparse maps to cache size: keep every point, nearest per pixel (zbuffer), or nearest-neighbour "
        f"sampling as the released SemiDepth code (nearest: the source's density); default: {CacheConfig.target_resize}",
    )
    add_jobs_option(p, CacheConfig.jobs)
    add_image_ext_option(p)
    add_projection_options(p, filter_option=False)
    p.add_argument("--overwrite", action="store_true", help="replace an existing cache")
    p.add_argument(
        "--dask",
        metavar="SCHEDULER",
        help="build one shard per drive on a Dask cluster (address, or 'local') and join them",
    )
    p.add_argument(
        "--shards", help="shard folder for --dask (default: <out>.shards beside the output; must be shared storage)"
    )
    p.add_argument(
        "--strict",
        action="store_true",
        help="a selected frame without its inputs (a split line naming a missing frame) is an error; by default it "
        "is skipped, counted on the first line and listed in the file's 'missing' attribute",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run_cache)

    v = sub.add_parser("verify-cache", help="check a cache: schema, counts, shapes, values, per-sample checksums")
    v.add_argument("cache", help="the .h5 file")
    v.set_defaults(func=run_verify)
