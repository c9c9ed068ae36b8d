"""kittiprep cache under faults: a second run on the same output, a full disk, leftover workers."""

from __future__ import annotations

import errno
import os
import time

import pytest

import kittiprep.cache.writer as writer_module
from kitbase.run_lock import lock_path_for, run_lock
from kittiprep.cache.file import open_cache
from kittiprep.cache.writer import CacheWriter, partial_path
from kittiprep.cli import main
from kittiprep.testing import loky_workers


@pytest.fixture()
def small(linked, tmp_path):
    raw, annotated, _ = linked(8)
    out = tmp_path / "out" / "data.h5"
    out.parent.mkdir()
    return [
        "cache",
        "--raw",
        str(raw),
        "--annotated",
        str(annotated),
        "--height",
        "64",
        "--width",
        "128",
        "--quiet",
        "--out",
        str(out),
    ], out


def test_a_second_build_of_the_same_cache_is_refused(small, capsys):
    args, out = small
    with run_lock(lock_path_for(out), out):
        assert main([*args, "--jobs", "1"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"another run (pid {os.getpid()}, since " in err and f"is writing {out}" in err
    assert not out.exists() and not partial_path(out).exists()
    assert main([*args, "--jobs", "1"]) == 0  # released: the build goes on
    assert out.is_file() and not lock_path_for(out).exists()


def _no_space(*args, **kwargs):
    raise OSError(errno.ENOSPC, "No space left on device")


def test_a_full_disk_ends_in_one_line_and_the_rerun_resumes(small, capsys, monkeypatch):
    args, out = small
    calls = []

    def append_then_fill(self, payloads):
        calls.append(len(payloads))
        if len(calls) > 1:  # the first chunk of 4 samples goes in; then the disk is full
            _no_space()
        real_append(self, payloads)

    real_append = CacheWriter.append
    monkeypatch.setattr(CacheWriter, "append", append_then_fill)
    assert main([*args, "--jobs", "1"]) == 2
    err = capsys.readouterr().err
    assert (
        err
        == f"kittiprep cache: error: no space left on device: {out} (free some space and rerun: the build resumes)\n"
    )
    assert not out.exists() and not lock_path_for(out).exists()
    with open_cache(partial_path(out), structure=False) as f:
        assert not f.attrs.values.get("complete", False) and int(f.attrs.values["samples_done"]) == 4
    # A rerun on the still-full disk: the same line, and no fresh file left beside the partial.
    monkeypatch.setattr(writer_module, "create_datasets", _no_space)
    assert main([*args, "--jobs", "1"]) == 2
    assert capsys.readouterr().err == err
    assert sorted(p.name for p in out.parent.iterdir()) == [partial_path(out).name]
    monkeypatch.undo()  # space freed: the build resumes and completes
    assert main([*args, "--jobs", "1"]) == 0
    assert "(4 kept from an interrupted build)" in capsys.readouterr().out and out.is_file()


def test_no_worker_outlives_an_in_process_build(small):
    args, out = small
    assert main([*args, "--jobs", "2"]) == 0
    deadline = time.time() + 2  # loky alone keeps idle workers for 300 s
    while loky_workers() and time.time() < deadline:
        time.sleep(0.1)
    assert loky_workers() == []
