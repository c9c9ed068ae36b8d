"""The stage runner: chunks, the resume models, results in order or as they come, the pool's end."""

from __future__ import annotations

import os
from functools import partial

import pytest

from kittiprep.stage_runner import SKIPPED, SkipFinished, after_prefix, chunks, run_chunks
from kittiprep.testing import loky_workers


def _square_all(chunk: list[int]) -> list[int]:
    return [x * x for x in chunk]


def _pid_and(chunk: list[int]) -> tuple[int, list[int]]:
    return os.getpid(), chunk


def _is_even(x: int) -> bool:
    return x % 2 == 0


def _fail_at(bad: int, chunk: list[int]) -> list[int]:
    if bad in chunk:
        raise ValueError(f"item {bad}")
    return chunk


def test_chunks_and_the_resume_models():
    assert chunks(list(range(7)), 3) == [[0, 1, 2], [3, 4, 5], [6]]
    assert chunks(range(4), 4) == [[0, 1, 2, 3]] and chunks([], 2) == []
    with pytest.raises(ValueError, match="chunk size"):
        chunks([1], 0)
    assert after_prefix("abcde", 2) == ["c", "d", "e"] and after_prefix("ab", 2) == []
    with pytest.raises(ValueError, match="holds 3 items, expected 0 .. 2"):
        after_prefix("ab", 3)
    skip = SkipFinished(partial(pow, 10), _is_even)  # frames whose outputs are complete: the even ones
    assert skip([1, 2, 3]) == [10, SKIPPED, 1000]
    assert SkipFinished(partial(pow, 10))([1, 2]) == [10, 100]  # no is_done: every frame redone (--overwrite)


def test_results_in_this_process_in_order_and_the_progress_counts_items(capsys):
    with run_chunks(_square_all, list(range(5)), chunk=2, jobs=1, desc="t", done=3, ordered=True) as results:
        assert list(results) == [[0, 1], [4, 9], [16]]
    bar = capsys.readouterr().err
    assert "8/8" in bar  # 3 done before this run + 5 now
    with pytest.raises(ValueError, match="jobs >= 1"):
        with run_chunks(_square_all, [1], chunk=1, jobs=0, desc="t"):
            pass


def test_two_workers_and_their_end():
    with run_chunks(_pid_and, list(range(8)), chunk=1, jobs=2, desc="t", progress=False, ordered=True) as results:
        parts = list(results)
    assert [c for _, c in parts] == [[i] for i in range(8)]  # ordered: as the items came
    assert os.getpid() not in {pid for pid, _ in parts}  # run in workers
    assert loky_workers() == []  # ended with the block
    with pytest.raises(ValueError, match="item 5"):
        with run_chunks(partial(_fail_at, 5), list(range(8)), chunk=1, jobs=2, desc="t", progress=False) as results:
            list(results)
    assert loky_workers() == []  # killed after the error
