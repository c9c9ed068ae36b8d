"""Option groups shared by the subcommands, and the projection spec they build."""

from __future__ import annotations

import argparse


def add_projection_options(p: argparse.ArgumentParser, filter_option: bool) -> None:
    """The options of :class:`kittiprep.lidar_maps.ProjectionSpec` (motion compensation, velocity model)."""
    from kittiprep.geometry.sweep import DEFAULT_VELOCITY_MODEL, VELOCITY_MODELS

    g = p.add_mutually_exclusive_group()
    g.add_argument(
        "--deskew",
        dest="deskew",
        action="store_true",
        default=None,
        help="motion-compensate the scans (default where OXTS exists; with --projected: as the maps' meta.json says)",
    )
    g.add_argument("--no-deskew", dest="deskew", action="store_false")
    p.add_argument(
        "--velocity-model",
        choices=VELOCITY_MODELS,
        default=DEFAULT_VELOCITY_MODEL,
        help="forward: OXTS vf + yaw rate (default, best on the official maps); full: also vl, vu",
    )
    if filter_option:
        p.add_argument(
            "--filter-occlusions",
            action="store_true",
            help="drop points flagged by the annotation-free occlusion filter; writes proj_depth/velodyne_filtered",
        )


def projection_spec(args: argparse.Namespace, occlusion_method: str | None = None):
    """The :class:`~kittiprep.lidar_maps.ProjectionSpec` the options describe."""
    from kittiprep.lidar_maps import ProjectionSpec

    return ProjectionSpec(deskew=args.deskew, velocity_model=args.velocity_model, occlusion_method=occlusion_method)


def add_image_ext_option(p: argparse.ArgumentParser) -> None:
    """``--image-ext``: the drives' images, found per drive unless forced."""
    from kittiprep.io.layout import AUTO, IMAGE_EXTS

    p.add_argument(
        "--image-ext",
        choices=[*IMAGE_EXTS, AUTO],
        default=AUTO,
        help="images are .png (raw release) or .jpg (converted, as monodepth2 does); default: found per drive",
    )


def add_jobs_option(p: argparse.ArgumentParser, default: int) -> None:
    """``--jobs``: worker processes, ``default`` the command's configuration's."""
    p.add_argument("--jobs", type=int, default=default, help=f"worker processes (0 = all cores; default {default})")


def add_cams_option(p: argparse.ArgumentParser, default: tuple[int, ...], what: str) -> None:
    """``--cams``: the cameras ``what`` names, ``default`` the command's configuration's."""
    p.add_argument(
        "--cams", type=int, nargs="+", default=list(default), help=f"{what} (default {' '.join(map(str, default))})"
    )
