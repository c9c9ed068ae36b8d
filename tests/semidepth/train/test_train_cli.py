"""``semidepth train``: arguments -> TrainConfig, resume rules, errors; and a run on a real cache."""

from __future__ import annotations

import os
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import pytest
import torch

from semidepth.cli import build_parser, main
from semidepth.commands.train import config_from_args
from semidepth.train.config import AugmentConfig, TrainConfig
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
    with pytest.raises(
        ValueError, match="multiple of 64.*the cache's resolution is 100x128: pass --height and --width"
    ):
        config_from_args(parse("--out", str(tmp_path / "r"), "--cache", str(cache)))


def test_flags_map_to_the_config(tmp_path):
    args = parse(
        "--out",
        str(tmp_path / "r"),
        "--cache",
        "d.h5",
        "--epochs",
        "3",
        "--max-steps",
        "40",
        "--no-lr",
        "--mode",
        "supervised",
        "--lidar-weight",
        "15",
        "--encoder",
        "resnet18",
        "--batch-size",
        "4",
        "--height",
        "128",
        "--width",
        "256",
        "--seed",
        "9",
        "--checkpoint-every",
        "10",
        "--workers",
        "2",
        "--device",
        "cpu",
        "--precision",
        "fp32",
        "--no-augment",
        "--quiet",
        "--lr",
        "2e-4",
    )
    cfg, _ = config_from_args(args)
    assert cfg == TrainConfig(
        out=tmp_path / "r",
        cache=Path("d.h5"),
        epochs=3,
        max_steps=40,
        use_lr=False,
        mode="supervised",
        lidar_weight=15.0,
        encoder="resnet18",
        batch_size=4,
        height=128,
        width=256,
        seed=9,
        checkpoint_every=10,
        workers=2,
        device="cpu",
        precision="fp32",
        augment=AugmentConfig(enabled=False),
        progress=False,
        lr=2e-4,
    )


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
        [
            sys.executable,
            "-m",
            "kittiprep.cli",
            "cache",
            "--raw",
            str(synth.out / "raw"),
            "--annotated",
            str(synth.out / "data_depth_annotated"),
            "--out",
            str(cache),
            "--height",
            "64",
            "--width",
            "128",
            "--jobs",
            "1",
            "--quiet",
        ],
        cwd=REPO,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert built.returncode == 0, built.stderr
    run_dir = tmp_path / "run"
    cmd = [sys.executable, "-m", "semidepth.cli", "train"]
    trained = subprocess.run(
        [
            *cmd,
            "--cache",
            str(cache),
            "--out",
            str(run_dir),
            "--epochs",
            "1",
            "--batch-size",
            "2",
            "--height",
            "64",
            "--width",
            "128",
            "--encoder",
            "resnet18",
            "--checkpoint-every",
            "1",
            "--quiet",
        ],
        cwd=REPO,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert trained.returncode == 0, trained.stderr
    assert "trained 1/1 steps" in trained.stdout  # the drive has two annotated frames: one batch of 2
    assert (run_dir / "checkpoint.pt").is_file() and (run_dir / "depth_net.pt").is_file()
    resumed = subprocess.run(
        [*cmd, "--resume", str(run_dir), "--quiet"], cwd=REPO, env=env, capture_output=True, text=True, timeout=300
    )
    assert resumed.returncode == 0, resumed.stderr
    assert "resumed at step 1" in resumed.stdout and "trained 1/1 steps" in resumed.stdout


class TinyDepth(torch.nn.Module):
    """A stand-in for the DepthNet: one 3x3 convolution, four scales of inverse depth in (0, 0.3)."""

    def __init__(self) -> None:
        super().__init__()
        self.conv = torch.nn.Conv2d(3, 1, 3, padding=1)

    def forward(self, images: torch.Tensor) -> list[torch.Tensor]:
        rho = 0.3 * torch.sigmoid(self.conv(images))
        return [torch.nn.functional.avg_pool2d(rho, 2**s) if s else rho for s in range(4)]


def test_max_steps_alone_bounds_the_run(raw_cache, tmp_path):
    """``semidepth train --max-steps 200 --batch-size 4`` on a 12-sample cache: 200 steps, past the 25 epochs x 3
    batches = 75 the default epochs would allow, with the schedule over the 200. The run is the trainer's loop over
    the cache's batches, in the session's order; a one-layer network stands in for the DepthNet to keep it fast."""
    from torch.utils.data import BatchSampler, DataLoader

    from semidepth.data.dataset import CacheDataset
    from semidepth.data.sample import IndexBatches
    from semidepth.train.checkpoint import Position
    from semidepth.train.data import ResumableSampler
    from semidepth.train.loop import Bookkeeping, DataFeed, StepSchedule, TrainStep, make_loss_fn, run
    from semidepth.train.session import loss_formulas, loss_weights

    config, _ = config_from_args(
        parse(
            "--cache",
            str(raw_cache),
            "--out",
            str(tmp_path / "run"),
            "--max-steps",
            "200",
            "--batch-size",
            "4",
            "--mode",
            "supervised",
        )
    )  # no photometric terms: fast
    assert (config.epochs, config.max_steps, config.height, config.width) == (None, 200, 64, 128)
    dataset = CacheDataset(raw_cache)
    sampler = ResumableSampler(len(dataset), config.batch_size, config.seed)
    total = config.total_steps(sampler.batches_per_epoch)
    assert (len(dataset), sampler.batches_per_epoch, total) == (12, 3, 200)
    schedule = StepSchedule.from_fractions(config.lr, total, config.lr_milestones, config.lr_gamma)
    model = TinyDepth()
    optimizer = torch.optim.Adam(model.parameters(), lr=config.lr)
    loader = DataLoader(IndexBatches(dataset), batch_size=None, sampler=BatchSampler(sampler, 4, drop_last=True))
    records, checkpoints = [], []

    class Records:
        def log_step(self, record):
            records.append(record)

        def wants_images(self, step):
            return False

    step = TrainStep(model, optimizer, make_loss_fn(loss_weights(config), loss_formulas(config)), torch.device("cpu"))
    books = Bookkeeping(checkpoints.append, config.checkpoint_every, logger=Records())
    final = run(step, DataFeed(loader, sampler), schedule, books)
    assert final == Position(step=200, epoch=66, batch_in_epoch=2) and checkpoints == [final]  # 200 = 66 x 3 + 2
    assert [r["step"] for r in records] == list(range(1, 201)) and records[-1]["epoch"] == 66
    lr = [r["lr"] for r in records]  # halved after 120 and after 160 of the 200 steps
    assert lr[119] == 1e-4 and lr[120] == 5e-5 and lr[159] == 5e-5 and lr[160] == 2.5e-5
