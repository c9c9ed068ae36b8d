"""``kittiprep project``."""

from __future__ import annotations

import argparse
from dataclasses import dataclass

from kitbase.options import given, option
from kittiprep.commands.common import add_config_options, add_projection_options
from kittiprep.lidar_maps import DEFAULT_OCCLUSION_METHOD, ProjectionSpec
from kittiprep.project.config import ProjectConfig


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


def run(args: argparse.Namespace) -> int:
    from kittiprep.project.run import run_projection

    command = ProjectCommand(**given(args, ProjectCommand))
    projection = ProjectionSpec(**given(args, ProjectionSpec), occlusion_method=command.occlusion_method)
    cfg = ProjectConfig(**given(args, ProjectConfig), projection=projection)
    summary = run_projection(cfg, progress=not command.quiet)
    print(summary.render())
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("project", help="project Velodyne scans into the rectified cameras (KITTI velodyne_raw maps)")
    add_config_options(p, ProjectConfig)
    add_projection_options(p)
    add_config_options(p, ProjectCommand)
    p.set_defaults(func=run)
