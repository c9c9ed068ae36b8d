"""No process outlives its command: ``kill -9`` of a command with workers leaves nothing of
its process tree alive 5 s later, and a command with a pool ends without a warning."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from kittiprep.io.layout import DrivePaths
from kittiprep.testing import replicate_drive
from semidepth.train.checkpoint import load_checkpoint
from tests.faults import processes
from tests.faults.harness import (
    PAUSED_MAIN,
    REPEAT_MAIN,
    REPO,
    TRAIN_MAIN,
    TRAIN_OPTIONS,
    env,
    reaped,
    start_reaped,
    start_train,
    steps_logged,
    wait_for,
)
from tests.faults.processes import GRACE


def _kittiprep(*args: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "kittiprep.cli", *args],
        cwd=REPO,
        env=env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )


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
        proc = _kittiprep(
            "project", "--drive", str(drive.root), "--out", str(tmp_path / "out"), "--jobs", "2", "--quiet"
        )
        maps = tmp_path / "out" / drive.name / "proj_depth" / "velodyne_raw" / "image_02"
        ready = lambda: maps.is_dir() and len(list(maps.glob("*.png"))) >= 4  # noqa: E731 - the workers are mid-drive
    else:
        proc = _kittiprep(
            "cache",
            "--raw",
            str(tmp_path / "raw"),
            "--out",
            str(tmp_path / "c.h5"),
            "--source",
            "raw",
            "--height",
            "64",
            "--width",
            "128",
            "--jobs",
            "2",
            "--quiet",
        )
        ready = lambda: (tmp_path / "c.h5.partial").exists()  # noqa: E731
    tree, left = _kill_9(proc, 2, ready)
    # The two workers at least (loky's resource tracker too, once loky has started it: not always yet on a loaded machine).
    assert len(tree) >= 2, f"expected the workers, saw:\n{processes.describe(tree)}"
    assert not left, f"alive {GRACE:.0f} s after kill -9 of {command}:\n{processes.describe(left)}"


def test_kill_9_of_train_with_two_loader_workers_leaves_no_process(tiny_cache, tmp_path):
    run = tmp_path / "run"
    proc = start_train(
        tmp_path,
        "--out",
        str(run),
        "--cache",
        str(tiny_cache),
        "--max-steps",
        "10000",
        "--workers",
        "2",
        "--checkpoint-every",
        "10000",
        *TRAIN_OPTIONS,
    )
    tree, left = _kill_9(proc, 2, lambda: steps_logged(run / "metrics.jsonl") >= 1)
    assert not left, f"alive {GRACE:.0f} s after kill -9 of train:\n{processes.describe(left)}"


def _torchrun(tmp_path, script: str, *args: str) -> tuple[subprocess.Popen, Path]:
    """``torchrun --nproc-per-node 1 SCRIPT train ARGS`` under the test's subreaper (harness.SUBREAPER)."""
    path = tmp_path / "train_main.py"
    path.write_text(script)
    return start_reaped(
        tmp_path,
        sys.executable,
        "-m",
        "torch.distributed.run",
        "--nproc-per-node",
        "1",
        str(path),
        "train",
        *args,
        *TRAIN_OPTIONS,
    )


def _trainer(report: Path) -> int:
    """The pid of the process torchrun started (the launcher's only child)."""
    launcher = reaped(report)[0]
    children = [p for p in processes.descendants(launcher) if processes.parent_of(p) == launcher]
    assert len(children) == 1, processes.describe(set(children))
    return children[0]


def _end_of(proc: subprocess.Popen, report: Path, tree: set[int]) -> tuple[dict[int, int], str]:
    """Wait for the subreaper to have reaped every process (the event that ends the test), then
    check nothing of ``tree`` is alive; the exit statuses and the output of all of them."""
    proc.wait(timeout=300)  # a hang guard only: it ends when the last process has
    output = (report.parent / "output.txt").read_text()
    assert proc.returncode == 0, output
    assert not {p for p in tree if processes.alive(p)}, (
        f"alive after their subreaper ended:\n{processes.describe(tree)}"
    )
    return reaped(report)[1], output


def _lines(output: str) -> list[str]:
    """The lines of the semidepth process (not torchrun's log)."""
    return [line for line in output.splitlines() if line.startswith("semidepth")]


