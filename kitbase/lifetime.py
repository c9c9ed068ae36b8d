"""Worker processes that die with their parent, however the parent died.

A pool's workers (loky's, a DataLoader's, those ``torchrun`` starts) outlive a parent killed
with SIGKILL, by the OOM killer or a closed terminal, each holding its memory.
:func:`die_with_parent`, run first in each worker, ends the worker with its parent: on Linux by
``prctl(PR_SET_PDEATHSIG)``, elsewhere by a thread polling ``os.getppid()`` every
:data:`POLL_SECONDS`; a parent that died before the call is caught by comparing ``os.getppid()``
with the pid it passed. :func:`follow_launcher` binds a process ``torchrun`` started (detached,
without a parent-death signal) to the launcher. Measured: ``bench/results/reliability.md``.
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
# The parent-death signal of a process torchrun started: a real-time signal, which nothing else
# here sends, so that its handler knows every arrival is the launcher's death (:class:`_LauncherGone`).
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
    """End this process with ``sig`` when process ``parent`` (its parent) ends.

    Args:
        parent: the pid of the process that started this one, as *it* saw itself
            (``os.getpid()`` there, passed along); if this process's parent is already
            another one, the parent is gone and this process ends now.
        sig: the signal to end with: SIGKILL for pool workers (nothing of theirs needs
            finishing), SIGTERM for a process that checkpoints on it.

    Returns:
        ``"prctl"`` or ``"watcher"``: how the parent's death will be noticed.

    Raises:
        ValueError: ``parent`` is not a positive pid.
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
    """A pool's worker start function (``DataLoader(worker_init_fn=...)``) that first binds the
    worker's life to its parent's (:func:`die_with_parent`), then calls ``then`` (if any) with
    the arguments the pool gives. Picklable, for pools that spawn their workers.

    Attributes:
        parent: the pid of the process that starts the workers (``os.getpid()`` there).
        then: the pool's own start function, or None.
        sig: the signal a worker ends with.
    """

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
    """The handler of :data:`LAUNCHER_GONE`: the first notice says so in one line, sets the signal
    to be ignored and sends this process one SIGTERM (whatever handles SIGTERM then decides: the
    trainer checkpoints, a command unwinds, an unprepared process ends).

    The kernel sends the parent-death signal again each time the process is handed to another
    of the launcher's threads as they exit (``bench/pdeathsig_repeats.py``), so a plain SIGTERM
    would arrive as a "second SIGTERM" on the trainer's way to its checkpoint. The repeats are
    ignored by the kernel, not by a flag here: one may come after Python has reset its handlers
    on the way out, where the signal's default action would end the process by it.
    """

    def __init__(self, launcher: int, command: str) -> None:
        self.launcher, self.command = launcher, command

    def __call__(self, signum, frame) -> None:
        signal.signal(signum, signal.SIG_IGN)
        print(
            f"{self.command}: its launcher (pid {self.launcher}) ended: stopping as on SIGTERM",
            file=sys.stderr,
            flush=True,
        )
        os.kill(os.getpid(), signal.SIGTERM)


def follow_launcher(command: str = "semidepth") -> bool:
    """In a process ``torchrun`` started (:data:`LAUNCHER_ENV` set): stop as on one SIGTERM when
    torchrun ends, however it ends.

    The parent-death signal is :data:`LAUNCHER_GONE`, which :class:`_LauncherGone` turns into
    exactly one SIGTERM, what a scheduler sends: each process finishes its step, rank 0
    checkpoints (:mod:`semidepth.train.runtime`). A process already left to init (pid 1, not
    torchrun) says so and ends now. Under a subreaper (``tini -s``) an orphan cannot be told from
    a launcher's child, so call this first thing (``semidepth.cli`` does). Binding twice is
    binding once.

    Args:
        command: the name the one line starts with.

    Returns:
        Whether this process was started by torchrun (and is now bound to it).
    """
    if LAUNCHER_ENV not in os.environ:
        return False
    global _followed
    if _followed is not None:
        return True
    parent = os.getppid()
    if parent == INIT_PID and not _is_launcher(parent):
        print(
            f"{command}: its launcher (torchrun) ended before this process started: stopping",
            file=sys.stderr,
            flush=True,
        )
        _end(signal.SIGTERM)
        return True
    # Where a handler can be set and the platform has real-time signals (elsewhere the watcher
    # thread of die_with_parent sends SIGTERM itself, once).
    if threading.current_thread() is threading.main_thread() and LAUNCHER_GONE != signal.SIGTERM:
        signal.signal(LAUNCHER_GONE, _LauncherGone(parent, command))
        die_with_parent(parent, LAUNCHER_GONE)
    else:
        die_with_parent(parent, signal.SIGTERM)
    _followed = parent
    return True
