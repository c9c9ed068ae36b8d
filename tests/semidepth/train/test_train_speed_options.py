"""The GPU step's choices as pure functions (so the CUDA paths are tested on the CPU), and their wiring."""

from __future__ import annotations

import warnings
from pathlib import Path

import pytest
import torch
from torch import nn

from semidepth.cli import build_parser
from semidepth.commands.train import config_from_args
from semidepth.testing import SyntheticStereo
from semidepth.train.checkpoint import unwrap
from semidepth.train.config import TrainConfig
from semidepth.train.loop import PHASES, StepTimer, read_metrics
from semidepth.train.runtime import (
    BF16,
    CPU_AUTO_WORKERS,
    FP16,
    FP32,
    adam_options,
    auto_workers,
    autocast,
    backend_flags,
    ignore_stop_signals,
    loader_options,
    make_scaler,
    process_settings,
    resolve_precision,
    use_channels_last,
)
from semidepth.train.session import read_config, train, write_config


@pytest.mark.parametrize(
    "requested, device, bf16, expected",
    [
        ("auto", "cpu", False, FP32),
        ("auto", "cpu", True, FP32),
        ("fp32", "cpu", False, FP32),
        ("bf16", "cpu", False, BF16),
        ("auto", "cuda", True, BF16),
        ("auto", "cuda", False, FP16),
        ("bf16", "cuda", True, BF16),
        ("fp16", "cuda", True, FP16),
        ("fp32", "cuda", True, FP32),
    ],
)
def test_precision_choices(requested, device, bf16, expected):
    assert resolve_precision(requested, device, bf16) == expected


def test_precision_refusals():
    with pytest.raises(ValueError, match="'fp16' needs a CUDA device"):
        resolve_precision("fp16", "cpu", True)
    with pytest.raises(ValueError, match="does not support bfloat16"):
        resolve_precision("bf16", "cuda", False)
    with pytest.raises(ValueError, match="expected one of"):
        resolve_precision("fp8", "cuda", True)


def test_only_fp16_gets_a_gradient_scaler_and_autocast_uses_the_dtype():
    assert FP16.grad_scaler and not BF16.grad_scaler and not FP32.grad_scaler
    assert make_scaler(BF16, "cuda") is None and make_scaler(FP32, "cpu") is None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # "CUDA is not available. Disabling" on a CPU-only machine
        assert isinstance(make_scaler(FP16, "cuda"), torch.amp.GradScaler)
    conv = nn.Conv2d(3, 4, 3)
    x = torch.rand(1, 3, 8, 8)
    with autocast(BF16, "cpu"):
        assert conv(x).dtype == torch.bfloat16
    with autocast(FP32, "cpu"):
        assert conv(x).dtype == torch.float32


@pytest.mark.parametrize(
    "device, cpus, local, expected",
    [
        ("cuda", 16, 1, 8),
        ("cuda", 4, 1, 3),
        ("cuda", 16, 8, 1),
        ("cuda", 1, 1, 1),
        ("cuda", None, 1, 1),
        ("cuda", 16, 2, 7),
        ("cpu", 16, 1, CPU_AUTO_WORKERS),
        ("cpu", 2, 1, CPU_AUTO_WORKERS),
    ],
)
def test_auto_workers(device, cpus, local, expected):
    assert auto_workers(device, cpus, local) == expected


def test_loader_options():
    assert loader_options(0, "cpu") == {"num_workers": 0, "pin_memory": False}
    assert loader_options(8, "cuda") == {
        "num_workers": 8,
        "pin_memory": True,
        "persistent_workers": True,
        "prefetch_factor": 4,
        "worker_init_fn": ignore_stop_signals,
    }
    assert loader_options(1, "cpu")["persistent_workers"]


def test_device_choices():
    assert use_channels_last("auto", "cuda") and use_channels_last("channels-last", "cpu")
    assert not use_channels_last("contiguous", "cuda")
    assert adam_options("cuda") == {"fused": True} == adam_options("cpu") and adam_options("mps") == {}
    assert backend_flags("cuda", False).cudnn_benchmark and not backend_flags("cuda", True).cudnn_benchmark
    assert not backend_flags("cpu", False).cudnn_benchmark
    with pytest.raises(ValueError, match="memory format"):
        use_channels_last("nhwc", "cuda")


def test_process_settings_are_restored():
    before = (torch.backends.cudnn.benchmark, torch.are_deterministic_algorithms_enabled(), torch.get_num_threads())
    with process_settings(backend_flags("cuda", False), threads=1):
        assert torch.backends.cudnn.benchmark and torch.get_num_threads() == 1
    with process_settings(backend_flags("cuda", True)):
        assert torch.are_deterministic_algorithms_enabled() and not torch.backends.cudnn.benchmark
    assert (
        torch.backends.cudnn.benchmark,
        torch.are_deterministic_algorithms_enabled(),
        torch.get_num_threads(),
    ) == before