@pytest.mark.parametrize("how", ["kill -9 of torchrun", "SIGTERM to the job"])
def test_a_torchrun_run_whose_launcher_ends_checkpoints_and_exits_143(tiny_cache, tmp_path, how):
    """torchrun starts its processes detached (setsid): killed, it would leave them training.
    Its death reaches them as one SIGTERM however many times the kernel reports it (once per
    launcher thread: kitbase.lifetime). A scheduler's SIGTERM to the process and to torchrun,
    which forwards another, is one stop too. The process finishes its step, checkpoints and
    exits 143, its loader worker with it."""
    run, saving, repeat = tmp_path / "run", tmp_path / "saving", tmp_path / "repeat"
    script = (
        TRAIN_MAIN
        if how == "kill -9 of torchrun"
        else f"SAVING = {str(saving)!r}\nREPEAT = {str(repeat)!r}\n" + REPEAT_MAIN
    )
    proc, report = _torchrun(
        tmp_path,
        script,
        "--out",
        str(run),
        "--cache",
        str(tiny_cache),
        "--max-steps",
        "10000",
        "--workers",
        "1",
        "--checkpoint-every",
        "10000",
    )
    wait_for(lambda: reaped(report)[0] is not None and steps_logged(run / "metrics.jsonl") >= 1, proc, "a step")
    launcher, trainer = reaped(report)[0], _trainer(report)
    wait_for(lambda: processes.descendants(trainer), proc, "the loader worker")
    tree = processes.descendants(launcher) | {launcher}
    if how == "kill -9 of torchrun":
        os.kill(launcher, signal.SIGKILL)
    else:  # the scheduler's SIGTERM, then torchrun's copy while the process writes its checkpoint
        os.kill(trainer, signal.SIGTERM)
        wait_for(saving.exists, proc, "the stop's checkpoint")
        os.kill(launcher, signal.SIGTERM)  # torchrun sends the process its own SIGTERM, and reaps it
    ended, output = _end_of(proc, report, tree)
    step = load_checkpoint(run / "checkpoint.pt")["step"]  # --checkpoint-every 10000: written by the stop
    stopped = [
        "semidepth train: SIGTERM received: stopping after this step with a checkpoint (SIGINT (Ctrl-C) stops "
        "at once, keeping the last checkpoint)",
        f"semidepth train: interrupted (SIGTERM) at step {step}/10000; checkpoint {run / 'checkpoint.pt'} (step "
        f"{step}); resume with: semidepth train --resume {run}",
    ]
    if how == "kill -9 of torchrun":
        assert ended[trainer] == 143, output
        assert _lines(output) == [
            f"semidepth: its launcher (pid {launcher}) ended: stopping as on SIGTERM",
            *stopped,
        ], output
    else:
        assert (
            repeat.exists() and f"Sending process {trainer} closing signal SIGTERM" in output
        )  # it came, and was taken
        assert _lines(output) == stopped, output


@pytest.mark.parametrize("where", ["importing", "before-init"])
def test_a_launcher_that_dies_before_training_starts_ends_its_process_with_one_line(tiny_cache, tmp_path, where):
    """Killed while its process imports (SIGTERM's default action still in force) or sets up
    before init_distributed: the process says so in one line and ends, with nothing left."""
    run, paused = tmp_path / "run", tmp_path / "paused"
    script = f"PAUSED = {str(paused)!r}\nWHERE = {where!r}\n" + PAUSED_MAIN
    proc, report = _torchrun(tmp_path, script, "--out", str(run), "--cache", str(tiny_cache), "--max-steps", "10")
    wait_for(lambda: paused.exists(), proc, f"the process paused ({where})")
    launcher, trainer = reaped(report)[0], _trainer(report)
    tree = processes.descendants(launcher) | {launcher}
    os.kill(launcher, signal.SIGKILL)
    ended, err = _end_of(proc, report, tree)
    mine = _lines(err)
    gone = f"semidepth: its launcher (pid {launcher}) ended: stopping as on SIGTERM"
    if where == "importing":  # nothing to clean up yet: it ends by the signal, as an unprepared process does
        assert (ended[trainer], mine) == (-signal.SIGTERM, [gone]), err
    else:
        assert (ended[trainer], mine) == (
            143,
            [gone, "semidepth train: interrupted (SIGTERM); no checkpoint was written; start the run again"],
        ), err
    assert not run.exists()  # a failed start leaves nothing


def test_a_command_with_a_pool_ends_with_a_clean_stderr(synth_drive, tmp_path):
    cfg, _ = synth_drive
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "kittiprep.cli",
            "cache",
            "--raw",
            str(cfg.out / "raw"),
            "--out",
            str(tmp_path / "c.h5"),
            "--source",
            "raw",
            "--height",
            "64",
            "--width",
            "128",
            "--jobs",
            "2",
            "--quiet",
        ],
        cwd=REPO,
        env=env(),
        capture_output=True,
        text=True,
        timeout=300,
    )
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
        (DONE / f"{os.getpid()}-{n}").touch()
        if n == FAIL:
            for _ in range(600):  # until the other worker has run a stage too (it may have none: a 60 s guard)
                if any(not f.name.startswith(f"{os.getpid()}-") for f in DONE.iterdir()):
                    break
                time.sleep(0.1)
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
    (tmp_path / "done").mkdir()
    script.write_text(
        f"import os, pathlib, time\nFAIL = {fail}\nDONE = pathlib.Path({str(tmp_path / 'done')!r})\n" + NESTED
    )
    done = subprocess.run(
        [sys.executable, str(script)], cwd=REPO, env=env(), capture_output=True, text=True, timeout=300
    )
    assert (done.returncode, done.stdout) == (0, out), done.stderr
    assert done.stderr == ""  # no worker's progress-bar lock is left to the resource tracker, killed or not
