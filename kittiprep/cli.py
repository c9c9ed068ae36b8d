"""``kittiprep`` command line: collects the subcommands of :mod:`kittiprep.commands`."""

from __future__ import annotations

import argparse
import importlib
import sys

from kitbase.console import BAD_INPUT, USER_ERRORS, error_line, run_command
from kitbase.interrupts import exit_status, interrupted_line, signal_of, terminate_raises
from kittiprep import __version__
from kittiprep.commands import COMMAND_MODULES


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="kittiprep", description="Prepare KITTI-style stereo + LiDAR data.")
    parser.add_argument("--version", action="version", version=f"kittiprep {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


INTERRUPTED = "finished outputs are complete, nothing partial looks finished; rerun the same command to go on"


def main(argv: list[str] | None = None) -> int:
    return run_command(lambda: _main(argv))


def _main(argv: list[str] | None) -> int:
    args = build_parser().parse_args(argv)
    try:
        with terminate_raises():
            return args.func(args)
    except USER_ERRORS as exc:
        print(error_line(f"kittiprep {args.command}", exc), file=sys.stderr)
        return BAD_INPUT
    except KeyboardInterrupt as exc:  # Ctrl-C, or SIGTERM (kitbase.interrupts): clean-up has run
        print(interrupted_line(f"kittiprep {args.command}", exc, INTERRUPTED), file=sys.stderr)
        return exit_status(signal_of(exc))


if __name__ == "__main__":
    sys.exit(main())