def test_step_timer_phases_in_order_and_summing_to_the_step():
    timer = StepTimer(torch.device("cpu"))
    for phase in PHASES:
        torch.randn(200, 200) @ torch.randn(200, 200)
        timer.mark(phase)
    split = timer.split()
    assert list(split) == [f"{p}_s" for p in PHASES] and all(v > 0 for v in split.values())
    assert sum(split.values()) == pytest.approx(timer.host_seconds, rel=1e-6)
    with pytest.raises(ValueError, match="expected phase 'prep', got 'forward'"):
        other = StepTimer(torch.device("cpu"))
        other.mark("data")
        other.mark("forward")


def test_unwrap_sees_through_torch_compile():
    net = nn.Linear(2, 2)
    assert unwrap(torch.compile(net)) is net


def test_speed_flags_map_to_the_config_and_resume_may_change_them(tmp_path):
    args = build_parser().parse_args(
        [
            "train",
            "--out",
            str(tmp_path / "r"),
            "--cache",
            "d.h5",
            "--precision",
            "bf16",
            "--workers",
            "auto",
            "--compile",
            "on",
            "--memory-format",
            "channels-last",
            "--deterministic",
            "--threads",
            "2",
        ]
    )
    cfg, _ = config_from_args(args)
    assert (cfg.precision, cfg.workers, cfg.compile, cfg.memory_format, cfg.deterministic, cfg.threads) == (
        "bf16",
        None,
        "on",
        "channels-last",
        True,
        2,
    )
    with pytest.raises(SystemExit):  # no alias of --precision fp32, no --compile auto
        build_parser().parse_args(["train", "--out", "r", "--cache", "d", "--no-amp"])
    with pytest.raises(SystemExit):
        build_parser().parse_args(["train", "--out", "r", "--cache", "d", "--compile", "auto"])
    assert config_from_args(build_parser().parse_args(["train", "--out", "r", "--cache", "d"]))[0].compile == "off"
    run_dir = tmp_path / "old"
    run_dir.mkdir()
    write_config(TrainConfig(out=run_dir, cache=Path("d.h5")))
    resumed, _ = config_from_args(
        build_parser().parse_args(
            ["train", "--resume", str(run_dir), "--compile", "off", "--workers", "3", "--memory-format", "contiguous"]
        )
    )
    assert (resumed.compile, resumed.workers, resumed.memory_format) == ("off", 3, "contiguous")
    with pytest.raises(ValueError, match="--precision"):
        config_from_args(build_parser().parse_args(["train", "--resume", str(run_dir), "--precision", "fp32"]))


def test_config_validation(tmp_path):
    for bad in (
        dict(precision="half"),
        dict(workers=-1),
        dict(compile=True),
        dict(compile="auto"),
        dict(memory_format="nhwc"),
        dict(threads=0),
        dict(deterministic=1),
    ):
        with pytest.raises(ValueError, match="TrainConfig"):
            TrainConfig(out=tmp_path, **bad)
    with pytest.raises(ValueError, match=r"unknown keys \['amp'\]"):
        TrainConfig.from_dict(TrainConfig(out=tmp_path).to_dict() | {"amp": True})
    write_config(TrainConfig(out=tmp_path, workers=None, threads=None))
    assert read_config(tmp_path).workers is None


def tiny(out: Path, **kw) -> TrainConfig:
    return TrainConfig(
        out=out,
        max_steps=2,
        batch_size=2,
        height=64,
        width=128,
        encoder="resnet18",
        decoder_channels=2,
        checkpoint_every=2,
        progress=False,
        device="cpu",
        workers=0,
        **kw,
    )


def test_channels_last_and_bf16_autocast_train_on_the_cpu(tmp_path):
    ds = SyntheticStereo(4, 64, 128, seed=0)
    runs = {
        name: train(tiny(tmp_path / name, **kw), ds, tensorboard=False)
        for name, kw in (
            ("fp32", dict(precision="fp32", memory_format="contiguous")),
            ("fp32-cl", dict(precision="fp32", memory_format="channels-last")),
            ("bf16-cl", dict(precision="bf16", memory_format="channels-last")),
        )
    }
    m = {name: read_metrics(r.run_dir / "metrics.jsonl") for name, r in runs.items()}
    assert all([r["step"] for r in v] == [1, 2] for v in m.values())
    assert all(set(f"{p}_s" for p in PHASES) <= set(r) for r in m["bf16-cl"])
    # channels-last computes what contiguous computes (up to summation order) ...
    for x, y in zip(m["fp32"], m["fp32-cl"]):
        assert x["total"] == pytest.approx(y["total"], rel=1e-4)
    # ... and bf16 rounding moves the first loss (same data, same weights) by a little only.
    assert m["bf16-cl"][0]["total"] == pytest.approx(m["fp32"][0]["total"], rel=0.05)
    assert m["bf16-cl"][0]["total"] != m["fp32"][0]["total"]
    assert runs["fp32-cl"].net.encoder.conv1[0].weight.is_contiguous(memory_format=torch.channels_last)
    assert not runs["fp32"].net.encoder.conv1[0].weight.is_contiguous(memory_format=torch.channels_last)
