"""The cost of ``--verify`` (every sample read checked against its build-time checksum).

Reads every sample of a cache through :class:`semidepth.data.dataset.CacheDataset` in
index-list batches (the trainer's path, in the main process), with and without
``verify``, best of ``--repeats`` passes each, the file in the page cache; prints ms per
sample for both and the overhead. Usage: python bench/verify_cost.py CACHE.h5 [--repeats 5]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from semidepth.data.dataset import CacheDataset

BATCH = 8


def ms_per_sample(path: Path, verify: bool, repeats: int) -> float:
    ds = CacheDataset(path, verify=verify)
    batches = [list(range(i, min(i + BATCH, len(ds)))) for i in range(0, len(ds), BATCH)]
    for b in batches:  # warm: page cache, handle open
        ds[b]
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        for b in batches:
            ds[b]
        best = min(best, time.perf_counter() - t0)
    ds.close()
    return 1000 * best / len(ds)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("cache", type=Path)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    ds = CacheDataset(args.cache)
    print(f"cache {args.cache}: {len(ds)} samples at {ds.height}x{ds.width}")
    plain = ms_per_sample(args.cache, False, args.repeats)
    checked = ms_per_sample(args.cache, True, args.repeats)
    print(f"read without --verify: {plain:.3f} ms/sample")
    print(
        f"read with --verify:    {checked:.3f} ms/sample (+{checked - plain:.3f} ms, +{100 * (checked / plain - 1):.0f}%)"
    )


if __name__ == "__main__":
    main()
