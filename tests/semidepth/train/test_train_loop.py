"""The training loop end to end: it learns, it writes its outputs, and a NaN stops it with a clear message."""

from __future__ import annotations

import json
from dataclasses import replace

import pytest
import torch
from torch.utils.data import DataLoader, Dataset

from semidepth.data.sample import to_float
from semidepth.losses import LossTerms, LossWeights
from semidepth.models import load_depth_net
from semidepth.testing import SyntheticStereo
from semidepth.train.checkpoint import Checkpointer, load_checkpoint
from semidepth.train.config import TrainConfig
from semidepth.train.data import ResumableSampler
from semidepth.train.loop import (
    Bookkeeping,
    DataFeed,
    NonFiniteLossError,
    StepSchedule,
    TrainStep,
    make_loss_fn,
    read_metrics,
    run,
)
from semidepth.train.session import loss_weights, train

H, W = 64, 128


def tiny_config(out, **changes) -> TrainConfig:
    # lr 1e-4 with a short momentum memory (betas 0.5, 0.999): sigmoid outputs do not saturate.
    base = TrainConfig(
        out=out,
        batch_size=2,
        height=H,
        width=W,
        encoder="resnet18",
        betas=(0.5, 0.999),
        checkpoint_every=100,
        progress=False,
    )
    return replace(base, **changes)


