"""What every command line does at its edge: a closed output pipe, one-line errors, progress
bars and the shared argument types.

A reader that closes the pipe (``... | head``) ends the command with 141 (128 + SIGPIPE),
silently: stdout is pointed at ``/dev/null`` so that the exit flush finds nothing to do.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
from collections.abc import Callable

from kitbase.errors import DiskFullError, KittiFormatError

# The errors of bad input or of the environment that a command reports in one line (rc 2).
USER_ERRORS = (KittiFormatError, ValueError, FileExistsError, FileNotFoundError, NotADirectoryError, DiskFullError)
BAD_INPUT = 2
CLOSED_PIPE = 128 + signal.SIGPIPE


def positive_int(text: str) -> int:
    """An argparse type: an integer >= 1."""
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text}")
    return value


def error_line(prog: str, exc: BaseException) -> str:
    """``<prog>: error: <message>``: the one line a command prints for a user error."""
    return f"{prog}: error: {exc}"


def run_command(main: Callable[[], int]) -> int:
    """Run ``main`` and return its status; a reader that closed stdout ends it with 141, silently."""
    try:
        status = main()
        sys.stdout.flush()
        return status
    except BrokenPipeError:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return CLOSED_PIPE


PLAIN_EVERY_S = 30.0  # at most how often a progress bar writes a line where its stream is no terminal


class _Lines:
    """A stream for tqdm that turns its carriage-return redraws into whole lines."""

    def __init__(self, stream) -> None:
        self.stream = stream
        self.encoding = getattr(stream, "encoding", None) or "utf-8"

    def write(self, text: str) -> None:
        line = text.replace("\r", "").rstrip()
        if line:
            self.stream.write(line + "\n")

    def flush(self) -> None:
        self.stream.flush()


def progress_bar(*args, **options):
    """A ``tqdm`` bar: in place on a terminal; elsewhere (a log, a pipe) plain lines at most every
    :data:`PLAIN_EVERY_S` seconds and the last."""
    from tqdm import tqdm

    stream = options.pop("file", None) or sys.stderr
    if not (hasattr(stream, "isatty") and stream.isatty()):
        plain = dict(mininterval=PLAIN_EVERY_S, maxinterval=PLAIN_EVERY_S, ascii=True, ncols=100, dynamic_ncols=False)
        options = {**options, **plain}
        stream = _Lines(stream)
    return tqdm(*args, file=stream, **options)
