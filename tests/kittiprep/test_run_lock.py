"""kitbase.run_lock and kitbase.atomic: one writer per output; per-process temporaries."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from kitbase.atomic import pid_alive, remove_dead_temporaries, temporary_path, write_bytes_atomic
from kitbase.run_lock import OutputLockedError, run_lock


def test_a_live_holder_in_another_process_refuses_and_its_death_frees_the_lock(tmp_path):
    lock, out = tmp_path / "x.lock", tmp_path / "x.h5"
    code = (
        "import sys, time; from kitbase.run_lock import run_lock\n"
        f"with run_lock({str(lock)!r}, 'x'):\n    print('held', flush=True); time.sleep(60)"
    )
    holder = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(OutputLockedError, match=rf"another run \(pid {holder.pid}, since .*\) is writing {out}"):
            with run_lock(lock, out):
                pass
    finally:
        holder.kill()
        holder.wait()
    assert json.loads(lock.read_text())["pid"] == holder.pid  # the killed run's file is still there ...
    with run_lock(lock, out):  # ... and is taken over
        assert json.loads(lock.read_text())["pid"] == os.getpid()
    assert not lock.exists()


def test_write_bytes_atomic_leaves_no_temporary_on_failure(tmp_path, monkeypatch):
    path = tmp_path / "a.png"
    write_bytes_atomic(path, b"one")
    monkeypatch.setattr(os, "replace", lambda *a: (_ for _ in ()).throw(OSError(28, "No space left on device")))
    with pytest.raises(OSError):
        write_bytes_atomic(path, b"two")
    assert path.read_bytes() == b"one" and sorted(p.name for p in tmp_path.iterdir()) == ["a.png"]


def test_only_dead_processes_temporaries_are_removed(tmp_path):
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    assert not pid_alive(proc.pid) and pid_alive(os.getpid())
    dead, live = temporary_path(tmp_path / "c.h5", proc.pid), temporary_path(tmp_path / "c.h5")
    for p in (dead, live, tmp_path / "keep.tmp"):
        p.write_bytes(b"")
    assert remove_dead_temporaries(tmp_path) == [dead]
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([live.name, "keep.tmp"])
    assert not list(tmp_path.glob("*.h5"))
