"""die_with_parent: a process ends with its parent, by the parent-death signal or by the watcher."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest

from kitbase.lifetime import die_with_parent
from tests.faults import processes

# A parent that starts a child bound to it, prints the child's pid, and sleeps until killed.
PARENT = textwrap.dedent("""
    import subprocess, sys, time
    child = subprocess.Popen([sys.executable, "-c", sys.argv[1], str(__import__("os").getpid())])
    print(child.pid, flush=True)
    time.sleep(600)
""")
CHILD = textwrap.dedent("""
    import sys, time
    import kitbase.lifetime as lifetime
    if {watcher}:
        lifetime._set_pdeathsig = lambda sig: False  # as on a platform without prctl
    how = lifetime.die_with_parent(int(sys.argv[1]))
    open({ready!r}, "w").write(how)
    time.sleep(600)
""")


@pytest.mark.parametrize("watcher", [False, True])
def test_a_child_ends_within_a_second_of_its_parents_kill_9(tmp_path, watcher):
    ready = tmp_path / "ready"
    parent = subprocess.Popen([sys.executable, "-c", PARENT, CHILD.format(watcher=watcher, ready=str(ready))],
                              stdout=subprocess.PIPE, text=True, start_new_session=True)
    child = int(parent.stdout.readline())
    deadline = time.monotonic() + 60
    while not ready.exists() or not ready.read_text():
        assert time.monotonic() < deadline and processes.alive(child), "the child did not start"
        time.sleep(0.02)
    assert ready.read_text() == ("watcher" if watcher else "prctl")
    assert processes.alive(child)
    os.kill(parent.pid, signal.SIGKILL)
    parent.wait()
    t0 = time.monotonic()
    assert processes.wait_gone({child}, 5) == set(), "the child outlived its parent"
    assert time.monotonic() - t0 < 1.5  # prctl: at once; the watcher: within its 0.5 s poll


def test_a_parent_already_gone_ends_the_process_at_once():
    done = subprocess.run([sys.executable, "-c", "from kitbase.lifetime import die_with_parent; die_with_parent(2 ** 22 + 1); print('alive')"],
                          capture_output=True, text=True, timeout=60)
    assert done.stdout == "" and done.returncode in (-signal.SIGKILL, 128 + signal.SIGKILL)


def test_bad_parent_and_the_worker_start_calls_the_pools_own():
    with pytest.raises(ValueError, match="expected the parent's pid"):
        die_with_parent(0)
    # In a child: the parent-death signal is set on the process that calls it.
    done = subprocess.run([sys.executable, "-c", "import os; from kitbase.lifetime import WorkerStart; WorkerStart(os.getppid(), print)(3)"],
                          capture_output=True, text=True, timeout=60)
    assert (done.returncode, done.stdout) == (0, "3\n"), done.stderr
