"""``semidepth`` command line: collects the subcommands of :mod:`semidepth.commands`."""

from __future__ import annotations

import argparse
import importlib
import sys

from kittiprep.interrupts import exit_status, interrupted_line, signal_of, terminate_raises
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
        with terminate_raises():  # SIGTERM unwinds like Ctrl-C (train checkpoints on both: semidepth.train.interrupt)
            return args.func(args)
    except (ValueError, FileExistsError, FileNotFoundError, NotADirectoryError) as exc:
        print(f"semidepth {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as exc:
        print(interrupted_line(f"semidepth {args.command}", exc, "the files written so far are complete"), file=sys.stderr)
        return exit_status(signal_of(exc))


if __name__ == "__main__":
    sys.exit(main())
