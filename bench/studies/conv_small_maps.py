"""One convolution, forward and backward, in oneDNN and as a matrix product (prints a table; not a timed test).

:class:`semidepth.models.conv.Conv2d` trains output maps of at most
:data:`~semidepth.models.conv.SMALL_MAP_POSITIONS` positions on the CPU through
:func:`~semidepth.models.conv.conv2d_as_matmul`. This times both ways on the shapes the
network has at 64 x 128 (the demo's and the ablation's resolution; batch 8 = 4 stereo pairs,
both views in one pass), so the threshold can be checked on another CPU.

Usage:
    python bench/studies/conv_small_maps.py [--calls 20] [--warmup 3] [--threads 2]
"""

from __future__ import annotations

import argparse
import sys
import time

import torch
import torch.nn.functional as F

from semidepth.models.conv import conv2d_as_matmul, conv_output_size

# (in channels, out channels, input H, input W, stride) of the network's 3 x 3 convolutions at 64 x 128.
SHAPES = (
    (512, 512, 2, 4, 1),
    (768, 512, 2, 4, 1),
    (512, 512, 1, 2, 1),
    (256, 512, 4, 8, 2),
    (512, 256, 2, 4, 1),
    (256, 256, 4, 8, 1),
    (128, 128, 8, 16, 1),
)


def time_ms(fn, x: torch.Tensor, w: torch.Tensor, b: torch.Tensor, calls: int, warmup: int) -> float:
    """Mean milliseconds of forward + backward (of a sum of squares) over ``calls`` calls."""
    for _ in range(warmup):
        fn(x, w, b).square().sum().backward()
    start = time.perf_counter()
    for _ in range(calls):
        x.grad = w.grad = b.grad = None
        fn(x, w, b).square().sum().backward()
    return (time.perf_counter() - start) / calls * 1000


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--calls", type=int, default=20)
    p.add_argument("--warmup", type=int, default=3)
    p.add_argument("--threads", type=int, default=0, help="intra-op threads (0: torch's default)")
    p.add_argument("--batch", type=int, default=8)
    args = p.parse_args(argv)
    if args.threads:
        torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    print(
        f"torch {torch.__version__}, {torch.get_num_threads()} threads, batch {args.batch}, "
        f"{args.warmup} warm-up + {args.calls} timed calls\n"
    )
    print("| input | weight | stride | output positions | oneDNN ms | matrix product ms |")
    print("|---|---|---:|---:|---:|---:|")
    for c_in, c_out, h, w_, stride in SHAPES:
        x = torch.randn(args.batch, c_in, h, w_, requires_grad=True)
        w = (torch.randn(c_out, c_in, 3, 3) * 0.01).requires_grad_()
        b = torch.zeros(c_out, requires_grad=True)
        onednn = time_ms(lambda x, w, b, stride=stride: F.conv2d(x, w, b, stride, 1), x, w, b, args.calls, args.warmup)
        matmul = time_ms(
            lambda x, w, b, stride=stride: conv2d_as_matmul(x, w, b, (stride, stride), (1, 1)),
            x,
            w,
            b,
            args.calls,
            args.warmup,
        )
        positions = conv_output_size(h, 3, stride, 1) * conv_output_size(w_, 3, stride, 1)
        print(
            f"| {c_in} x {h} x {w_} | {c_out} x {c_in} x 3 x 3 | {stride} | {positions} | {onednn:.1f} | {matmul:.1f} |"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
