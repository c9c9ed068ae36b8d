"""``semidepth`` command line: collects the subcommands of :mod:`semidepth.commands`."""

from __future__ import annotations

import argparse
import importlib
import sys

from kitbase.console import BAD_INPUT, USER_ERRORS, error_line, run_command
from kitbase.interrupts import exit_status, interrupted_line, signal_of, terminate_raises
from kitbase.lifetime import follow_launcher
from semidepth import __version__
from semidepth.commands import COMMAND_MODULES


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="semidepth", description="Semi-supervised monocular depth (SemiDepth) in PyTorch."
    )
    parser.add_argument("--version", action="version", version=f"semidepth {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def worker_error(exc: BaseException) -> str | None:
    """The original one-line error of an exception a DataLoader worker raised, or None: torch re-raises
    it as a RuntimeError holding the worker's traceback, whose last line is ``module.Class: message``."""
    text = str(exc)
    if not isinstance(exc, RuntimeError) or "DataLoader worker" not in text or "Original Traceback" not in text:
        return None
    last = text.strip().splitlines()[-1]
    name, sep, message = last.partition(": ")
    return message if sep and "." in name and " " not in name else last


def main(argv: list[str] | None = None) -> int:
    follow_launcher()  # under torchrun: end with it, bound before the seconds of importing torch
    return run_command(lambda: _main(argv))


def _main(argv: list[str] | None) -> int:
    args = build_parser().parse_args(argv)
    command = f"semidepth {args.command}"
    try:
        with terminate_raises():  # SIGTERM unwinds like Ctrl-C (train checkpoints on both: semidepth.train.runtime)
            return args.func(args)
    except USER_ERRORS as exc:
        print(error_line(command, exc), file=sys.stderr)
        return BAD_INPUT
    except RuntimeError as exc:
        line = worker_error(exc)
        if line is None:
            raise
        print(error_line(command, line), file=sys.stderr)
        return BAD_INPUT
    except KeyboardInterrupt as exc:
        print(interrupted_line(command, exc, "the files written so far are complete"), file=sys.stderr)
        return exit_status(signal_of(exc))


if __name__ == "__main__":
    sys.exit(main())
