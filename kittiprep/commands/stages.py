"""The stages' subcommands: ``kittiprep project``, ``audit-occlusions``, ``cache`` and ``verify-cache``."""

from __future__ import annotations

import argparse
import contextlib
from dataclasses import dataclass, replace
from pathlib import Path

from kitbase.errors import KittiFormatError
from kitbase.options import given, option
from kittiprep.audit.config import AuditConfig
from kittiprep.cache.config import SELECTION, CacheConfig
from kittiprep.commands.common import add_config_options, add_projection_options
from kittiprep.io.layout import VELODYNE_FILTERED, VELODYNE_RAW, audit_folder, find_depth_maps
from kittiprep.lidar_maps import DEFAULT_OCCLUSION_METHOD, OCCLUSION_METHODS, ProjectionSpec
from kittiprep.project.config import ProjectConfig

PROJECTED_KINDS = {"raw": VELODYNE_RAW, "filtered": VELODYNE_FILTERED}  # --projected-kind -> folder under proj_depth


@dataclass(frozen=True)
class ProjectCommand:
    """The flags of ``kittiprep project`` that are no field of its configuration."""

    occlusion_method: str | None = option(
        None,
        name="--filter-occlusions",
        switch=DEFAULT_OCCLUSION_METHOD,
        help="drop points flagged by the annotation-free occlusion filter; writes proj_depth/velodyne_filtered",
    )
    quiet: bool = option(False, switch=True, help="no progress bar")


def run_project(args: argparse.Namespace) -> int:
    from kittiprep.project.run import run_projection

    command = ProjectCommand(**given(args, ProjectCommand))
    projection = ProjectionSpec(**given(args, ProjectionSpec), occlusion_method=command.occlusion_method)
    cfg = ProjectConfig(**given(args, ProjectConfig), projection=projection)
    summary = run_projection(cfg, progress=not command.quiet)
    print(summary.render())
    return 0


@dataclass(frozen=True)
class AuditCommand:
    """The flags of ``kittiprep audit-occlusions`` that are no field of its configuration."""

    projected_kind: str | None = option(
        None,
        choices=tuple(PROJECTED_KINDS),
        help="with --projected: audit proj_depth/velodyne_raw (raw) or velodyne_filtered (filtered: `project "
        "--filter-occlusions`' maps, with the filter their meta.json records); default: the drive's velodyne_raw, "
        "else velodyne_filtered",
    )
    quiet: bool = option(False, switch=True, help="no progress bar")


def projected_projection(spec: ProjectionSpec, drive: Path, projected: Path | None, kind: str | None):
    """``(spec, the maps' folder or None)`` the audit reads with ``--projected``: the ``kind`` asked for
    (default: the drive's ``velodyne_raw`` maps, else its ``velodyne_filtered`` ones), for filtered
    maps with the occlusion filter their ``meta.json`` records. KittiFormatError: no such maps, or
    filtered maps whose ``meta.json`` records no filter."""
    from kittiprep.io.stage_files import locate, read_meta

    if projected is None:
        if kind is not None:
            raise ValueError("--projected-kind: give --projected ROOT too (the maps to read)")
        return spec, None
    drive = Path(drive).name
    kinds = [kind] if kind else [k for k in PROJECTED_KINDS if find_depth_maps(projected, drive, PROJECTED_KINDS[k])]
    maps = locate(projected, drive, PROJECTED_KINDS[(kinds or ["raw"])[0]], "projected maps")
    if maps.folder.name != PROJECTED_KINDS["filtered"]:
        return spec, maps.folder
    recorded = read_meta(maps).get("occlusion_filter")
    if not recorded:
        expected = "(expected `kittiprep project --filter-occlusions` output)"
        raise KittiFormatError(maps.meta, f"filtered maps whose meta.json records no occlusion filter {expected}")
    window = {}
    if recorded["method"] == "window":
        window = {f"occlusion_{k}": recorded[k] for k in ("kernel", "threshold", "relative")}
    return replace(spec, occlusion_method=recorded["method"], **window), maps.folder


def run_audit(args: argparse.Namespace) -> int:
    from kittiprep.audit.report import render_summary
    from kittiprep.audit.run import run_audit
    from kittiprep.audit.summary import summarize

    command = AuditCommand(**given(args, AuditCommand))
    fields = given(args, AuditConfig)
    spec = ProjectionSpec(**given(args, ProjectionSpec))
    projection, read = projected_projection(spec, fields["drive"], fields.get("projected"), command.projected_kind)
    cfg = AuditConfig(**fields, projection=projection)
    result = run_audit(cfg, progress=not command.quiet)
    groups = summarize(result.entries)["groups"]
    print(render_summary(groups, result.frames_without_annotation, result.skipped, result.notice))
    folder = audit_folder(cfg.out, cfg.drive.name).folder
    if read is not None:
        method = projection.occlusion_method
        print(f"audited the maps of {read}" + (f" (occlusion filter {method})" if method else ""))
    print(
        f"audit: {folder} (flags image_0X/, meta.json; report.json, report.csv, summary.txt, figures/) in {result.seconds:.1f} s"
    )
    print(f"cache with these flags: kittiprep cache --source audited --flags {cfg.out} ...")
    return 0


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
        from kittiprep.cache.build import build_sharded

        cluster, client = _dask_client(command.dask, cfg.n_jobs)
        with cluster, client:
            summary = build_sharded(cfg, command.shards, progress=not command.quiet, strict=command.strict)
    print(summary.render())
    return 0


def run_verify(args: argparse.Namespace) -> int:
    from kittiprep.cache.file import verify_cache

    report = verify_cache(args.cache)
    print(report.render())
    return 0 if report.ok else 1


def register(sub: argparse._SubParsersAction) -> None:
    project = "project Velodyne scans into the rectified cameras (KITTI velodyne_raw maps)"
    audit = "measure and flag occlusion artifacts of projected raw LiDAR against annotated maps"
    cache = "build the HDF5 cache of stereo images and inverse-depth targets the trainer reads"
    for name, summary, config, command, run in (
        ("project", project, ProjectConfig, ProjectCommand, run_project),
        ("audit-occlusions", audit, AuditConfig, AuditCommand, run_audit),
        ("cache", cache, CacheConfig, CacheCommand, run_cache),
    ):
        p = sub.add_parser(name, help=summary)
        add_config_options(p, config, exclusive=(SELECTION,) if config is CacheConfig else ())
        add_projection_options(p)
        add_config_options(p, command)
        p.set_defaults(func=run)

    v = sub.add_parser("verify-cache", help="check a cache: schema, counts, shapes, values, per-sample checksums")
    v.add_argument("cache", help="the .h5 file")
    v.set_defaults(func=run_verify)