def test_training_halves_the_loss_and_writes_its_outputs(tmp_path):
    ds = SyntheticStereo(8, H, W, seed=0)
    out = tmp_path / "run"
    cfg = tiny_config(out, max_steps=16, checkpoint_every=10, log_every=4, image_every=8)
    result = train(cfg, ds)
    assert result.position.step == 16 and result.total_steps == 16 and result.resumed_from is None

    records = read_metrics(out / "metrics.jsonl")
    assert [r["step"] for r in records] == list(range(1, 17))
    totals = [r["total"] for r in records]
    print("total loss", [round(t, 1) for t in totals])
    assert min(totals[-3:]) < 0.5 * totals[0]
    assert {
        "reconstruction",
        "left_right",
        "supervised",
        "smoothness",
        "data_s",
        "forward_s",
        "loss_s",
        "backward_s",
        "images_per_s",
    } <= set(records[0])
    schedule = StepSchedule.from_fractions(1e-4, 16, (0.6, 0.8), 0.5)
    assert [r["lr"] for r in records] == [schedule.lr(k) for k in range(16)]
    assert records[9]["lr"] == 1e-4 and records[10]["lr"] == 5e-5 and records[15]["lr"] == 2.5e-5
    assert [r["epoch"] for r in records] == [k // 4 for k in range(16)]  # 8 samples / batch 2

    assert json.loads((out / "config.json").read_text()) == cfg.to_dict()
    ckpt = load_checkpoint(out / "checkpoint.pt")
    assert ckpt["step"] == 16 and (ckpt["epoch"], ckpt["batch_in_epoch"]) == (4, 0)
    assert ckpt["config"] == cfg.to_dict()
    net = load_depth_net(out / "depth_net.pt")
    with torch.no_grad():
        rho = net(to_float(ds[0]["left"][None]))[0]
    assert 0.02 < rho.mean().item() < 0.4  # moved from the sigmoid's 0.5 towards the true mean 0.11

    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    events = EventAccumulator(str(out / "tensorboard"), size_guidance={"images": 0}).Reload()
    tags = events.Tags()
    assert {"loss/total", "loss/supervised", "loss/reconstruction", "lr", "perf/images_per_s", "time/forward"} <= set(
        tags["scalars"]
    )
    assert [e.step for e in events.Scalars("lr")] == [1, 4, 8, 12, 16]
    assert events.Scalars("loss/total")[0].value == pytest.approx(totals[0], rel=1e-6)
    assert {"images/left", "images/rho_left", "images/lidar_left"} <= set(tags["images"])

    with pytest.raises(FileExistsError, match="--resume"):
        train(cfg, ds)


def test_mode_no_lr_and_lidar_weight_select_the_weights(tmp_path):
    weights = {
        (m, lr): loss_weights(tiny_config(tmp_path, mode=m, use_lr=lr, lidar_weight=15.0))
        for m in ("semi", "unsupervised", "supervised")
        for lr in (True, False)
    }
    w = weights[("semi", True)]
    assert (w.reconstruction, w.left_right, w.supervised, w.smoothness) == (1.0, 1.0, 15.0, 0.1)
    w = weights[("semi", False)]
    assert (w.reconstruction, w.left_right, w.supervised) == (1.0, 0.0, 15.0)
    w = weights[("unsupervised", True)]
    assert (w.reconstruction, w.left_right, w.supervised, w.smoothness) == (1.0, 1.0, 0.0, 0.1)
    w = weights[("supervised", True)]
    assert (w.reconstruction, w.left_right, w.supervised, w.smoothness) == (0.0, 0.0, 15.0, 0.1)
    assert loss_weights(tiny_config(tmp_path)).supervised == 150.0  # the paper's default


def test_terms_not_computed_are_not_logged(tmp_path):
    out = tmp_path / "run"
    train(
        tiny_config(out, max_steps=1, mode="unsupervised", use_lr=False, decoder_channels=2),
        SyntheticStereo(2, H, W),
        tensorboard=False,
    )
    record = read_metrics(out / "metrics.jsonl")[0]
    assert {"reconstruction", "smoothness"} <= set(record)
    assert not {"left_right", "supervised"} & set(record)
    assert record["total"] == pytest.approx(record["reconstruction"] + 0.1 * record["smoothness"], rel=1e-5)


class PoisonedTarget(Dataset):
    """A dataset whose sample ``bad`` has NaN LiDAR targets (a broken cache: they must not pass as 'no target')."""

    def __init__(self, base: Dataset, bad: int) -> None:
        self.base, self.bad = base, bad

    def __len__(self) -> int:
        return len(self.base)

    def __getitem__(self, i: int):
        s = self.base[i]
        if i == self.bad:
            for view in ("left", "right"):
                s[f"rho_{view}"] = s[f"rho_{view}"].masked_fill(s[f"rho_{view}"] != 0, float("nan"))
        return s


def test_nan_target_stops_the_run_naming_step_term_and_checkpoint(tmp_path):
    order = [int(i) for i in ResumableSampler(8, 2, seed=0).permutation(0)]
    bad, step = order[4], 3  # the first sample of the third batch
    out = tmp_path / "run"
    with pytest.raises(NonFiniteLossError) as info:
        train(
            tiny_config(out, epochs=1, checkpoint_every=2, decoder_channels=2),
            PoisonedTarget(SyntheticStereo(8, H, W), bad),
            tensorboard=False,
        )
    err = info.value
    assert (err.step, err.term) == (step, "supervised")
    message = str(err)
    assert f"step {step}:" in message and "'supervised'" in message and "nan" in message
    assert f"{out / 'checkpoint.pt'} (step {step - 1})" in message
    assert load_checkpoint(out / "checkpoint.pt")["step"] == step - 1  # the good one is on disk
    assert [r["step"] for r in read_metrics(out / "metrics.jsonl")] == list(range(1, step))


def test_nan_from_the_loss_function_through_run(tmp_path):
    """run() with its own parts: a loss function whose smoothness turns infinite at the 3rd call."""
    torch.manual_seed(0)
    from semidepth.models import DepthNet, DepthNetConfig

    model = DepthNet(DepthNetConfig(encoder="resnet18", decoder_base_channels=2))
    optimizer = torch.optim.Adam(model.parameters(), lr=1e-4)
    ds = SyntheticStereo(4, H, W)
    sampler = ResumableSampler(4, 2)
    loader = DataLoader(ds, batch_size=2, sampler=sampler, drop_last=True)
    real = make_loss_fn(LossWeights())
    calls = []

    def flaky(batch, rho_left, rho_right) -> LossTerms:
        terms = real(batch, rho_left, rho_right)
        calls.append(1)
        if len(calls) == 3:
            return replace(terms, smoothness=terms.smoothness * float("inf"), total=terms.total * float("nan"))
        return terms

    ck = Checkpointer(
        tmp_path / "checkpoint.pt", model=model, optimizer=optimizer, schedule={}, config={}, enabled=False
    )  # remembers the step without writing (the test above checks the file)
    with pytest.raises(NonFiniteLossError, match=r"step 3: loss term 'smoothness' is inf") as info:
        run(
            TrainStep(model, optimizer, flaky, torch.device("cpu")),
            DataFeed(loader, sampler),
            StepSchedule.from_fractions(1e-4, 10, (0.6, 0.8), 0.5),
            Bookkeeping(ck, checkpoint_every=2, describe_checkpoint=ck.describe_last),
        )
    assert str(tmp_path / "checkpoint.pt") + " (step 2)" in str(info.value)
    assert len(calls) == 3


def test_bookkeeping_checkpoints_on_period_last_step_and_stop():
    """The calls around the steps, in order: a checkpoint every 3 steps and at the last, the hook after each step,
    a stop checkpointed once (not twice when it falls on a checkpoint step)."""
    from semidepth.train.checkpoint import Position
    from semidepth.train.loop import StepTimer

    calls = []
    logged = []

    class Records:
        def log_step(self, record):
            logged.append(record["step"])
            calls.append(("log", record["step"]))

        def wants_images(self, step):
            return False

    books = Bookkeeping(
        lambda p: calls.append(("checkpoint", p.step)),
        3,
        logger=Records(),
        after_step=lambda p: calls.append(("after", p.step)),
        start_step=0,
    )
    out = type("Out", (), {"names": ["total"], "values": [1.0], "pairs": 2})()
    for step, last, stopping in (
        (1, False, False),
        (2, False, False),
        (3, False, True),
        (4, False, True),
        (5, True, False),
    ):
        timer = StepTimer(torch.device("cpu"))
        for phase in ("data", "prep", "forward", "loss", "backward", "optimizer"):
            timer.mark(phase)
        books.record(Position(step=step), 0, 1e-4, out, timer)
        books.end_of_step(Position(step=step), last=last, stopping=stopping)
    assert calls == [
        ("log", 1),
        ("after", 1),
        ("log", 2),
        ("after", 2),
        ("log", 3),
        ("checkpoint", 3),
        ("after", 3),
        ("log", 4),
        ("after", 4),
        ("checkpoint", 4),
        ("log", 5),
        ("checkpoint", 5),
        ("after", 5),
    ]
    with pytest.raises(ValueError, match="checkpoint_every"):
        Bookkeeping(lambda p: None, 0)


def test_a_short_loader_is_named():
    from semidepth.train.checkpoint import Position
    from semidepth.train.loop import StepTimer

    sampler = ResumableSampler(4, 2)
    feed = DataFeed([{"index": torch.tensor([0, 1])}], sampler)  # one batch of an epoch of two
    timer = StepTimer(torch.device("cpu"))
    assert feed.next(Position(), timer)["index"].tolist() == [0, 1]
    assert feed.advance(Position()) == Position(step=1, epoch=0, batch_in_epoch=1)
    assert feed.advance(Position(step=1, epoch=0, batch_in_epoch=1)) == Position(step=2, epoch=1, batch_in_epoch=0)
    with pytest.raises(
        RuntimeError,
        match="epoch 0: the loader ended after batch 1 of 2; it must iterate the sampler with drop_last=True",
    ):
        feed.next(Position(step=1, epoch=0, batch_in_epoch=1), StepTimer(torch.device("cpu")))
