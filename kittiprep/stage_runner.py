"""How every kittiprep stage runs its work: chunks in parallel worker processes.

A stage (``project``, ``audit-occlusions``, ``cache``, ``synth``, ``synth-mirror``) lists
its items (frames, samples, drives), decides what is left to do by the resume model of
its kind of output (below), takes its run lock, and hands its per-chunk work to
:func:`run_chunks`, which owns the rest: the chunks, the worker pool, the progress bar, and
the pool's end. The stage then writes its summary and ``meta.json``.

Resume models, one per kind of output:

- **one file per frame** (``project``): a frame whose files all exist and are complete is
  skipped (:class:`SkipFinished`, checked in the workers, so a rerun's checks run in
  parallel too); every file is written under a temporary name and renamed.
- **one appended file** (``cache``): the items after the prefix the file already holds
  are done (:func:`after_prefix`); the progress bar starts at the prefix.
- **one output written whole** (``audit-occlusions``' folder of a drive, ``synth``'s drive):
  none; the output is complete or absent, and a rerun starts afresh.

The pool: joblib's loky processes. Each worker runs
:func:`kitbase.lifetime.die_with_parent` first, so it ends the moment the command that
started it does, however that command died (SIGKILL, the OOM killer, a closed terminal);
loky's resource tracker then exits by itself. Every joblib pool of the project is made by
:func:`worker_pool` for that reason. loky keeps its workers alive after ``Parallel``
returns, to reuse them; from a notebook or a test run they would outlive the call by
loky's idle timeout, each holding its memory, so :func:`worker_pool` ends them with
:func:`shutdown_workers` when its block ends (the next pool starts fresh ones, about a second). loky's resource
tracker (one small process, no data) stays until this process exits: stopping it while
joblib's memory-mapped folders are registered with it makes the next tracker print
KeyError tracebacks.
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

T = TypeVar("T")
SKIPPED = "skipped"  # what SkipFinished gives for a frame whose outputs were already complete


@contextmanager
def worker_pool(n_jobs: int, return_as: str = "list") -> Iterator[Parallel]:
    """``with worker_pool(n) as pool: pool(delayed(f)(x) for x in xs)``: a ``joblib.Parallel(n)``
    whose loky workers end with this process, and end when the block does.

    Under another backend (``joblib.parallel_config(backend="dask")``, threads, one job)
    the initializer is not used and the call is a plain ``Parallel``. After an error or an
    interrupt the workers are killed, busy or not; after success they exit by themselves
    (:func:`shutdown_workers`).
    """
    try:
        yield Parallel(n_jobs=n_jobs, return_as=return_as, initializer=_start_worker, initargs=(os.getpid(),))
    except BaseException:
        shutdown_workers(kill=True)
        raise
    shutdown_workers(kill=False)


def _start_worker(parent: int) -> None:
    """A pool worker's start: it ends with ``parent``, the command that started it
    (:func:`kitbase.lifetime.die_with_parent`), and its progress bars (a stage run inside a
    worker draws none) take a thread lock instead of tqdm's default multiprocessing one, a
    semaphore that a killed worker leaves to the resource tracker, which reports it leaked."""
    die_with_parent(parent)
    tqdm.set_lock(threading.RLock())


def shutdown_workers(kill: bool = True) -> None:
    """Stop loky's reusable worker processes, waiting for them to exit.

    Args:
        kill: end them at once, busy or not (after an error or an interrupt); False: let
            idle workers exit by themselves, which runs their exit handlers (a worker that
            created a multiprocessing lock, as a ``tqdm`` bar does, unregisters it; killed,
            it leaves the lock to the resource tracker, which warns of a leaked semaphore).

    joblib has no public call for this; loky's reusable executor is shut down directly
    (the next ``Parallel`` replaces a shut-down one).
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
    """The resume model of one file set per frame, as per-chunk work for :func:`run_chunks`.

    ``SkipFinished(work, is_done)(frames)`` is ``[SKIPPED if is_done(f) else work(f) for f in frames]``;
    ``is_done`` None redoes every frame (``--overwrite``). Both are called in the workers
    and must be picklable (module-level functions, ``functools.partial`` of them).
    """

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
    """Run ``work`` over ``items`` in chunks, in up to ``jobs`` worker processes.

    Use as ``with run_chunks(work, items, ...) as results: for part in results: ...``;
    the workers are shut down when the block ends, however it ends.

    Args:
        work: takes one chunk (a list of items) and returns its result (picklable: a
            module-level function or a ``functools.partial`` of one).
        items: the work left to do (after the stage's resume model).
        chunk: items per task.
        jobs: worker processes at most (1: in this process); no more than there are chunks.
        desc, unit: the progress bar's label and unit.
        progress: show the progress bar (on stderr).
        ordered: yield the results in the order of ``items`` (else as they finish).
        done: items finished before this run (the progress bar starts there).

    Yields:
        An iterator of ``work``'s results, one per chunk; the progress bar advances by the
        chunk's length as each arrives.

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
