"""``semidepth train``: arguments -> TrainConfig, resume rules, errors; and a run on a real cache."""

from __future__ import annotations

import os
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import pytest

from semidepth.cli import build_parser, main
from semidepth.commands.train import config_from_args
from semidepth.train.config import AugmentConfig, TrainConfig
from semidepth.train.logging import read_metrics
from semidepth.train.session import read_config, write_config

REPO = Path(__file__).resolve().parents[3]


def parse(*argv: str):
    return build_parser().parse_args(["train", *argv])


def test_new_run_defaults_are_train_configs(tmp_path):
    cfg, resume = config_from_args(parse("--out", str(tmp_path / "r"), "--cache", "data.h5"))
    assert not resume
    assert cfg == TrainConfig(out=tmp_path / "r", cache=Path("data.h5"))


def test_a_new_run_trains_at_the_cache_resolution(tmp_path):
    from kittiprep.cache.file import create_file, edit_file
    from kittiprep.cache.schema import SCHEMA_VERSION

    cache = tmp_path / "small.h5"
    with create_file(cache) as f:
        f.attrs.update(schema_version=SCHEMA_VERSION, height=64, width=128)
    cfg, _ = config_from_args(parse("--out", str(tmp_path / "r"), "--cache", str(cache)))
    assert (cfg.height, cfg.width) == (64, 128)  # not upsampled to 256 x 512
    cfg, _ = config_from_args(parse("--out", str(tmp_path / "r"), "--cache", str(cache), "--height", "128"))
    assert (cfg.height, cfg.width) == (128, 128)
    with edit_file(cache) as f:
        f.attrs["height"] = 100
    with pytest.raises(ValueError, match="multiple of 64.*the cache's resolution is 100x128: pass --height and --width"):
        config_from_args(parse("--out", str(tmp_path / "r"), "--cache", str(cache)))


def test_flags_map_to_the_config(tmp_path):
    args = parse("--out", str(tmp_path / "r"), "--cache", "d.h5", "--epochs", "3", "--max-steps", "40", "--no-lr",
                 "--mode", "supervised", "--lidar-weight", "15", "--encoder", "resnet18", "--batch-size", "4",
                 "--height", "128", "--width", "256", "--seed", "9", "--checkpoint-every", "10", "--workers", "2",
                 "--device", "cpu", "--no-amp", "--no-augment", "--quiet", "--lr", "2e-4")
    cfg, _ = config_from_args(args)
    assert cfg == TrainConfig(out=tmp_path / "r", cache=Path("d.h5"), epochs=3, max_steps=40, use_lr=False,
                              mode="supervised", lidar_weight=15.0, encoder="resnet18", batch_size=4, height=128,
                              width=256, seed=9, checkpoint_every=10, workers=2, device="cpu", precision="fp32",
                              augment=AugmentConfig(enabled=False), progress=False, lr=2e-4)


def test_resume_reads_config_json_and_allows_runtime_options_only(tmp_path):
    run_dir = tmp_path / "r"
    run_dir.mkdir()
    original = TrainConfig(out=run_dir, cache=tmp_path / "d.h5", epochs=2, encoder="resnet18")
    write_config(original)
    assert read_config(run_dir) == original
    cfg, resume = config_from_args(parse("--resume", str(run_dir), "--workers", "3", "--quiet"))
    assert resume and cfg == replace(original, workers=3, progress=False)
    moved, _ = config_from_args(parse("--resume", str(run_dir), "--cache", str(tmp_path / "moved.h5")))
    assert moved.cache == tmp_path / "moved.h5"
    with pytest.raises(ValueError, match="--epochs, --no-lr"):
        config_from_args(parse("--resume", str(run_dir), "--epochs", "5", "--no-lr"))


def test_errors_are_reported_with_exit_code_2(tmp_path, capsys):
    assert main(["train", "--out", str(tmp_path / "r")]) == 2
    assert "--cache is required" in capsys.readouterr().err
    assert main(["train", "--out", str(tmp_path / "r"), "--cache", str(tmp_path / "none.h5")]) == 2
    assert "no such file" in capsys.readouterr().err
    assert main(["train", "--resume", str(tmp_path / "nothing")]) == 2
    assert "not a run folder" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        parse("--out", "a", "--resume", "b")
    with pytest.raises(SystemExit):
        main(["--version"])
    assert capsys.readouterr().out.startswith("semidepth ")


def test_train_and_resume_on_a_real_cache(synth_drive, tmp_path):
    """`kittiprep cache` on the synthetic drive, then `semidepth train` and `--resume` as subprocesses."""
    pytest.importorskip("semidepth.data.dataset", reason="semidepth.data.dataset (CacheDataset) has not landed yet")
    pytest.importorskip("kittiprep.cache.build", reason="the `kittiprep cache` builder has not landed yet")
    synth, _ = synth_drive
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    cache = tmp_path / "data.h5"
    built = subprocess.run(
        [sys.executable, "-m", "kittiprep.cli", "cache", "--raw", str(synth.out / "raw"), "--annotated",
         str(synth.out / "data_depth_annotated"), "--out", str(cache), "--height", "64", "--width", "128",
         "--jobs", "1", "--quiet"], cwd=REPO, env=env, capture_output=True, text=True, timeout=300)
    assert built.returncode == 0, built.stderr
    run_dir = tmp_path / "run"
    cmd = [sys.executable, "-m", "semidepth.cli", "train"]
    trained = subprocess.run(
        [*cmd, "--cache", str(cache), "--out", str(run_dir), "--epochs", "1", "--batch-size", "2", "--height", "64",
         "--width", "128", "--encoder", "resnet18", "--checkpoint-every", "1", "--quiet"],
        cwd=REPO, env=env, capture_output=True, text=True, timeout=300)
    assert trained.returncode == 0, trained.stderr
    assert "trained 1/1 steps" in trained.stdout  # the drive has two annotated frames: one batch of 2
    assert (run_dir / "checkpoint.pt").is_file() and (run_dir / "depth_net.pt").is_file()
    resumed = subprocess.run([*cmd, "--resume", str(run_dir), "--quiet"], cwd=REPO, env=env, capture_output=True,
                             text=True, timeout=300)
    assert resumed.returncode == 0, resumed.stderr
    assert "resumed at step 1" in resumed.stdout and "trained 1/1 steps" in resumed.stdout


def test_max_steps_alone_bounds_the_run(raw_cache, tmp_path, capsys):
    """200 steps on a 12-sample cache, batch 4: past the 25 epochs x 3 batches = 75 steps the default epochs would allow."""
    run_dir = tmp_path / "run"
    assert main(["train", "--cache", str(raw_cache), "--out", str(run_dir), "--max-steps", "200", "--batch-size", "4",
                 "--encoder", "resnet18", "--device", "cpu", "--quiet"]) == 0
    assert "trained 200/200 steps" in capsys.readouterr().out
    records = [r for r in read_metrics(run_dir / "metrics.jsonl") if "total" in r]
    assert [r["step"] for r in records] == list(range(1, 201)) and records[-1]["epoch"] == 66  # 199 // 3
    lr = [r["lr"] for r in records]  # the schedule follows the 200 steps: halved after 120 and 160
    assert lr[119] == 1e-4 and lr[120] == 5e-5 and lr[159] == 5e-5 and lr[160] == 2.5e-5
    assert read_config(run_dir).epochs is None
