"""``python -m pipelines kitti`` interrupted and rerun on the real frames of ../shared/kitti_real:
Ctrl-C in training, a second pipeline on the same --out, a rerun with other settings, --restart,
several raw roots and --preset.

Training on six frames of drive 0009 (raw LiDAR targets) with a ResNet-18 at 64 x 128, one
thread, so that a step takes a fraction of a second; testing on drive 0001's frame 5.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from pipelines.__main__ import main as pipelines_main
from pipelines.kitti import parse_args, train_options
from pipelines.steps import merged_root, train_run
from semidepth.train.checkpoint import load_checkpoint
from semidepth.train.loop import read_metrics
from tests.faults.harness import env, steps_logged, wait_for
from tests.pipelines.test_kitti_real import ANNOTATED, RAW, TEST_DRIVE, TRAIN_DRIVE, _split

REPO = Path(__file__).resolve().parents[2]
STEPS = 12
OTHER_DATE, OTHER_DRIVE = "2011_09_30", "2011_09_30_drive_0016_sync"  # no OXTS, 1226 x 370 images

pytestmark = pytest.mark.skipif(
    not (RAW / OTHER_DATE / OTHER_DRIVE).is_dir(), reason=f"the real KITTI frames ({RAW}) are absent"
)


def _argv(train: Path, test: Path, out: Path, *more: str) -> list[str]:
    return [
        "kitti",
        "--raw",
        str(RAW),
        "--annotated",
        str(ANNOTATED),
        "--train-split",
        str(train),
        "--test-split",
        str(test),
        "--out",
        str(out),
        "--source",
        "raw",
        "--encoder",
        "resnet18",
        "--steps",
        str(STEPS),
        "--batch-size",
        "2",
        "--height",
        "64",
        "--width",
        "128",
        "--jobs",
        "1",
        "--threads",
        "1",
        *more,
    ]


def _steps(run_dir: Path) -> list[int]:
    return [r["step"] for r in read_metrics(run_dir / "metrics.jsonl") if "total" in r]


def test_ctrl_c_in_training_then_the_same_command_continues_bit_for_bit(tmp_path, capsys):
    train = _split(tmp_path / "train_files.txt", TRAIN_DRIVE, range(6))
    test = _split(tmp_path / "test_files.txt", TEST_DRIVE, (5,))
    work = tmp_path / "run"
    argv = _argv(train, test, work)
    proc = subprocess.Popen(
        [sys.executable, "-m", "pipelines", *argv],
        cwd=REPO,
        env=env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    try:
        wait_for(lambda: steps_logged(work / "run" / "metrics.jsonl") >= 3, proc, "the third training step")
        # A second pipeline into the same --out is refused while the first writes it, in one line.
        assert pipelines_main(argv) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and f"another run (pid {proc.pid}, since " in err, err
        assert f"is writing {work}" in err, err
        os.killpg(proc.pid, signal.SIGINT)  # Ctrl-C, as a terminal sends it
        _, err = proc.communicate(timeout=300)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err
    assert "\r" not in err  # the training's progress bar into a pipe: plain lines
    step = load_checkpoint(work / "run" / "checkpoint.pt")["step"]
    assert 3 <= step < STEPS and not (work / "run" / "depth_net.pt").exists()
    checkpoint = work / "run" / "checkpoint.pt"
    assert err.splitlines()[-1] == (
        f"python -m pipelines kitti: interrupted (SIGINT); training checkpointed at step "
        f"{step}/{STEPS} ({checkpoint}); rerun the same command to continue"
    )

    # The same command continues the run from its checkpoint: no step lost or repeated.
    assert pipelines_main(argv) == 0
    out = capsys.readouterr().out
    assert "[project] skipped: up to date" in out and "[cache] skipped: up to date" in out
    assert "[train] running (interrupted: continuing it)" in out
    assert _steps(work / "run") == list(range(1, STEPS + 1))
    # ... and ends where an uninterrupted run of the same settings ends, bit for bit.
    reference = train_run(work / "cache" / "train.h5", tmp_path / "reference", **train_options(parse_args(argv[1:])))
    done, alone = (torch.load(p, weights_only=True)["state_dict"] for p in (work / "run" / "depth_net.pt", reference))
    assert done.keys() == alone.keys() and all(torch.equal(done[k], alone[k]) for k in done)

    # Other settings are refused in one line naming the setting; the run is left as it is.
    weights = (work / "run" / "depth_net.pt").read_bytes()
    capsys.readouterr()
    assert pipelines_main(_argv(train, test, work, "--lr", "0.001")) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(
        f"python -m pipelines kitti: error: {work / 'run'}: stage 'train': "
        "settings changed (lr 0.0001 -> 0.001); redoing it replaces what an "
        "earlier run made: rerun with --restart"
    )
    assert (work / "run" / "depth_net.pt").read_bytes() == weights
    # --restart asks for it: a new run, from step 1.
    assert pipelines_main(_argv(train, test, work, "--lr", "0.001", "--restart", "--only", "train")) == 0
    assert "[train] running (settings changed (lr 0.0001 -> 0.001); redone from scratch)" in capsys.readouterr().out
    assert _steps(work / "run") == list(range(1, STEPS + 1))
    assert json.loads((work / "run" / "config.json").read_text())["lr"] == 0.001


def _root_of(tmp: Path, date: str, drive: str) -> Path:
    """A raw root holding one date's calibration and one of its drives (links to the real ones)."""
    day = tmp / date
    day.mkdir(parents=True)
    for entry in (RAW / date).iterdir():
        if entry.is_file() or entry.name == drive:
            (day / entry.name).symlink_to(entry)
    return tmp


