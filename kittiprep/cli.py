"""``kittiprep`` command line: collects the subcommands of :mod:`kittiprep.commands`."""

from __future__ import annotations

import argparse
import importlib
import sys

from kittiprep import __version__
from kittiprep.commands import COMMAND_MODULES
from kitbase.errors import DiskFullError, KittiFormatError
from kitbase.interrupts import exit_status, interrupted_line, signal_of, terminate_raises


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="kittiprep", description="Prepare KITTI-style stereo + LiDAR data.")
    parser.add_argument("--version", action="version", version=f"kittiprep {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


INTERRUPTED = "finished outputs are complete, nothing partial looks finished; rerun the same command to go on"


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        with terminate_raises():
            return args.func(args)
    except (KittiFormatError, ValueError, FileExistsError, FileNotFoundError, NotADirectoryError, DiskFullError) as exc:
        print(f"kittiprep {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as exc:  # Ctrl-C, or SIGTERM (kitbase.interrupts): clean-up has run
        print(interrupted_line(f"kittiprep {args.command}", exc, INTERRUPTED), file=sys.stderr)
        return exit_status(signal_of(exc))


if __name__ == "__main__":
    sys.exit(main())
