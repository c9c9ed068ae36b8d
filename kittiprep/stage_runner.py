"""How every kittiprep stage runs its work: chunks in worker processes (:func:`run_chunks`).

A stage lists its items, keeps those its resume model leaves to do, takes its run lock and
hands the per-chunk work here. Resume models, one per kind of output:

- one file set per frame (``project``): :class:`SkipFinished`, checked in the workers;
- one appended file (``cache``): :func:`after_prefix`;
- one output written whole (``audit-occlusions``, ``synth``): none, a rerun starts afresh.

Every joblib pool of the project is made by :func:`worker_pool`: its loky workers end with
the command that started them, however it died (:func:`kitbase.lifetime.die_with_parent`),
and end when the block does rather than after loky's idle timeout. loky's resource tracker
is left to exit with this process: stopping it while joblib's memory-mapped folders are
registered makes the next tracker print KeyError tracebacks.
"""

from __future__ import annotations

import os
import threading
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any, TypeVar

from joblib import Parallel, delayed
from tqdm import tqdm

from kitbase.console import progress_bar
from kitbase.lifetime import die_with_parent
from kitbase.options import option

T = TypeVar("T")
SKIPPED = "skipped"  # what SkipFinished gives for a frame whose outputs were already complete


@contextmanager
def worker_pool(n_jobs: int, return_as: str = "list") -> Iterator[Parallel]:
    """``with worker_pool(n) as pool: pool(delayed(f)(x) for x in xs)``: a ``joblib.Parallel(n)``
    whose loky workers end with this process, and end when the block does (killed after an
    error or an interrupt). Under another backend it is a plain ``Parallel``."""
    try:
        yield Parallel(n_jobs=n_jobs, return_as=return_as, initializer=_start_worker, initargs=(os.getpid(),))
    except BaseException:
        shutdown_workers(kill=True)
        raise
    shutdown_workers(kill=False)


def _start_worker(parent: int) -> None:
    """A pool worker's start: it ends with ``parent``; its tqdm bars take a thread lock, since
    the default multiprocessing semaphore of a killed worker is reported leaked."""
    die_with_parent(parent)
    tqdm.set_lock(threading.RLock())


def shutdown_workers(kill: bool = True) -> None:
    """Stop loky's reusable worker processes and wait for them (joblib has no public call).

    Args:
        kill: end them at once, busy or not; False: let idle workers exit and run their exit
            handlers (which unregister their locks from the resource tracker).
    """
    from joblib.externals.loky import reusable_executor

    executor = getattr(reusable_executor, "_executor", None)
    if executor is not None:
        executor.shutdown(wait=True, kill_workers=kill)


def chunks(items: Sequence[T], size: int) -> list[list[T]]:
    """``items`` cut into consecutive lists of ``size`` (the last one shorter).

    Raises:
        ValueError: ``size`` is not positive.
    """
    if size < 1:
        raise ValueError(f"chunk size: expected a positive count, got {size}")
    return [list(items[i : i + size]) for i in range(0, len(items), size)]


def after_prefix(items: Sequence[T], done: int) -> list[T]:
    """The resume model of one appended file: the items after the ``done`` it already holds.

    Raises:
        ValueError: ``done`` is negative or more than ``len(items)`` (the file is not a
            prefix of this work).
    """
    if not 0 <= done <= len(items):
        raise ValueError(f"resume: the output holds {done} items, expected 0 .. {len(items)} (the items to write)")
    return list(items[done:])


@dataclass(frozen=True)
class SkipFinished:
    """Per-chunk work that gives :data:`SKIPPED` for a frame ``is_done`` accepts (None: redo all,
    ``--overwrite``). Both callables run in the workers, so they must be picklable."""

    work: Callable[[Any], Any]
    is_done: Callable[[Any], bool] | None = None

    def __call__(self, frames: list) -> list:
        return [SKIPPED if self.is_done is not None and self.is_done(f) else self.work(f) for f in frames]


def _counted(work: Callable[[list], T], chunk: list) -> tuple[int, T]:
    return len(chunk), work(chunk)


@contextmanager
def run_chunks(
    work: Callable[[list], T],
    items: Sequence,
    *,
    chunk: int,
    jobs: int,
    desc: str,
    progress: bool = True,
    ordered: bool = False,
    done: int = 0,
    unit: str = "frame",
) -> Iterator[Iterator[T]]:
    """``with run_chunks(work, items, ...) as results: for part in results: ...``: ``work`` (picklable)
    over chunks of ``chunk`` items in up to ``jobs`` workers (no more than there are chunks),
    one result per chunk, in order if ``ordered`` else as they finish. A progress bar on
    stderr (``desc``, ``unit``) starts at ``done``. The workers end with the block.

    Raises:
        ValueError: ``jobs`` is not positive, or ``done`` is negative.
    """
    if jobs < 1 or done < 0:
        raise ValueError(f"run_chunks: expected jobs >= 1 and done >= 0, got jobs {jobs}, done {done}")
    parts = chunks(items, chunk)
    with worker_pool(max(1, min(jobs, len(parts))), "generator" if ordered else "generator_unordered") as pool:
        results = pool(delayed(_counted)(work, p) for p in parts)
        with progress_bar(total=done + len(items), initial=done, desc=desc, unit=unit, disable=not progress) as bar:
            yield _advancing(results, bar)


def _advancing(results: Iterator[tuple[int, T]], bar: tqdm) -> Iterator[T]:
    for n, result in results:
        bar.update(n)
        yield result


def jobs_help(default: int) -> str:
    return f"worker processes (0 = all cores; default {default})"


def jobs_option(default: int = 0):
    """A configuration's ``jobs`` field (``--jobs``): the stage's worker processes."""
    return option(default, help=jobs_help(default))
