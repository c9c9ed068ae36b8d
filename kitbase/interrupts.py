"""Ending a command on Ctrl-C or SIGTERM: clean-up runs, one line is printed, the exit status says which.

:func:`terminate_raises` makes SIGTERM raise :class:`Terminated`, a ``KeyboardInterrupt``, so
that both unwind through every ``finally``. Exit statuses are 128 + the signal (130, 143).
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator


class Terminated(KeyboardInterrupt):
    """SIGTERM arrived (raised by the handler :func:`terminate_raises` installs)."""

    signum = signal.SIGTERM


def exit_status(signum: int) -> int:
    """128 + ``signum``: 130 for SIGINT, 143 for SIGTERM."""
    return 128 + int(signum)


def signal_of(exc: KeyboardInterrupt) -> int:
    """The signal an interrupt came from (SIGINT unless it is a :class:`Terminated`)."""
    return int(getattr(exc, "signum", signal.SIGINT))


def interrupted_line(command: str, exc: KeyboardInterrupt, what: str) -> str:
    """``"<command>: interrupted (SIGINT); <what>"``."""
    return f"{command}: interrupted ({signal.Signals(signal_of(exc)).name}); {what}"


_sigterm_taken = False  # this command has taken a SIGTERM and is ending: a later one is a repeat


def take_sigterm() -> bool:
    """Record a SIGTERM; False when one was already taken (a stop often arrives as several, and the
    repeats must not cut a checkpoint or clean-up short)."""
    global _sigterm_taken
    first, _sigterm_taken = not _sigterm_taken, True
    return first


def forget_sigterm() -> None:
    """A command (or a training run) begins: no SIGTERM taken yet."""
    global _sigterm_taken
    _sigterm_taken = False


@contextlib.contextmanager
def terminate_raises() -> Iterator[None]:
    """While inside, the first SIGTERM raises :class:`Terminated` in the main thread and later ones
    are ignored (:func:`take_sigterm`); elsewhere than the main thread nothing changes."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    forget_sigterm()

    def raise_terminated(signum, frame):
        if take_sigterm():
            raise Terminated()

    previous = signal.signal(signal.SIGTERM, raise_terminated)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)
