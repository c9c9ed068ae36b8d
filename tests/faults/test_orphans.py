"""No process outlives its command: ``kill -9`` of a command with workers leaves nothing of
its process tree alive 5 s later, and a command with a pool ends without a warning."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap

import pytest

from kittiprep.io.layout import DrivePaths
from kittiprep.testing import replicate_drive
from tests.faults import processes
from tests.faults.harness import REPO, TRAIN_MAIN, TRAIN_OPTIONS, env, start_train, steps_logged, wait_for

GRACE = 5.0  # seconds the tree of a killed command may take to end


def _kittiprep(*args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "kittiprep.cli", *args], cwd=REPO, env=env(), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)


def _kill_9(proc: subprocess.Popen, workers: int, ready) -> tuple[set[int], set[int]]:
    """Wait until ``proc`` has ``workers`` worker processes and ``ready()``, then SIGKILL it alone;
    its process tree as seen just before, and what of it is alive :data:`GRACE` seconds later."""
    wait_for(lambda: len(processes.descendants(proc.pid)) >= workers and ready(), proc, f"{workers} workers at work")
    tree = processes.descendants(proc.pid)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(timeout=30)  # not communicate(): a surviving worker would hold its pipes open
    left = processes.wait_gone(tree, GRACE)
    proc.stdout.close()
    proc.stderr.close()
    return tree, left


@pytest.mark.parametrize("command", ["project", "cache"])
def test_kill_9_of_a_jobs_2_command_leaves_no_process(synth_drive, tmp_path, command):
    cfg, _ = synth_drive
    drive = replicate_drive(DrivePaths(cfg.out / "raw" / cfg.date / cfg.drive_name), tmp_path / "raw", 300)
    if command == "project":
        proc = _kittiprep("project", "--drive", str(drive.root), "--out", str(tmp_path / "out"), "--jobs", "2", "--quiet")
        maps = tmp_path / "out" / drive.name / "proj_depth" / "velodyne_raw" / "image_02"
        ready = lambda: maps.is_dir() and len(list(maps.glob("*.png"))) >= 4  # noqa: E731 - the workers are mid-drive
    else:
        proc = _kittiprep("cache", "--raw", str(tmp_path / "raw"), "--out", str(tmp_path / "c.h5"), "--source", "raw",
                          "--height", "64", "--width", "128", "--jobs", "2", "--quiet")
        ready = lambda: (tmp_path / "c.h5.partial").exists()  # noqa: E731
    tree, left = _kill_9(proc, 2, ready)
    # The two workers at least (loky's resource tracker too, once loky has started it: not always yet on a loaded machine).
    assert len(tree) >= 2, f"expected the workers, saw:\n{processes.describe(tree)}"
    assert not left, f"alive {GRACE:.0f} s after kill -9 of {command}:\n{processes.describe(left)}"


def test_kill_9_of_train_with_two_loader_workers_leaves_no_process(tiny_cache, tmp_path):
    run = tmp_path / "run"
    proc = start_train(tmp_path, "--out", str(run), "--cache", str(tiny_cache), "--max-steps", "10000", "--workers", "2",
                       "--checkpoint-every", "10000", *TRAIN_OPTIONS)
    tree, left = _kill_9(proc, 2, lambda: steps_logged(run / "metrics.jsonl") >= 1)
    assert not left, f"alive {GRACE:.0f} s after kill -9 of train:\n{processes.describe(left)}"


def test_kill_9_of_torchrun_stops_its_process_with_a_checkpoint(tiny_cache, tmp_path):
    """torchrun starts its processes detached (setsid): killed, it would leave them training.
    They get SIGTERM instead, finish their step, checkpoint and end (and their loader workers with them)."""
    run = tmp_path / "run"
    script = tmp_path / "train_main.py"
    script.write_text(TRAIN_MAIN)
    proc = subprocess.Popen([sys.executable, "-m", "torch.distributed.run", "--nproc-per-node", "1", str(script), "train", "--out", str(run),
                             "--cache", str(tiny_cache), "--max-steps", "10000", "--workers", "1", "--checkpoint-every", "10000",
                             *TRAIN_OPTIONS], cwd=REPO, env=env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    wait_for(lambda: len(processes.descendants(proc.pid)) >= 2 and steps_logged(run / "metrics.jsonl") >= 1, proc, "a step")
    tree = processes.descendants(proc.pid)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(timeout=30)
    left = processes.wait_gone(tree, 30)  # a step and a checkpoint, on a loaded machine
    proc.stdout.close()
    proc.stderr.close()
    assert not left, f"alive 30 s after kill -9 of torchrun:\n{processes.describe(left)}"
    assert (run / "checkpoint.pt").is_file()  # stopped as on a scheduler's SIGTERM, not killed


def test_a_command_with_a_pool_ends_with_a_clean_stderr(synth_drive, tmp_path):
    cfg, _ = synth_drive
    done = subprocess.run([sys.executable, "-m", "kittiprep.cli", "cache", "--raw", str(cfg.out / "raw"), "--out", str(tmp_path / "c.h5"),
                           "--source", "raw", "--height", "64", "--width", "128", "--jobs", "2", "--quiet"],
                          cwd=REPO, env=env(), capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert "samples 12" in done.stdout
    assert done.stderr == ""  # no leaked-semaphore or resource_tracker warning, no progress bar (--quiet)


NESTED = textwrap.dedent("""
    from joblib import delayed
    from kittiprep.stage_runner import run_chunks, worker_pool

    def double(chunk):
        return [2 * x for x in chunk]

    def stage(n):  # a stage run inside a worker, as the pipelines run synth, project and audit per drive
        with run_chunks(double, list(range(n)), chunk=2, jobs=1, desc="inner", progress=False) as results:
            total = sum(sum(part) for part in results)
        if n == FAIL:
            time.sleep(1)  # the other worker has run a stage too
            raise ValueError(n)
        return total

    try:
        with worker_pool(2) as pool:  # an error kills the workers
            print(pool(delayed(stage)(n) for n in (3, 4, 5, 6)))
    except ValueError as exc:
        print("failed", exc)
""")


@pytest.mark.parametrize("fail, out", [(0, "[6, 12, 20, 30]\n"), (6, "failed 6\n")])
def test_stages_run_in_a_pipelines_workers_end_without_a_leaked_semaphore_warning(tmp_path, fail, out):
    script = tmp_path / "nested.py"
    script.write_text(f"import time\nFAIL = {fail}\n" + NESTED)
    done = subprocess.run([sys.executable, str(script)], cwd=REPO, env=env(), capture_output=True, text=True, timeout=300)
    assert (done.returncode, done.stdout) == (0, out), done.stderr
    assert done.stderr == ""  # no worker's progress-bar lock is left to the resource tracker, killed or not