def test_drives_of_two_dates_in_separate_roots_are_read_as_one(tmp_path, capsys):
    first, second = (
        _root_of(tmp_path / "a", "2011_09_26", TRAIN_DRIVE),
        _root_of(tmp_path / "b", OTHER_DATE, OTHER_DRIVE),
    )
    train = tmp_path / "train_files.txt"
    train.write_text(f"2011_09_26/{TRAIN_DRIVE} 0 l\n2011_09_26/{TRAIN_DRIVE} 1 l\n{OTHER_DATE}/{OTHER_DRIVE} 0 l\n")
    test = _split(tmp_path / "test_files.txt", TEST_DRIVE, (5,))
    work = tmp_path / "run"
    argv = [
        "kitti",
        "--raw",
        str(first),
        str(second),
        "--annotated",
        str(ANNOTATED),
        "--train-split",
        str(train),
        "--test-split",
        str(test),
        "--out",
        str(work),
        "--source",
        "raw",
        "--batch-size",
        "2",
        "--jobs",
        "1",
        "--only",
        "project",
    ]
    # The test drive is in neither root: its frames cannot be scored.
    assert pipelines_main(argv) == 2 and "evaluate can use none of its 1 frames" in capsys.readouterr().err
    assert not work.exists()  # the view of the roots was the only thing written, and it is gone
    (first / "2011_09_26" / TEST_DRIVE).symlink_to(RAW / "2011_09_26" / TEST_DRIVE)
    assert pipelines_main(argv) == 0
    for drive, frames in ((TRAIN_DRIVE, 2), (OTHER_DRIVE, 1)):
        maps = work / "projected" / drive / "proj_depth" / "velodyne_raw" / "image_02"
        assert len(list(maps.iterdir())) >= frames
    # A drive in two roots is refused, naming both.
    _root_of(tmp_path / "c", OTHER_DATE, OTHER_DRIVE)
    both = rf"{tmp_path / 'c' / OTHER_DATE / OTHER_DRIVE}: {second / OTHER_DATE / OTHER_DRIVE} is there too"
    with pytest.raises(ValueError, match=both):
        merged_root([second, tmp_path / "c"], tmp_path / "view2")


def test_preset_reaches_the_cpu_sized_real_data_run(tmp_path):
    base = ["--raw", str(RAW), "--annotated", str(ANNOTATED), "--train-split", "t.txt", "--test-split", "t.txt"]
    options = train_options(parse_args([*base, "--preset", "real-small", "--lr", "1e-3"]))
    assert (options["height"], options["width"], options["max_steps"], options["recipe"]) == (128, 256, 600, "released")
    assert options["lr"] == 1e-3 and options["target_resize"] == "zbuffer"
    paper = train_options(parse_args(base))
    assert (paper["height"], paper["width"]) == (256, 512) and "lr" not in paper  # TrainConfig's own 1e-4
