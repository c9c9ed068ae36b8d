"""Continuing a finished run to more steps (``--resume RUN --max-steps N``), starting a new run from a
model (``--init-from``) and from ImageNet weights (``--pretrained``), through the trainer and its command line."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import pytest
import torch

from semidepth.cli import build_parser, main
from semidepth.commands.train import config_from_args
from semidepth.models import ImageNetResNet, read_model_file
from semidepth.models.imagenet_weights import IMAGENET_WEIGHTS
from semidepth.testing import SyntheticStereo
from semidepth.train.checkpoint import continuation, extended
from semidepth.train.config import TrainConfig
from semidepth.train.loop import read_metrics
from semidepth.train.session import read_config, train, write_config

# 6 samples in batches of 2: 3 batches per epoch.
SAMPLES, BATCH = 6, 2


@pytest.fixture(scope="module")
def stereo() -> SyntheticStereo:
    return SyntheticStereo(SAMPLES, 64, 128, seed=1, density=0.05)


def _config(out, **kw) -> TrainConfig:
    base = dict(
        out=out,
        max_steps=4,
        batch_size=BATCH,
        height=64,
        width=128,
        encoder="resnet18",
        decoder_channels=2,
        checkpoint_every=2,
        seed=3,
        progress=False,
        workers=0,
        device="cpu",
        precision="fp32",
    )
    return TrainConfig(**(base | kw))


def _lrs(run_dir) -> list[float]:
    return [r["lr"] for r in read_metrics(run_dir / "metrics.jsonl")]


def test_continuing_keeps_the_schedules_milestones_and_matches_one_run(stereo, tmp_path):
    short = train(_config(tmp_path / "run"), stereo, tensorboard=False)
    assert (short.position.step, short.total_steps) == (4, 4)
    # Milestones at 60% and 80% of 4 steps: steps 2 and 3 (0-based) start at half and a quarter the rate.
    assert _lrs(tmp_path / "run") == [1e-4, 1e-4, 5e-5, 2.5e-5]

    more = train(extended(read_config(tmp_path / "run"), 7), stereo, resume=True, tensorboard=False)
    assert (more.resumed_from, more.position.step, more.total_steps) == (4, 7, 7)
    assert _lrs(tmp_path / "run") == [1e-4, 1e-4, 5e-5] + [2.5e-5] * 4  # the rate the run had reached, not a restart
    assert read_config(tmp_path / "run") == _config(tmp_path / "run", max_steps=7, lr_schedule_steps=4)

    # The same as one 7-step run whose milestones are laid over 4 steps: losses and weights.
    whole = train(_config(tmp_path / "whole", max_steps=7, lr_schedule_steps=4), stereo, tensorboard=False)
    a, b = read_metrics(tmp_path / "run" / "metrics.jsonl"), read_metrics(tmp_path / "whole" / "metrics.jsonl")
    assert [(r["step"], r["epoch"], r["lr"]) for r in a] == [(r["step"], r["epoch"], r["lr"]) for r in b]
    assert all(math.isclose(ra["total"], rb["total"], rel_tol=1e-5) for ra, rb in zip(a, b))
    wa, wb = more.net.state_dict(), whole.net.state_dict()
    assert all(torch.allclose(wa[k], wb[k], rtol=1e-5, atol=1e-7) for k in wa)

    # Again, from a continued run: the milestones stay where the first run put them.
    again = train(extended(read_config(tmp_path / "run"), 9), stereo, resume=True, tensorboard=False)
    assert again.position.step == 9 and _lrs(tmp_path / "run")[-2:] == [2.5e-5, 2.5e-5]
    assert read_config(tmp_path / "run").lr_schedule_steps == 4


def test_continuation_rules(tmp_path):
    by_epochs = _config(tmp_path / "r", max_steps=None, epochs=2)  # 2 x 3 batches = 6 steps
    assert continuation(by_epochs, by_epochs, 3) is by_epochs  # a plain --resume
    longer = continuation(extended(by_epochs, 10), by_epochs, 3)
    assert (longer.epochs, longer.max_steps, longer.lr_schedule_steps) == (None, 10, 6)
    assert continuation(extended(longer, 12), longer, 3).lr_schedule_steps == 6
    with pytest.raises(
        ValueError,
        match=r"--max-steps 5: the run in .*r is 6 steps long; --resume with --max-steps "
        r"continues a run to more steps \(N >= 6\), it does not shorten one",
    ):
        continuation(extended(by_epochs, 5), by_epochs, 3, tmp_path / "r")


def test_the_command_line_continues_a_run(tmp_path):
    run_dir = tmp_path / "r"
    run_dir.mkdir()
    original = _config(run_dir, cache=tmp_path / "d.h5")
    write_config(original)
    args = build_parser().parse_args(["train", "--resume", str(run_dir), "--max-steps", "40", "--quiet"])
    cfg, resume = config_from_args(args)
    assert resume and cfg == replace(original, epochs=None, max_steps=40, progress=False)
    with pytest.raises(ValueError, match=r"not --epochs"):
        config_from_args(build_parser().parse_args(["train", "--resume", str(run_dir), "--epochs", "40"]))


def test_init_from_starts_a_new_run_from_a_models_weights(stereo, tmp_path):
    first = train(_config(tmp_path / "first", max_steps=2), stereo, tensorboard=False)
    source = read_model_file(first.model)
    second = train(_config(tmp_path / "second", max_steps=1, init_from=first.model, seed=4), stereo, tensorboard=False)
    assert second.resumed_from is None and second.position.step == 1
    assert _lrs(tmp_path / "second") == [1e-4]  # a fresh schedule
    description = read_model_file(second.model).description
    assert description.initialised_from == {"model": str(first.model)}
    # One step from the source's weights: every weight moved a little from there, none is the seed's.
    scratch = train(_config(tmp_path / "scratch", max_steps=1, seed=4), stereo, tensorboard=False)
    wa, ws, w0 = second.net.state_dict(), scratch.net.state_dict(), source.net.state_dict()
    key = "encoder.conv1.0.weight"
    assert (wa[key] - w0[key]).abs().max() < 1e-3 < (wa[key] - ws[key]).abs().max()


def test_init_from_another_network_is_one_line_and_writes_nothing(stereo, tmp_path, capsys):
    first = train(_config(tmp_path / "first", max_steps=1), stereo, tensorboard=False)
    with pytest.raises(
        ValueError,
        match=r"--init-from .*depth_net.pt: another network than this run's: encoder "
        r"'resnet18' \(the run: 'resnet50'\)",
    ):
        train(_config(tmp_path / "second", encoder="resnet50", init_from=first.model), stereo, tensorboard=False)
    assert not (tmp_path / "second").exists()


def test_pretrained_run_records_imagenet_weights_and_normalises(stereo, tmp_path, monkeypatch):
    monkeypatch.setenv("TORCH_HOME", str(tmp_path / "torch"))
    torch.manual_seed(9)
    published = ImageNetResNet("tv-resnet18").state_dict()
    path = IMAGENET_WEIGHTS["tv-resnet18"].cache_path()
    path.parent.mkdir(parents=True)
    torch.save(published, path)
    result = train(
        _config(tmp_path / "tv", max_steps=1, encoder="tv-resnet18", pretrained=True), stereo, tensorboard=False
    )
    model = read_model_file(result.model)
    assert model.net.config.input_normalisation == "imagenet"
    assert model.description.initialised_from == {"encoder": "imagenet", "weights": IMAGENET_WEIGHTS["tv-resnet18"].url}
    moved = (model.net.encoder.conv1.weight - published["conv1.weight"]).abs().max()
    assert 0 < moved < 1e-3  # one step from the published weights


def test_pretrained_flags_on_the_command_line(tmp_path, capsys):
    args = build_parser().parse_args(
        [
            "train",
            "--out",
            str(tmp_path / "r"),
            "--cache",
            "d.h5",
            "--height",
            "64",
            "--width",
            "128",
            "--encoder",
            "tv-resnet50",
            "--pretrained",
            "--init-from",
            "m.pt",
        ]
    )
    cfg, _ = config_from_args(args)
    assert (cfg.encoder, cfg.pretrained, cfg.init_from) == ("tv-resnet50", True, Path("m.pt").resolve())
    assert (
        main(
            [
                "train",
                "--out",
                str(tmp_path / "r"),
                "--cache",
                "d.h5",
                "--height",
                "64",
                "--width",
                "128",
                "--encoder",
                "resnet18",
                "--pretrained",
            ]
        )
        == 2
    )
    assert (
        "TrainConfig.pretrained: ImageNet weights exist for tv-resnet18 and tv-resnet50, not resnet18"
        in capsys.readouterr().err
    )


def test_pretrained_offline_on_the_command_line_is_one_line_rc_2_and_writes_nothing(
    raw_cache, tmp_path, monkeypatch, capsys
):
    import urllib.error

    def no_network(*args, **kwargs):
        raise urllib.error.URLError(OSError(101, "Network is unreachable"))

    monkeypatch.setenv("TORCH_HOME", str(tmp_path / "torch"))
    monkeypatch.setattr(torch.hub, "download_url_to_file", no_network)
    run_dir = tmp_path / "run"
    assert (
        main(
            [
                "train",
                "--cache",
                str(raw_cache),
                "--out",
                str(run_dir),
                "--encoder",
                "tv-resnet18",
                "--pretrained",
                "--max-steps",
                "1",
                "--batch-size",
                "2",
                "--device",
                "cpu",
                "--workers",
                "0",
                "--quiet",
            ]
        )
        == 2
    )
    err = capsys.readouterr().err.strip().splitlines()
    target = tmp_path / "torch" / "hub" / "checkpoints" / "resnet18-f37072fd.pth"
    assert err == [
        f"semidepth train: error: ImageNet weights for tv-resnet18: download failed (URLError: [Errno 101] "
        f"Network is unreachable); fetch https://download.pytorch.org/models/resnet18-f37072fd.pth on a "
        f"machine with network and place it at {target} (torch's cache, under $TORCH_HOME)"
    ]
    assert not run_dir.exists()
