"""One module per ``semidepth`` subcommand; its ``register(subparsers)`` adds the parser and sets
``func``, the handler that builds the typed configuration from the arguments and returns the exit code.
``evaluate``, ``predict`` and ``export-gt`` list their flags in ``HELP_ORDER`` (:func:`add_in_order`)."""

from __future__ import annotations

import argparse
from typing import Any

from kitbase.options import add_options, flags

# Order shown in ``semidepth --help``.
COMMAND_MODULES = (
    "semidepth.commands.train",
    "semidepth.commands.evaluate",
    "semidepth.commands.export_gt",
    "semidepth.commands.predict",
)


def add_in_order(
    parser: argparse.ArgumentParser, order: tuple[tuple[type, tuple[str, ...]], ...], groups: dict | None = None
) -> dict[str, Any]:
    """Add the flags of ``order``'s ``(option class, fields)`` to ``parser`` in that order;
    ValueError for a field of ``order`` that is not an option field of its class."""
    for cls, names in order:
        for name in names:
            if name not in flags(cls):
                raise ValueError(f"{cls.__name__}: expected one of its option fields {tuple(flags(cls))}, got {name!r}")
            groups = add_options(parser, cls, groups, only=[name])
    return groups
