"""How every kittiprep stage runs its work: chunks in worker processes (:func:`run_chunks`).

Resume models: :class:`SkipFinished` (a file set per frame, ``project``), :func:`after_prefix`
(one appended file, ``cache``), none (one output written whole). :func:`worker_pool`'s loky
workers end with the command and with the block; loky's resource tracker is left to exit with
the process (stopping it while joblib's memmaps are registered makes the next one print KeyErrors).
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
from kittiprep.io.layout import AUTO, IMAGE_EXTS

T = TypeVar("T")
SKIPPED = "skipped"  # what SkipFinished gives for a frame whose outputs were already complete


@contextmanager
def worker_pool(n_jobs: int, return_as: str = "list") -> Iterator[Parallel]:
    """A ``joblib.Parallel(n)`` whose loky workers end with this process and with the block
    (killed after an error or an interrupt)."""
    try:
        yield Parallel(n_jobs=n_jobs, return_as=return_as, initializer=_start_worker, initargs=(os.getpid(),))
    except BaseException:
        shutdown_workers(kill=True)
        raise
    shutdown_workers(kill=False)


def _start_worker(parent: int) -> None:
    """Ends with ``parent``; tqdm takes a thread lock (a killed worker's semaphore is reported leaked)."""
    die_with_parent(parent)
    tqdm.set_lock(threading.RLock())


def shutdown_workers(kill: bool = True) -> None:
    """Stop loky's reusable workers and wait (joblib has no public call). ``kill=False`` lets
    them run their exit handlers, which unregister their locks from the resource tracker."""
    from joblib.externals.loky import reusable_executor

    executor = getattr(reusable_executor, "_executor", None)
    if executor is not None:
        executor.shutdown(wait=True, kill_workers=kill)


def chunks(items: Sequence[T], size: int) -> list[list[T]]:
    """``items`` cut into consecutive lists of ``size`` (the last one shorter); ValueError if ``size < 1``."""
    if size < 1:
        raise ValueError(f"chunk size: expected a positive count, got {size}")
    return [list(items[i : i + size]) for i in range(0, len(items), size)]


def after_prefix(items: Sequence[T], done: int) -> list[T]:
    """The items after the ``done`` an appended file already holds; ValueError unless ``0 <= done <= len``."""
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
    """``with run_chunks(...) as results``: ``work`` (picklable) over chunks of ``chunk`` items in up to
    ``jobs`` workers, a result per chunk, in order if ``ordered`` else as they finish; a progress bar
    (``desc``, ``unit``) from ``done``. ValueError if ``jobs < 1`` or ``done < 0``."""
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


def jobs_option(default: int = 0):
    """A configuration's ``jobs`` field (``--jobs``)."""
    return option(default, help="worker processes (0 = all cores; default {default})")


class StageConfig:
    """Base of the stage configurations: a ``jobs`` field (0: all cores) and maybe an ``image_ext``."""

    def check_stage(self) -> None:
        """ValueError unless ``image_ext`` (where declared) is known and ``jobs >= 0``."""
        exts = (*IMAGE_EXTS, AUTO)
        if getattr(self, "image_ext", AUTO) not in exts:
            raise ValueError(f"image_ext: expected one of {exts}, got {self.image_ext!r}")
        if self.jobs < 0:
            raise ValueError(f"jobs: expected 0 (all cores) or a positive count, got {self.jobs}")

    @property
    def n_jobs(self) -> int:
        return self.jobs or os.cpu_count() or 1
