"""Resume after a real kill -9: same steps, same learning rates, same losses as an uninterrupted run."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import torch

from semidepth.testing import SyntheticStereo
from semidepth.train.checkpoint import load_checkpoint
from semidepth.train.loop import read_metrics

REPO = Path(__file__).resolve().parents[3]
STEPS = 10  # 10 samples / batch 2 = 5 steps per epoch, 2 epochs
SCRIPT = textwrap.dedent(
    """
    import sys
    import torch
    from torch.utils.data import Dataset
    from semidepth.train.config import TrainConfig
    from semidepth.train.session import train

    class SampleFile(Dataset):
        '''Samples stacked in a torch.save file of tensors (loaded with weights_only).'''

        def __init__(self, path):
            self.tensors = torch.load(path, weights_only=True)

        def __len__(self):
            return len(self.tensors["index"])

        def __getitem__(self, i):
            return {k: v[i] for k, v in self.tensors.items()}

    torch.set_num_threads(1)
    out, samples, resume = sys.argv[1], sys.argv[2], sys.argv[3] == "resume"
    config = TrainConfig(out=out, epochs=2, batch_size=2, height=64, width=128, encoder="resnet18",
                         decoder_channels=4, betas=(0.5, 0.999), checkpoint_every=3, seed=5, progress=False)
    result = train(config, SampleFile(samples), resume=resume, tensorboard=False)
    print("resumed_from", result.resumed_from, "final", result.position.step)
    """
)


def start(script: Path, out: Path, samples: Path, mode: str) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    return subprocess.Popen(
        [sys.executable, str(script), str(out), str(samples), mode],
        cwd=REPO,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def last_step(metrics: Path) -> int:
    if not metrics.exists():
        return 0
    return max((r["step"] for r in read_metrics(metrics)), default=0)


def test_kill_9_then_resume_matches_the_uninterrupted_run(tmp_path):
    ds = SyntheticStereo(10, 64, 128, seed=1, density=0.05)
    samples = [ds[i] for i in range(len(ds))]
    torch.save({k: torch.stack([s[k] for s in samples]) for k in samples[0]}, tmp_path / "samples.pt")
    script = tmp_path / "train_script.py"
    script.write_text(SCRIPT)
    full, killed = tmp_path / "full", tmp_path / "killed"

    reference = start(script, full, tmp_path / "samples.pt", "new")
    victim = start(script, killed, tmp_path / "samples.pt", "new")
    deadline = time.monotonic() + 60
    while last_step(killed / "metrics.jsonl") < 7:  # past the step-6 checkpoint, in the middle of epoch 1
        assert victim.poll() is None, victim.communicate()
        assert time.monotonic() < deadline, "the run to kill made no progress"
        time.sleep(0.02)
    victim.send_signal(signal.SIGKILL)
    victim.wait(timeout=30)
    assert victim.returncode == -signal.SIGKILL
    saved = load_checkpoint(killed / "checkpoint.pt")["step"]
    logged = last_step(killed / "metrics.jsonl")
    assert saved % 3 == 0 and 3 <= saved < logged < STEPS  # steps after the checkpoint were lost

    resumed = start(script, killed, tmp_path / "samples.pt", "resume")
    out_resumed, err_resumed = resumed.communicate(timeout=120)
    out_full, err_full = reference.communicate(timeout=120)
    assert resumed.returncode == 0, err_resumed
    assert reference.returncode == 0, err_full
    assert f"resumed_from {saved} final {STEPS}" in out_resumed

    a, b = read_metrics(full / "metrics.jsonl"), read_metrics(killed / "metrics.jsonl")
    assert [r["step"] for r in a] == [r["step"] for r in b] == list(range(1, STEPS + 1))
    assert [(r["lr"], r["epoch"]) for r in a] == [(r["lr"], r["epoch"]) for r in b]
    worst = 0.0
    for ra, rb in zip(a, b):
        for term in ("total", "reconstruction", "left_right", "supervised", "smoothness"):
            assert math.isclose(ra[term], rb[term], rel_tol=1e-5), (ra["step"], term, ra[term], rb[term])
            worst = max(worst, abs(ra[term] - rb[term]) / abs(ra[term]))
    print(f"killed after step {logged}, checkpoint at step {saved}; worst relative loss difference {worst:.2e}")
    wa = torch.load(full / "depth_net.pt", weights_only=True)["state_dict"]
    wb = torch.load(killed / "depth_net.pt", weights_only=True)["state_dict"]
    for name in wa:
        assert torch.allclose(wa[name], wb[name], rtol=1e-5, atol=1e-7), name
