"""DistributedDataParallel on the CPU: 2 gloo processes split each batch and end with identical weights."""

from __future__ import annotations

import math
from pathlib import Path

import torch
import torch.multiprocessing as mp

from semidepth.testing import SyntheticStereo
from semidepth.train.config import TrainConfig
from semidepth.train.loop import read_metrics
from semidepth.train.runtime import DistContext, context_from_env
from semidepth.train.session import train

STEPS = 4


def config(out: Path) -> TrainConfig:
    # Unsupervised: every term is a mean over the batch, so 2 x 2 samples with averaged
    # gradients is the same step as 4 samples in one process (the LiDAR term is a mean over
    # the valid pixels of each process's batch instead).
    return TrainConfig(
        out=out,
        max_steps=STEPS,
        batch_size=4,
        height=64,
        width=128,
        encoder="resnet18",
        decoder_channels=4,
        mode="unsupervised",
        checkpoint_every=STEPS,
        seed=3,
        progress=False,
    )


def dataset() -> SyntheticStereo:
    return SyntheticStereo(8, 64, 128, seed=2)


def worker(rank: int, world: int, tmp: str) -> None:
    torch.set_num_threads(1)
    ctx = DistContext(rank=rank, world_size=world, local_rank=rank)
    result = train(
        config(Path(tmp) / "ddp"), dataset(), ctx=ctx, init_method=f"file://{tmp}/rendezvous", tensorboard=False
    )
    torch.save({k: v.detach().clone() for k, v in result.net.state_dict().items()}, Path(tmp) / f"rank{rank}.pt")


def test_two_gloo_processes_match_one_process_with_the_whole_batch(tmp_path):
    mp.spawn(worker, args=(2, str(tmp_path)), nprocs=2, join=True)
    w0 = torch.load(tmp_path / "rank0.pt", weights_only=True)
    w1 = torch.load(tmp_path / "rank1.pt", weights_only=True)
    assert all(torch.equal(w0[k], w1[k]) for k in w0)  # DDP kept the replicas identical

    ddp = read_metrics(tmp_path / "ddp" / "metrics.jsonl")  # rank 0 logs the mean over the processes
    assert [r["step"] for r in ddp] == list(range(1, STEPS + 1))
    assert sorted(p.name for p in (tmp_path / "ddp").iterdir()) == [
        "checkpoint.pt",
        "config.json",
        "depth_net.pt",
        "metrics.jsonl",
    ]

    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # as in the workers
    try:
        single = train(config(tmp_path / "single"), dataset(), tensorboard=False)
    finally:
        torch.set_num_threads(threads)
    one = read_metrics(tmp_path / "single" / "metrics.jsonl")
    for a, b in zip(ddp, one):
        assert a["lr"] == b["lr"]
        for term in ("total", "reconstruction", "left_right", "smoothness"):
            assert math.isclose(a[term], b[term], rel_tol=1e-4), (a["step"], term, a[term], b[term])
    ws = single.net.state_dict()
    worst = max((w0[k] - ws[k]).abs().max().item() for k in ws)
    print(f"largest weight difference DDP vs one process after {STEPS} steps: {worst:.2e}")
    assert worst < 1e-5


def test_context_from_torchrun_variables(monkeypatch):
    monkeypatch.setenv("WORLD_SIZE", "4")
    monkeypatch.setenv("RANK", "3")
    monkeypatch.setenv("LOCAL_RANK", "1")
    ctx = context_from_env()
    assert (ctx.rank, ctx.world_size, ctx.local_rank, ctx.is_main, ctx.is_distributed) == (3, 4, 1, False, True)
    for name in ("WORLD_SIZE", "RANK", "LOCAL_RANK"):
        monkeypatch.delenv(name)
    assert context_from_env() == DistContext()
