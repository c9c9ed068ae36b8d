"""``semidepth train`` under faults: a second run on the folder, SIGINT, SIGTERM, SIGKILL, a failed start,
a deleted checkpoint. Real subprocesses of the command for the signals (tiny network, see harness.py)."""

from __future__ import annotations

import json
import os
import signal

import pytest

from kitbase.interrupts import Terminated, terminate_raises
from semidepth.cli import main
from semidepth.train.checkpoint import load_checkpoint
from semidepth.train.loop import read_metrics
from semidepth.train.runtime import stop_on_signals
from semidepth.train.session import LOCK_NAME
from tests.faults.harness import GATE_MAIN, SAVED_MAIN, TRAIN_OPTIONS, start_train, steps_logged, wait_for

RESUME_OPTIONS = ("--quiet", "--threads", "1")


def _steps(run_dir) -> list[int]:
    return [r["step"] for r in read_metrics(run_dir / "metrics.jsonl") if "total" in r]


def test_sigint_checkpoints_prints_the_resume_command_and_a_second_run_is_refused(tiny_cache, tmp_path, capsys):
    """Ctrl-C as a terminal sends it (to the process group: the DataLoader worker gets it too)."""
    run_dir, gate = tmp_path / "run", tmp_path / "gate"
    args = ["--cache", str(tiny_cache), "--out", str(run_dir), "--max-steps", "10", "--checkpoint-every", "1000"]
    proc = start_train(tmp_path, *args, "--workers", "1", *TRAIN_OPTIONS, main=f"GATE = {str(gate)!r}\n" + GATE_MAIN)
    wait_for(lambda: steps_logged(run_dir / "metrics.jsonl") >= 1, proc, "the first step")
    # While it runs, a second run on the folder (new or resumed) is refused, naming the holder.
    for argv in (
        ["--out", str(run_dir), "--cache", str(tiny_cache), *TRAIN_OPTIONS],
        ["--resume", str(run_dir), *RESUME_OPTIONS],
    ):
        assert main(["train", *argv]) == 2
        err = capsys.readouterr().err
        assert (
            err.count("\n") == 1 and f"another run (pid {proc.pid}, since " in err and f"is writing {run_dir}" in err
        ), err
    os.killpg(proc.pid, signal.SIGINT)
    gate.touch()  # the run, waiting before its third step, goes on and stops after it
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "Traceback" not in err
    assert err.count("SIGINT received") == 1, err  # the worker ignores it (a forked one would inherit the handler)
    step = load_checkpoint(run_dir / "checkpoint.pt")["step"]  # --checkpoint-every 1000: written by the interrupt
    assert 1 <= step < 10
    assert err.splitlines()[-1] == (
        f"semidepth train: interrupted (SIGINT) at step {step}/10; checkpoint {run_dir / 'checkpoint.pt'} "
        f"(step {step}); resume with: semidepth train --resume {run_dir}"
    )
    assert _steps(run_dir) == list(range(1, step + 1)) and not (run_dir / "depth_net.pt").exists()
    assert not (run_dir / LOCK_NAME).exists()
    # The printed command finishes the run; nothing was lost or repeated.
    assert main(["train", "--resume", str(run_dir), "--workers", "0", *RESUME_OPTIONS]) == 0
    assert f"resumed at step {step}" in capsys.readouterr().out
    assert _steps(run_dir) == list(range(1, 11)) and (run_dir / "depth_net.pt").is_file()


