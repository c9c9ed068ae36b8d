"""What ``evaluate``, ``predict`` and ``export-gt`` add to :mod:`kitbase.options`: their flags
listed in a given order (each command's ``HELP_ORDER``, every option field once), and required flags."""

from __future__ import annotations

import argparse
from typing import Any

from kitbase.options import add_options, flag_name, flags


def add_in_order(
    parser: argparse.ArgumentParser, order: tuple[tuple[type, tuple[str, ...]], ...], groups: dict | None = None
) -> dict[str, Any]:
    """Add the flags of ``order``'s ``(option class, fields)`` to ``parser`` in that order.

    Raises:
        ValueError: a field of ``order`` that is not an option field of its class.
    """
    groups = {} if groups is None else groups
    for cls, names in order:
        for name in names:
            if name not in flags(cls):
                raise ValueError(f"{cls.__name__}: expected one of its option fields {tuple(flags(cls))}, got {name!r}")
            add_options(parser, cls, groups, skip=[k for k in flags(cls) if k != name])
    return groups


def required(parser: argparse.ArgumentParser, cls: type, *names: str) -> None:
    """Mark the flags of ``cls``'s fields ``names`` required (``add_options`` adds every flag as
    optional; argparse then names a missing one in its usage error)."""
    wanted = {flag_name(cls, n) for n in names}
    for action in parser._actions:
        if wanted & set(action.option_strings):
            action.required = True
