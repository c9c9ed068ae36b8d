"""kittiprep cache under faults: a second run on the same output, a full disk, leftover workers."""

from __future__ import annotations

import os

import pytest

from kittiprep.cache.writer import partial_path
from kittiprep.cli import main
from kittiprep.io.run_lock import lock_path_for, run_lock


@pytest.fixture()
def small(linked, tmp_path):
    raw, annotated, _ = linked(4)
    out = tmp_path / "out" / "data.h5"
    out.parent.mkdir()
    return ["cache", "--raw", str(raw), "--annotated", str(annotated), "--height", "64", "--width", "128", "--quiet",
            "--out", str(out)], out


def test_a_second_build_of_the_same_cache_is_refused(small, capsys):
    args, out = small
    with run_lock(lock_path_for(out), out):
        assert main([*args, "--jobs", "1"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"another run (pid {os.getpid()}, since " in err and f"is writing {out}" in err
    assert not out.exists() and not partial_path(out).exists()
    assert main([*args, "--jobs", "1"]) == 0  # released: the build goes on
    assert out.is_file() and not lock_path_for(out).exists()
