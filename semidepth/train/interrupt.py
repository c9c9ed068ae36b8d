"""Stopping a training run cleanly on Ctrl-C (SIGINT) or SIGTERM.

While :func:`stop_on_signals` is active, the first SIGINT or SIGTERM only records a
request and says so on stderr; the loop finishes the step it is in, writes a checkpoint
and returns (the request is averaged over the processes with the step's loss, so every
process of a multi-GPU job stops after the same step), and :func:`semidepth.train.session.train`
raises :class:`TrainingInterrupted`, whose message is the exact ``--resume`` command.

A second SIGINT (Ctrl-C pressed again) stops at once (``KeyboardInterrupt``), without a new
checkpoint: the last one written stays valid, since every checkpoint is written atomically.
A repeated SIGTERM changes nothing: SIGTERM comes from machines, which send it more than
once for one stop (a scheduler signals every process of a job while torchrun forwards its
own copy; the kernel repeats a parent-death signal), and the run is already stopping. A
person who wants it to stop at once sends SIGINT (or SIGKILL).

The exit statuses follow :mod:`kitbase.interrupts`: 130 for SIGINT, 143 for SIGTERM
(128 + the signal number: what a shell and a job scheduler read as "ended by that signal").
"""

from __future__ import annotations

import contextlib
import shlex
import signal
import sys
import threading
from collections.abc import Iterator
from pathlib import Path

from kitbase.interrupts import forget_sigterm, take_sigterm

SIGNALS = (signal.SIGINT, signal.SIGTERM)


class StopRequest:
    """Whether (and by which signal) the run was asked to stop; ``request()`` is the loop's ``stop``."""

    def __init__(self) -> None:
        self.signum: int | None = None

    def __call__(self) -> bool:
        return self.signum is not None


def resume_command(run_dir: Path) -> str:
    """The command that continues the run in ``run_dir``."""
    return f"semidepth train --resume {shlex.quote(str(run_dir))}"


class TrainingInterrupted(KeyboardInterrupt):
    """A run stopped by a signal after writing a checkpoint.

    Attributes:
        signum: the signal.
        step: the step the checkpoint holds.
        total_steps: the run's length.
        checkpoint: the checkpoint file.
        run_dir: the run folder.
    """

    def __init__(self, signum: int, step: int, total_steps: int, checkpoint: Path, run_dir: Path) -> None:
        self.signum, self.step, self.total_steps = int(signum), step, total_steps
        self.checkpoint, self.run_dir = Path(checkpoint), Path(run_dir)
        super().__init__(str(self))

    def __str__(self) -> str:
        return (
            f"interrupted ({signal.Signals(self.signum).name}) at step {self.step}/{self.total_steps}; checkpoint "
            f"{self.checkpoint} (step {self.step}); resume with: {resume_command(self.run_dir)}"
        )


@contextlib.contextmanager
def stop_on_signals(enabled: bool = True) -> Iterator[StopRequest]:
    """Turn the first SIGINT/SIGTERM into a :class:`StopRequest`; a later SIGINT raises
    ``KeyboardInterrupt``, a later SIGTERM is ignored (main thread only; elsewhere, or when not
    ``enabled``, signals keep their handlers and the request never fires)."""
    request = StopRequest()
    if not enabled or threading.current_thread() is not threading.main_thread():
        yield request
        return

    def handler(signum, frame):
        if signum == signal.SIGTERM and not take_sigterm():
            return  # a repeat: the stop is under way
        if request.signum is not None:
            if signum == signal.SIGINT:  # Ctrl-C again: stop now
                raise KeyboardInterrupt()
            return  # SIGTERM after SIGINT: already stopping
        request.signum = signum
        again = "Ctrl-C again" if signum == signal.SIGINT else "SIGINT (Ctrl-C)"
        print(
            f"semidepth train: {signal.Signals(signum).name} received: stopping after this step with a checkpoint "
            f"({again} stops at once, keeping the last checkpoint)",
            file=sys.stderr,
            flush=True,
        )

    forget_sigterm()
    previous = {s: signal.signal(s, handler) for s in SIGNALS}
    try:
        yield request
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
