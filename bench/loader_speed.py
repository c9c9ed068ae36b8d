"""The DataLoader's rate before and after the uint8 sample contract, in one run (prints its figures).

Batch 8, 2 workers, shuffled, 256 x 512 (the paper's size), over one cache in the page cache:

* before: the previous contract, reproduced here (images divided to float32 in the worker,
  boolean masks beside the targets: 4.25 MiB a sample), with the default collate and with
  index-list batches;
* after: :class:`semidepth.data.dataset.CacheDataset` as it is (uint8 images, targets
  with 0 where none: 1.75 MiB a sample), with the default collate and through the
  trainer's path (:class:`semidepth.data.sample.IndexBatches` over a BatchSampler);
* sparse: uint8 images and the targets kept sparse (index + value lists per batch) until
  the device, the alternative the contract did not take (measured slower here);
* the ceilings: batches of each contract's shapes that are only allocated in shared
  memory and touched, never read from the file.

Each figure is the best of ``--repeats`` passes of ``--samples`` samples, after the
workers are up. Usage: python bench/loader_speed.py CACHE.h5 [--samples 1200]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import BatchSampler, DataLoader, Dataset, RandomSampler, get_worker_info

from kittiprep.cache.schema import VIEWS
from semidepth.data.dataset import CacheDataset, _empty
from semidepth.data.sample import IndexBatches

BATCH, WORKERS = 8, 2


def load() -> str:
    return "load " + " ".join(open("/proc/loadavg").read().split()[:3])


class FloatContract(CacheDataset):
    """The former sample contract: float32 images in [0, 1] and boolean masks, made in the worker."""

    def _allocate(self, n: int, shared: bool) -> dict[str, torch.Tensor]:
        h, w = self.height, self.width
        out = {v: _empty((n, 3, h, w), torch.float32, shared) for v in VIEWS}
        for v in VIEWS:
            out[f"rho_{v}"] = _empty((n, 1, h, w), torch.float32, shared)
            out[f"mask_{v}"] = _empty((n, 1, h, w), torch.bool, shared)
        out["bf"] = _empty((n,), torch.float32, shared)
        out["index"] = _empty((n,), torch.int64, shared)
        return out

    def _fill(self, out: dict[str, torch.Tensor], j: int, i: int) -> None:
        h = self._open()
        for view in VIEWS:
            np.divide(h.images[view][i], np.float32(255), out=out[view][j].numpy())
            rho = out[f"rho_{view}"][j].numpy().reshape(-1)
            rho.fill(0)
            index, values = h.sparse(view, i)
            rho[index] = values
            np.greater(rho, 0, out=out[f"mask_{view}"][j].numpy().reshape(-1))
        out["bf"][j] = float(h.bf[i])
        out["index"][j] = i


class SparseTargets(CacheDataset):
    """uint8 images; each view's targets as one (N,) int32 pixel index and (N,) float32 list per batch."""

    def __getitem__(self, indices):
        h, shared = self._open(), get_worker_info() is not None
        n = len(indices)
        out = {v: _empty((n, 3, self.height, self.width), torch.uint8, shared) for v in VIEWS}
        for view in VIEWS:
            parts = [h.sparse(view, int(i)) for i in indices]
            total = sum(p[0].size for p in parts)
            index, rho = _empty((total,), torch.int32, shared), _empty((total,), torch.float32, shared)
            count = _empty((n,), torch.int64, shared)
            a = 0
            for j, (pi, pr) in enumerate(parts):
                b = a + pi.size
                index.numpy()[a:b], rho.numpy()[a:b], count[j] = pi, pr, pi.size
                a = b
            out[f"index_{view}"], out[f"rho_{view}"], out[f"count_{view}"] = index, rho, count
        for j, i in enumerate(indices):
            for view in VIEWS:
                out[view][j].numpy()[...] = h.images[view][int(i)]
        out["bf"] = torch.from_numpy(h.bf[np.asarray(indices)])
        out["index"] = torch.as_tensor(list(indices))
        return out


class AllocateOnly(Dataset):
    """Batches of a contract's shapes, only allocated (in shared memory in a worker) and touched."""

    def __init__(self, ds: CacheDataset) -> None:
        self.ds = ds

    def __len__(self) -> int:
        return len(self.ds)

    def __getitem__(self, indices):
        batch = self.ds._allocate(len(indices), shared=get_worker_info() is not None)
        for t in batch.values():
            t.zero_()
        return batch


def rate(ds: Dataset, samples: int, repeats: int, batched: bool) -> float:
    best = 0.0
    for _ in range(repeats):
        sampler = RandomSampler(ds, replacement=True, num_samples=samples)
        if batched:
            loader = DataLoader(ds, batch_size=None, sampler=BatchSampler(sampler, BATCH, False), num_workers=WORKERS)
        else:
            loader = DataLoader(ds, batch_size=BATCH, sampler=sampler, num_workers=WORKERS)
        it = iter(loader)
        next(it)  # workers up
        t0, seen = time.perf_counter(), 0
        for batch in it:
            seen += len(batch["index"])
        best = max(best, seen / (time.perf_counter() - t0))
    return best


def mib_per_sample(ds: CacheDataset) -> float:
    return sum(t.numel() * t.element_size() for t in ds._allocate(1, shared=False).values()) / 2**20


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("cache", type=Path)
    p.add_argument("--samples", type=int, default=1200)
    p.add_argument("--repeats", type=int, default=3)
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    old, new = FloatContract(args.cache), CacheDataset(args.cache)
    print(
        f"{args.cache} ({len(new)} samples at {new.height}x{new.width}); batch {BATCH}, {WORKERS} workers, shuffled; "
        f"best of {args.repeats} x {args.samples} samples; {load()}"
    )
    cases = [
        (f"before: float images + masks ({mib_per_sample(old):.2f} MiB), default collate", old, False),
        ("before: float images + masks, index-list batches", old, True),
        (f"after: uint8 images, 0 = no target ({mib_per_sample(new):.2f} MiB), default collate", new, False),
        ("after: the trainer's path (IndexBatches)", IndexBatches(new), True),
        ("sparse targets until the device, index-list batches", SparseTargets(args.cache), True),
        ("ceiling before: batches only allocated", AllocateOnly(old), True),
        ("ceiling after: batches only allocated", AllocateOnly(new), True),
    ]
    for label, ds, batched in cases:
        print(f"  {label:<72} {rate(ds, args.samples, args.repeats, batched):6.0f} samples/s  ({load()})", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
