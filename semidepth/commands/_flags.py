"""The flags of ``evaluate``, ``predict`` and ``export-gt`` in each command's ``HELP_ORDER``."""

from __future__ import annotations

import argparse
from typing import Any

from kitbase.options import add_options, flags


def add_in_order(
    parser: argparse.ArgumentParser, order: tuple[tuple[type, tuple[str, ...]], ...], groups: dict | None = None
) -> dict[str, Any]:
    """Add the flags of ``order``'s ``(option class, fields)`` to ``parser`` in that order;
    ValueError for a field of ``order`` that is not an option field of its class."""
    groups = {} if groups is None else groups
    for cls, names in order:
        for name in names:
            if name not in flags(cls):
                raise ValueError(f"{cls.__name__}: expected one of its option fields {tuple(flags(cls))}, got {name!r}")
            add_options(parser, cls, groups, skip=[k for k in flags(cls) if k != name])
    return groups