def test_sigterm_checkpoints_and_a_sigkilled_runs_lock_is_taken_over(tiny_cache, tmp_path, capsys):
    term_dir, kill_dir = tmp_path / "term", tmp_path / "kill"
    term = start_train(
        tmp_path,
        "--cache",
        str(tiny_cache),
        "--out",
        str(term_dir),
        "--max-steps",
        "50",
        "--checkpoint-every",
        "1000",
        *TRAIN_OPTIONS,
    )
    saved = tmp_path / "saved"
    kill_args = ["--cache", str(tiny_cache), "--out", str(kill_dir), "--max-steps", "3", "--checkpoint-every", "1"]
    kill = start_train(tmp_path, *kill_args, *TRAIN_OPTIONS, main=f"SAVED = {str(saved)!r}\n" + SAVED_MAIN)
    wait_for(lambda: steps_logged(term_dir / "metrics.jsonl") >= 1, term, "the first step")
    term.send_signal(signal.SIGTERM)
    wait_for(saved.exists, kill, "the first checkpoint")
    kill.send_signal(signal.SIGKILL)
    _, err = term.communicate(timeout=120)
    kill.wait(timeout=30)
    assert term.returncode == 143, err
    assert "Traceback" not in err
    step = load_checkpoint(term_dir / "checkpoint.pt")["step"]
    assert err.splitlines()[-1].startswith(f"semidepth train: interrupted (SIGTERM) at step {step}/50; checkpoint ")
    assert _steps(term_dir) == list(range(1, step + 1))
    # kill -9 left its lock file (the kernel dropped its flock): the resume takes it over.
    assert kill.returncode == -signal.SIGKILL
    assert json.loads((kill_dir / LOCK_NAME).read_text())["pid"] == kill.pid
    assert main(["train", "--resume", str(kill_dir), *RESUME_OPTIONS]) == 0
    assert "resumed at step" in capsys.readouterr().out
    assert _steps(kill_dir) == [1, 2, 3] and not (kill_dir / LOCK_NAME).exists()


def test_a_failed_start_leaves_nothing_and_resume_needs_a_checkpoint(tiny_cache, tmp_path, capsys, tiny_net):
    run_dir = tmp_path / "run"
    new = ["train", "--cache", str(tiny_cache), "--out", str(run_dir), *TRAIN_OPTIONS]
    assert main([*new, "--batch-size", "16"]) == 2  # 12 samples
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "16" in err and "12" in err, err
    assert not run_dir.exists()  # nothing that makes the retry say "already holds a run"
    assert main([*new, "--max-steps", "1"]) == 0
    capsys.readouterr()
    assert main([*new, "--max-steps", "1"]) == 2
    assert f"{run_dir} already holds a run; continue it with --resume {run_dir}" in capsys.readouterr().err
    # --resume on a folder whose checkpoint was deleted refuses, keeping its metrics.
    (run_dir / "checkpoint.pt").unlink()
    metrics = (run_dir / "metrics.jsonl").read_bytes()
    assert main(["train", "--resume", str(run_dir), *RESUME_OPTIONS]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"{run_dir / 'checkpoint.pt'}: no such file, nothing to resume" in err
    assert (run_dir / "metrics.jsonl").read_bytes() == metrics


def test_the_first_signal_asks_a_second_sigint_stops_at_once_a_second_sigterm_changes_nothing(capsys):
    for first in (signal.SIGINT, signal.SIGTERM):
        with stop_on_signals() as request:
            os.kill(os.getpid(), first)
            assert request() and request.signum == first  # the step goes on
            assert f"{signal.Signals(first).name} received: stopping after this step" in capsys.readouterr().err
            os.kill(os.getpid(), signal.SIGTERM)  # a scheduler's repeat, or torchrun's forwarded copy
            assert request.signum == first and capsys.readouterr().err == ""
            with pytest.raises(KeyboardInterrupt):  # Ctrl-C (again)
                os.kill(os.getpid(), signal.SIGINT)
    assert (
        signal.getsignal(signal.SIGINT) == signal.default_int_handler
        and signal.getsignal(signal.SIGTERM) == signal.SIG_DFL
    )


def test_after_a_runs_sigterm_stop_the_command_ignores_repeats():
    """Once the trainer took a SIGTERM, the command's own handler (kitbase.interrupts) takes a
    repeat arriving while the command prints its last line as one, not as a new Terminated."""
    with terminate_raises():
        with stop_on_signals():
            os.kill(os.getpid(), signal.SIGTERM)
        os.kill(os.getpid(), signal.SIGTERM)  # restored to the command's handler: still a repeat
    with pytest.raises(Terminated), terminate_raises():  # a new command: its first SIGTERM raises
        os.kill(os.getpid(), signal.SIGTERM)
