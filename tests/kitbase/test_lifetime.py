"""die_with_parent: a process ends with its parent, by the parent-death signal or by the watcher;
follow_launcher: a process torchrun started ends with it, even when torchrun died first."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest

import kitbase.lifetime as lifetime
from kitbase.lifetime import LAUNCHER_ENV, die_with_parent, follow_launcher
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
    parent = subprocess.Popen(
        [sys.executable, "-c", PARENT, CHILD.format(watcher=watcher, ready=str(ready))],
        stdout=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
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
    done = subprocess.run(
        [
            sys.executable,
            "-c",
            "from kitbase.lifetime import die_with_parent; die_with_parent(2 ** 22 + 1); print('alive')",
        ],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.stdout == "" and done.returncode in (-signal.SIGKILL, 128 + signal.SIGKILL)


def test_bad_parent_and_the_worker_start_calls_the_pools_own():
    with pytest.raises(ValueError, match="expected the parent's pid"):
        die_with_parent(0)
    # In a child: the parent-death signal is set on the process that calls it.
    done = subprocess.run(
        [
            sys.executable,
            "-c",
            "import os; from kitbase.lifetime import WorkerStart; WorkerStart(os.getppid(), print)(3)",
        ],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert (done.returncode, done.stdout) == (0, "3\n"), done.stderr


# A launcher that starts a grandchild and exits at once: the grandchild calls follow_launcher
# only once it is an orphan, as a process does whose torchrun was killed while it started.
LAUNCHER = textwrap.dedent("""
    import subprocess, sys
    subprocess.Popen([sys.executable, "-c", sys.argv[1], *sys.argv[2:]])
""")
LATE = textwrap.dedent("""
    import os, sys, time
    folder = sys.argv[1]
    open(os.path.join(folder, "pid"), "w").write(str(os.getpid()))
    while not os.path.exists(os.path.join(folder, "launcher_gone")):
        time.sleep(0.02)
    open(os.path.join(folder, "ppid"), "w").write(str(os.getppid()))
    from kitbase.lifetime import follow_launcher
    follow_launcher()
    open(os.path.join(folder, "alive"), "w").write("alive")
    time.sleep(600)
""")


def test_a_process_whose_launcher_died_before_it_followed_ends_at_once(tmp_path):
    with open(tmp_path / "stderr", "w") as stderr:  # the grandchild's too
        launcher = subprocess.run(
            [sys.executable, "-c", LAUNCHER, LATE, str(tmp_path)],
            env={**os.environ, LAUNCHER_ENV: "run"},
            stderr=stderr,
            timeout=60,
            start_new_session=True,
        )
    assert launcher.returncode == 0
    deadline = time.monotonic() + 60
    while not (tmp_path / "pid").is_file() or not (tmp_path / "pid").read_text():
        assert time.monotonic() < deadline, "the grandchild did not start"
        time.sleep(0.02)
    pid = int((tmp_path / "pid").read_text())
    (tmp_path / "launcher_gone").touch()
    left = processes.wait_gone([pid], 30)
    ppid = (tmp_path / "ppid").read_text() if (tmp_path / "ppid").is_file() else ""
    if left:
        os.kill(pid, signal.SIGKILL)
    if ppid and int(ppid) != lifetime.INIT_PID:
        pytest.skip(f"orphans here go to a subreaper (pid {ppid}), which follow_launcher cannot tell from a launcher")
    assert not left, "the orphan of a dead launcher kept running"
    assert not (tmp_path / "alive").exists()
    assert (
        tmp_path / "stderr"
    ).read_text() == "semidepth: its launcher (torchrun) ended before this process started: stopping\n"


def test_follow_launcher_binds_once_and_only_under_a_launcher(monkeypatch, capsys):
    bound, ended = [], []
    monkeypatch.setattr(lifetime, "die_with_parent", lambda parent, sig: bound.append((parent, sig)))
    monkeypatch.setattr(lifetime, "_end", lambda sig: ended.append(sig))
    monkeypatch.setattr(lifetime, "_followed", None)
    monkeypatch.setattr(lifetime.signal, "signal", lambda sig, handler: None)
    monkeypatch.delenv(LAUNCHER_ENV, raising=False)
    assert follow_launcher() is False and bound == []
    monkeypatch.setenv(LAUNCHER_ENV, "run")
    assert follow_launcher() is True and follow_launcher() is True
    assert bound == [(os.getppid(), lifetime.LAUNCHER_GONE)] and ended == []  # once, to the live parent
    # Parent pid 1: torchrun itself (a container's first process) is followed; anything else means it died.
    for launcher, want_end in ((True, []), (False, [signal.SIGTERM])):
        monkeypatch.setattr(lifetime, "_followed", None)
        monkeypatch.setattr(lifetime.os, "getppid", lambda: 1)
        monkeypatch.setattr(lifetime, "_is_launcher", lambda pid, launcher=launcher: launcher)
        ended.clear()
        follow_launcher("semidepth")
        assert ended == want_end
        assert capsys.readouterr().err == (
            "" if launcher else "semidepth: its launcher (torchrun) ended before this process started: stopping\n"
        )
    monkeypatch.undo()
    assert lifetime._is_launcher(os.getpid()) is False  # pytest is not torchrun


def test_the_launchers_death_reported_many_times_is_one_sigterm(capsys):
    """The kernel repeats the parent-death signal once per launcher thread that outlives the one
    that started the process (real-time signals queue: each repeat is delivered)."""
    taken = []
    previous = signal.signal(signal.SIGTERM, lambda signum, frame: taken.append(signum))
    gone = signal.signal(lifetime.LAUNCHER_GONE, lifetime._LauncherGone(4321, "semidepth"))
    try:
        for _ in range(4):
            os.kill(os.getpid(), lifetime.LAUNCHER_GONE)
        assert signal.getsignal(lifetime.LAUNCHER_GONE) == signal.SIG_IGN  # by the kernel: even after Python's exit
    finally:
        signal.signal(lifetime.LAUNCHER_GONE, gone)
        signal.signal(signal.SIGTERM, previous)
    assert taken == [signal.SIGTERM]
    assert capsys.readouterr().err == "semidepth: its launcher (pid 4321) ended: stopping as on SIGTERM\n"
