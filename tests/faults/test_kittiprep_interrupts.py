"""kittiprep commands under Ctrl-C and SIGTERM: one line, exit 130 / 143, nothing partial that looks
finished, nothing that blocks the rerun, no worker left; audit-occlusions' per-output lock."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import h5py
import pytest

import kittiprep.audit.run as audit_run
import kittiprep.project.run as project_run
import kittiprep.synth.drive as synth_drive_module
from kitbase.run_lock import lock_path_for, run_lock
from kittiprep.cache.writer import CacheWriter, partial_path
from kittiprep.cli import INTERRUPTED, main
from kittiprep.io.images import is_complete_depth_png
from kittiprep.io.layout import DrivePaths, audit_folder
from kittiprep.testing import replicate_drive
from tests.faults import processes
from tests.faults.harness import REPO, env, wait_for
from tests.faults.processes import GRACE


def _after(n: int, real, signum: int | None = None):
    """``real`` that raises KeyboardInterrupt (or sends itself ``signum``) on its ``n``-th call."""
    calls = []

    def wrapped(*args, **kwargs):
        calls.append(1)
        if len(calls) == n:
            if signum is None:
                raise KeyboardInterrupt
            os.kill(os.getpid(), signum)  # a real signal: the handler kittiprep.cli installs raises
        return real(*args, **kwargs)

    return wrapped


def _hidden(folder: Path) -> list[Path]:
    return [p for p in folder.rglob(".*")]


def test_ctrl_c_in_project_keeps_only_complete_maps_and_the_rerun_finishes(synth_drive, tmp_path, capsys, monkeypatch):
    cfg, _ = synth_drive
    drive = cfg.out / "raw" / cfg.date / cfg.drive_name
    out = tmp_path / "out"
    args = ["project", "--drive", str(drive), "--out", str(out), "--jobs", "1", "--quiet"]
    monkeypatch.setattr(project_run, "frame_maps", _after(4, project_run.frame_maps))
    assert main(args) == 130
    assert capsys.readouterr().err == f"kittiprep project: interrupted (SIGINT); {INTERRUPTED}\n"
    maps = out / cfg.drive_name / "proj_depth" / "velodyne_raw"
    written = sorted(maps.rglob("*.png"))
    assert 0 < len(written) < 24 and all(is_complete_depth_png(p, (1242, 375)) for p in written)
    assert (
        _hidden(out) == [] and not (maps / "meta.json").exists()
    )  # no temporaries, no lock, no meta of a finished run
    monkeypatch.undo()
    assert main(args) == 0
    assert len(list(maps.rglob("*.png"))) == 24 and (maps / "meta.json").is_file()


def test_sigterm_in_cache_keeps_the_partial_for_the_rerun(synth_drive, tmp_path, capsys, monkeypatch):
    cfg, _ = synth_drive
    out = tmp_path / "c.h5"
    args = [
        "cache",
        "--raw",
        str(cfg.out / "raw"),
        "--source",
        "raw",
        "--height",
        "64",
        "--width",
        "128",
        "--jobs",
        "1",
        "--quiet",
        "--out",
        str(out),
    ]
    monkeypatch.setattr(CacheWriter, "append", _after(2, CacheWriter.append, signal.SIGTERM))
    assert main(args) == 143
    assert capsys.readouterr().err == f"kittiprep cache: interrupted (SIGTERM); {INTERRUPTED}\n"
    assert not out.exists() and not lock_path_for(out).exists()
    with h5py.File(partial_path(out), "r") as f:  # not a cache: never read as one
        assert not f.attrs.get("complete", False) and int(f.attrs["samples_done"]) == 4
    assert signal.getsignal(signal.SIGTERM) == signal.SIG_DFL  # restored after the command
    monkeypatch.undo()
    assert main(args) == 0
    assert "(4 kept from an interrupted build)" in capsys.readouterr().out


def test_ctrl_c_in_audit_and_synth_leaves_no_report_and_no_drive(synth_drive, tmp_path, capsys, monkeypatch):
    cfg, _ = synth_drive
    drive = cfg.out / "raw" / cfg.date / cfg.drive_name
    report = tmp_path / "report"
    monkeypatch.setattr(audit_run, "compare_maps", _after(2, audit_run.compare_maps))
    assert (
        main(
            [
                "audit-occlusions",
                "--drive",
                str(drive),
                "--annotated",
                str(cfg.out / "data_depth_annotated"),
                "--out",
                str(report),
                "--jobs",
                "1",
                "--figures",
                "0",
                "--quiet",
            ]
        )
        == 130
    )
    assert capsys.readouterr().err == f"kittiprep audit-occlusions: interrupted (SIGINT); {INTERRUPTED}\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == []  # no report, no folder under construction, no lock
    monkeypatch.setattr(synth_drive_module, "_render_chunk", _after(1, synth_drive_module._render_chunk))
    synth_out = tmp_path / "synth"
    assert main(["synth", "--out", str(synth_out), "--frames", "4", "--jobs", "1", "--quiet"]) == 130
    assert capsys.readouterr().err == f"kittiprep synth: interrupted (SIGINT); {INTERRUPTED}\n"
    assert list(synth_out.rglob("*_sync")) == []  # no partial drive: the rerun is not refused as "already exists"


def test_audit_holds_a_lock_per_drive_folder(synth_drive, tmp_path, capsys):
    cfg, _ = synth_drive
    root = tmp_path / "audit"
    folder = audit_folder(root, cfg.drive_name).folder
    folder.parent.mkdir(parents=True)
    with run_lock(lock_path_for(folder), folder):
        assert (
            main(
                [
                    "audit-occlusions",
                    "--drive",
                    str(cfg.out / "raw" / cfg.date / cfg.drive_name),
                    "--annotated",
                    str(cfg.out / "data_depth_annotated"),
                    "--out",
                    str(root),
                    "--jobs",
                    "1",
                    "--quiet",
                ]
            )
            == 2
        )
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"another run (pid {os.getpid()}, since " in err and f"is writing {folder}" in err
    assert not folder.exists() and folder.parent.is_dir()  # the folders that were there stay


def test_a_terminal_ctrl_c_ends_project_and_its_workers(synth_drive, tmp_path):
    """SIGINT to the whole process group, as a terminal sends it: the command and its loky workers end."""
    cfg, _ = synth_drive
    drive = replicate_drive(DrivePaths(cfg.out / "raw" / cfg.date / cfg.drive_name), tmp_path / "raw", 300)
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "kittiprep.cli",
            "project",
            "--drive",
            str(drive.root),
            "--out",
            str(out),
            "--jobs",
            "2",
            "--quiet",
        ],
        cwd=REPO,
        env=env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    folder = out / drive.name / "proj_depth" / "velodyne_raw" / "image_02"
    wait_for(
        lambda: len(processes.descendants(proc.pid)) >= 2 and folder.is_dir() and len(list(folder.glob("*.png"))) >= 10,
        proc,
        "two workers mid-drive",
    )
    workers = processes.descendants(proc.pid)
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert err == f"kittiprep project: interrupted (SIGINT); {INTERRUPTED}\n", (
        err
    )  # one line: no worker traceback either
    left = processes.wait_gone(workers, GRACE)  # they got the SIGINT too, and their parent is gone
    assert not left, f"alive {GRACE:.0f} s after the command ended:\n{processes.describe(left)}"
    written = list(folder.glob("*.png"))
    assert 10 <= len(written) < 300 and all(is_complete_depth_png(p, (1242, 375)) for p in written)


@pytest.fixture(autouse=True)
def _default_sigterm():
    yield
    assert (
        signal.getsignal(signal.SIGTERM) == signal.SIG_DFL
        and signal.getsignal(signal.SIGINT) == signal.default_int_handler
    )
