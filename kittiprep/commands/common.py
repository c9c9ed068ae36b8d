"""Options shared by the subcommands, and the two rules their flags follow beyond :mod:`kitbase.options`.

A command's flags are the option fields of its configuration, of the
:class:`~kittiprep.lidar_maps.ProjectionSpec` in it, and of a small dataclass of the other flags
(``--quiet``, ...): a field without a default is a required flag, and the groups the command
names are mutually exclusive.
"""

from __future__ import annotations

import argparse

from kitbase.options import add_options


def add_config_options(p: argparse.ArgumentParser, cls: type, exclusive: tuple[str, ...] = ()) -> None:
    """Add the flags of ``cls``'s option fields (required without a default); the flags of each group
    titled in ``exclusive`` (a field's ``group``) exclude each other."""
    add_options(p, cls, {title: p.add_mutually_exclusive_group() for title in exclusive})


def add_projection_options(p: argparse.ArgumentParser) -> None:
    """The flags of :class:`~kittiprep.lidar_maps.ProjectionSpec`, and ``--no-deskew`` against ``--deskew``."""
    from kittiprep.lidar_maps import ProjectionSpec

    deskew = p.add_mutually_exclusive_group()
    add_options(p, ProjectionSpec, {"deskew": deskew}, skip=("velocity_model",))
    deskew.add_argument("--no-deskew", dest="deskew", action="store_const", const=False, default=argparse.SUPPRESS)
    add_options(p, ProjectionSpec, skip=("deskew",))  # after --no-deskew: usage shows [--deskew | --no-deskew]
