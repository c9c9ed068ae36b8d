"""Worker processes that die with their parent, however the parent died (SIGKILL, OOM).

:func:`die_with_parent` (first thing in a worker) uses ``prctl(PR_SET_PDEATHSIG)`` on Linux,
elsewhere a thread polling ``os.getppid()``; :func:`follow_launcher` binds a process that
``torchrun`` started to the launcher. Measured: ``bench/results/reliability.md``.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import pathlib
import signal
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

PR_SET_PDEATHSIG = 1  # <linux/prctl.h>
POLL_SECONDS = 0.5  # the fallback watcher's period: how late it notices
LAUNCHER_ENV = "TORCHELASTIC_RUN_ID"  # set by torchrun in every process it starts
INIT_PID = 1  # where an orphan goes (without a subreaper)
# A process torchrun started gets this real-time signal, sent by nothing else, when the launcher dies.
LAUNCHER_GONE = getattr(signal, "SIGRTMIN", signal.SIGTERM)
_followed: int | None = None  # the pid of the launcher this process follows, once bound


def _set_pdeathsig(sig: int) -> bool:
    """``prctl(PR_SET_PDEATHSIG, sig)``; False where the platform has no such call."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or None, use_errno=True)
        return libc.prctl(PR_SET_PDEATHSIG, int(sig), 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


def _end(sig: int) -> None:
    if sig == signal.SIGKILL:
        os._exit(128 + sig)  # what SIGKILL would give, without signalling ourselves from a thread
    os.kill(os.getpid(), sig)


def _watch(parent: int, sig: int) -> None:
    while os.getppid() == parent:
        time.sleep(POLL_SECONDS)
    _end(sig)


def die_with_parent(parent: int, sig: int = signal.SIGKILL) -> str:
    """End this process with ``sig`` when ``parent`` (the starter's ``os.getpid()``) ends; now if it has.

    Returns ``"prctl"`` or ``"watcher"`` (how the death is noticed); ValueError for a pid <= 0.
    """
    if int(parent) <= 0:
        raise ValueError(f"parent: expected the parent's pid (a positive integer), got {parent!r}")
    how = "prctl" if _set_pdeathsig(sig) else "watcher"
    if os.getppid() != parent:  # died before the signal was armed
        _end(sig)
    if how == "watcher":
        threading.Thread(target=_watch, args=(parent, sig), name="die-with-parent", daemon=True).start()
    return how


@dataclass(frozen=True)
class WorkerStart:
    """A picklable ``worker_init_fn``: :func:`die_with_parent` (``parent``, ``sig``), then ``then(*args)``."""

    parent: int
    then: Callable | None = None
    sig: int = signal.SIGKILL

    def __call__(self, *args) -> None:
        die_with_parent(self.parent, self.sig)
        if self.then is not None:
            self.then(*args)


def _is_launcher(pid: int) -> bool:
    """Whether process ``pid`` runs torchrun (Linux: its command line; elsewhere assumed)."""
    try:
        words = pathlib.Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
    except OSError:
        return True  # nothing to read it from: trust the parent
    return any(w.endswith(b"torchrun") or w in (b"torch.distributed.run", b"torch.distributed.launch") for w in words)


class _LauncherGone:
    """Handler of :data:`LAUNCHER_GONE`: one line, the signal set to ignored, one SIGTERM to itself.

    The kernel repeats the parent-death signal as the launcher's threads exit
    (``bench/pdeathsig_repeats.py``); the kernel ignores the repeats, not a flag, since one may
    come after Python reset its handlers on the way out.
    """

    def __init__(self, launcher: int, command: str) -> None:
        self.launcher, self.command = launcher, command

    def __call__(self, signum, frame) -> None:
        signal.signal(signum, signal.SIG_IGN)
        line = f"{self.command}: its launcher (pid {self.launcher}) ended: stopping as on SIGTERM"
        print(line, file=sys.stderr, flush=True)
        os.kill(os.getpid(), signal.SIGTERM)


def follow_launcher(command: str = "semidepth") -> bool:
    """In a process ``torchrun`` started: stop as on one SIGTERM when torchrun ends; returns whether bound.

    A process already orphaned (parent pid 1, not torchrun) says so and ends now; call this first
    thing, as an orphan under a subreaper cannot be told apart later. Binding twice is binding once.
    """
    if LAUNCHER_ENV not in os.environ:
        return False
    global _followed
    if _followed is not None:
        return True
    parent = os.getppid()
    if parent == INIT_PID and not _is_launcher(parent):
        line = f"{command}: its launcher (torchrun) ended before this process started: stopping"
        print(line, file=sys.stderr, flush=True)
        _end(signal.SIGTERM)
        return True
    # Elsewhere than where a handler can be set and real-time signals exist, the watcher sends SIGTERM once.
    if threading.current_thread() is threading.main_thread() and LAUNCHER_GONE != signal.SIGTERM:
        signal.signal(LAUNCHER_GONE, _LauncherGone(parent, command))
        die_with_parent(parent, LAUNCHER_GONE)
    else:
        die_with_parent(parent, signal.SIGTERM)
    _followed = parent
    return True
