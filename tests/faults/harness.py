"""Helpers of the fault-injection suite (fixtures in conftest.py): a tiny network, CLI subprocesses.

The training runs here go through the real ``semidepth train`` command with a network
made small (``decoder_channels=4``, ResNet18, 64 x 128, batch 2) so that a step takes a
fraction of a second; a new run's config is shrunk by wrapping ``config_from_args`` (in
process: the ``tiny_net`` fixture; in a subprocess: :data:`TRAIN_MAIN`), and a resumed
run reads it back from its ``config.json`` like any other.
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
import time
from dataclasses import replace
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
TRAIN_OPTIONS = ("--batch-size", "2", "--encoder", "resnet18", "--no-augment", "--quiet", "--threads", "1")

TRAIN_MAIN = textwrap.dedent("""
    import sys
    import semidepth.commands.train as command
    from tests.faults.harness import shrink

    command.config_from_args = shrink(command.config_from_args)
    from semidepth.cli import main
    sys.exit(main(sys.argv[1:]))
""")


# A subreaper (Linux: prctl PR_SET_CHILD_SUBREAPER) that runs a launcher, takes in every process
# the launcher's death orphans, and writes "pid exit-status" for each it reaps into a report file,
# then "done" once none is left: a test can read how a process ended whose launcher it killed.
SUBREAPER = textwrap.dedent("""
    import ctypes, os, subprocess, sys
    assert ctypes.CDLL(None, use_errno=True).prctl(36, 1, 0, 0, 0) == 0, "PR_SET_CHILD_SUBREAPER failed"
    report = open(sys.argv[1], "w", buffering=1)
    report.write(f"launcher {subprocess.Popen(sys.argv[2:]).pid}\\n")
    while True:
        try:
            pid, status = os.wait()
        except ChildProcessError:
            break
        report.write(f"{pid} {os.waitstatus_to_exitcode(status)}\\n")
    report.write("done\\n")
""")


def start_reaped(tmp_path: Path, *command: str) -> tuple[subprocess.Popen, Path]:
    """``command`` (a launcher) under :data:`SUBREAPER`, in its own session, all of them writing
    stdout and stderr to ``tmp_path/output.txt``; the subreaper's process and its report file
    (:func:`reaped`)."""
    report = tmp_path / "reaped.txt"
    with open(tmp_path / "output.txt", "w") as output:
        proc = subprocess.Popen(
            [sys.executable, "-c", SUBREAPER, str(report), *command],
            cwd=REPO,
            env=env(),
            stdout=output,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
    return proc, report


def reaped(report: Path) -> tuple[int | None, dict[int, int]]:
    """The launcher's pid and ``{pid: exit status}`` of the processes reaped so far (negative: the signal)."""
    lines = report.read_text().splitlines() if report.exists() else []
    launcher = int(lines[0].split()[1]) if lines and lines[0].startswith("launcher ") else None
    ended = dict(map(int, line.split()) for line in lines[1:] if line != "done")
    return launcher, ended


# TRAIN_MAIN, paused where a launcher's death is to find it: "importing" (bound to the launcher,
# before semidepth is imported: SIGTERM still has its default action) or "before-init" (inside
# semidepth train, before init_distributed). It writes PAUSED when it is there and waits.
PAUSED_MAIN = (
    textwrap.dedent("""
    import pathlib, sys, time
    from kitbase.lifetime import follow_launcher

    def pause():
        pathlib.Path(PAUSED).touch()
        for _ in range(6000):  # the launcher's death ends the wait (the guard: 10 minutes)
            time.sleep(0.1)
        sys.exit(99)

    follow_launcher()
    if WHERE == "importing":
        pause()
    import semidepth.train.session as session
    init = session.init_distributed
    session.init_distributed = lambda *a: (pause(), init(*a))
""")
    + TRAIN_MAIN
)


# TRAIN_MAIN whose stop checkpoint waits, after writing SAVING, until a repeated SIGTERM has
# reached the process (and been taken as one: REPEAT), so the repeat lands in the checkpoint.
REPEAT_MAIN = (
    textwrap.dedent("""
    import pathlib, time
    import semidepth.train.checkpoint as checkpoint
    import semidepth.train.runtime as interrupt

    take, save = interrupt.take_sigterm, checkpoint.Checkpointer.__call__

    def noted_take():
        first = take()
        if not first:
            pathlib.Path(REPEAT).touch()
        return first

    def paused_save(self, position):
        pathlib.Path(SAVING).touch()
        for _ in range(6000):  # the guard: 10 minutes
            if pathlib.Path(REPEAT).exists():
                break
            time.sleep(0.1)
        return save(self, position)

    interrupt.take_sigterm, checkpoint.Checkpointer.__call__ = noted_take, paused_save
""")
    + TRAIN_MAIN
)


# TRAIN_MAIN that writes SAVED after its first checkpoint and then waits there to be killed: the
# kill lands after that checkpoint and before the run can end, however loaded the machine is.
SAVED_MAIN = (
    textwrap.dedent("""
    import pathlib, time
    import semidepth.train.checkpoint as checkpoint

    save = checkpoint.Checkpointer.__call__

    def save_then_wait(self, position):
        save(self, position)
        pathlib.Path(SAVED).touch()
        for _ in range(6000):  # the guard: 10 minutes
            time.sleep(0.1)

    checkpoint.Checkpointer.__call__ = save_then_wait
""")
    + TRAIN_MAIN
)


# TRAIN_MAIN whose data feed waits, before the third step, until GATE exists: a signal sent once the
# first step is logged lands in a running run, however loaded the machine is.
GATE_MAIN = (
    textwrap.dedent("""
    import pathlib, time
    import semidepth.train.loop as loop

    feed_next = loop.DataFeed.next

    def gated_next(self, pos, timer):
        for _ in range(12000 if pos.step >= 2 else 0):  # the guard: 10 minutes
            if pathlib.Path(GATE).exists():
                break
            time.sleep(0.05)
        return feed_next(self, pos, timer)

    loop.DataFeed.next = gated_next
""")
    + TRAIN_MAIN
)


def shrink(config_from_args):
    """``config_from_args`` whose new runs have the tiny network."""

    def tiny(args):
        config, resume = config_from_args(args)
        return (config if resume else replace(config, decoder_channels=4)), resume

    return tiny


def env() -> dict:
    return dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))


def start_train(tmp_path: Path, *args: str, main: str = TRAIN_MAIN) -> subprocess.Popen:
    """``semidepth train ARGS`` (tiny network; ``main``: the script, e.g. :data:`SAVED_MAIN` with its
    constant set) as a subprocess in its own session."""
    script = tmp_path / f"train_main_{len(list(tmp_path.glob('train_main_*.py')))}.py"
    script.write_text(main)
    return subprocess.Popen(
        [sys.executable, str(script), "train", *args],
        cwd=REPO,
        env=env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )


def wait_for(condition, proc: subprocess.Popen, what: str, timeout: float = 120) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        if proc.poll() is not None:
            raise AssertionError(f"the process ended before {what}: {proc.communicate()}")
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.05)


def steps_logged(metrics: Path) -> int:
    from semidepth.train.loop import read_metrics

    return len([r for r in read_metrics(metrics) if "total" in r]) if metrics.exists() else 0
