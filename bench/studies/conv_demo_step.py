"""The demo network's training step with and without the small-map matrix product (prints a table).

    python bench/studies/conv_demo_step.py [--steps 3] [--rounds 12] [--threads 2]

Times forward, backward and an Adam step of the demo's network (``resnet18``, 64 x 128, batch 4
stereo pairs = 8 images, both views in one pass, as the trainer runs them) on the CPU, with
:class:`semidepth.models.conv.Conv2d` taking the matrix-product path for maps of at most
``SMALL_MAP_POSITIONS`` positions (``matmul``) and with that path off (``oneDNN``: every
convolution is ``nn.Conv2d``'s). The two run alternately in ``--rounds`` blocks of ``--steps``
steps, so that load from other processes falls on both alike; each block of one path is paired
with the next of the other, and the Wilcoxon signed-rank test of the paired log ratios decides
which is faster. The losses are left out: they do not convolve through ``Conv2d`` and cost the
same either way.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import torch
from scipy.stats import wilcoxon

import semidepth.models.conv as conv
from semidepth.models.depth_net import DepthNet, DepthNetConfig


def step_seconds(net: DepthNet, optimiser: torch.optim.Optimizer, images: torch.Tensor, steps: int) -> list[float]:
    """Wall seconds of each of ``steps`` training steps (forward, a sum-of-squares loss, backward, Adam)."""
    out = []
    for _ in range(steps):
        start = time.perf_counter()
        optimiser.zero_grad(set_to_none=True)
        loss = sum(d.square().mean() for d in net(images))
        loss.backward()
        optimiser.step()
        out.append(time.perf_counter() - start)
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--steps", type=int, default=3, help="timed steps per block (default 3)")
    p.add_argument("--rounds", type=int, default=12, help="blocks per path, alternating (default 12)")
    p.add_argument("--threads", type=int, default=2, help="torch threads (default 2)")
    p.add_argument("--demo-steps", type=int, default=600, help="steps of the demo's training (default 600)")
    args = p.parse_args()
    torch.manual_seed(0)
    torch.set_num_threads(args.threads)
    net = DepthNet(DepthNetConfig(encoder="resnet18"))
    optimiser = torch.optim.Adam(net.parameters(), lr=1e-4)
    images = torch.rand(8, 3, 64, 128)
    small = conv.SMALL_MAP_POSITIONS
    times: dict[str, list[float]] = {"matmul": [], "oneDNN": []}
    blocks: dict[str, list[float]] = {"matmul": [], "oneDNN": []}  # each block's median
    step_seconds(net, optimiser, images, 3)  # warm-up of both paths' kernels
    conv.SMALL_MAP_POSITIONS = 0
    step_seconds(net, optimiser, images, 3)
    for _ in range(args.rounds):
        for name, positions in (("matmul", small), ("oneDNN", 0)):
            conv.SMALL_MAP_POSITIONS = positions
            block = step_seconds(net, optimiser, images, args.steps)
            times[name] += block
            blocks[name].append(statistics.median(block))
    conv.SMALL_MAP_POSITIONS = small
    print(f"| path | steps | median s/step | mean s/step | {args.demo_steps} steps (min, median) |")
    print("| --- | ---: | ---: | ---: | ---: |")
    for name, t in times.items():
        med = statistics.median(t)
        print(f"| {name} | {len(t)} | {med:.3f} | {statistics.mean(t):.3f} | {med * args.demo_steps / 60:.1f} |")
    ratio = statistics.median(times["oneDNN"]) / statistics.median(times["matmul"])
    print(f"\noneDNN / matmul (medians): {ratio:.2f}; torch {torch.__version__}, {args.threads} threads")
    log_ratios = np.log(np.array(blocks["oneDNN"]) / np.array(blocks["matmul"]))
    if len(log_ratios) >= 6:
        test = wilcoxon(log_ratios)
        print(
            f"paired blocks: {len(log_ratios)}, median ratio {np.exp(np.median(log_ratios)):.2f} "
            f"(range {np.exp(log_ratios.min()):.2f}-{np.exp(log_ratios.max()):.2f}); "
            f"Wilcoxon signed-rank W = {test.statistic:.0f}, p = {test.pvalue:.3g}"
        )


if __name__ == "__main__":
    main()
