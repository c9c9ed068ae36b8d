"""``semidepth`` command line: collects the subcommands of :mod:`semidepth.commands`."""

from __future__ import annotations

import argparse
import importlib
import sys

from semidepth import __version__
from semidepth.commands import COMMAND_MODULES


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="semidepth", description="Semi-supervised monocular depth (SemiDepth) in PyTorch.")
    parser.add_argument("--version", action="version", version=f"semidepth {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except (ValueError, FileExistsError, FileNotFoundError, NotADirectoryError) as exc:
        print(f"semidepth {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
