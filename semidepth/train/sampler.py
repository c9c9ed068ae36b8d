"""Resumable, distributed-aware data order.

Epoch ``e`` visits the samples in the order ``default_rng([seed, e]).permutation(N)``,
cut into global batches of ``batch_size`` (the tail that does not fill a batch is left
out of that epoch). With ``world_size`` processes, global batch k is split into
consecutive per-process slices: process r takes positions
``k * batch_size + r * b .. k * batch_size + (r + 1) * b`` with ``b = batch_size /
world_size``, so one optimiser step sees the same samples whatever the number of
processes, and the processes never share a sample.

:meth:`ResumableSampler.set_epoch` takes the batch to start from, so a run resumed in the
middle of an epoch carries on with exactly the batches the interrupted run had not done.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
from torch.utils.data import Sampler


class ResumableSampler(Sampler[int]):
    """Seeded per-epoch permutation, split across processes, startable at any batch.

    Use with ``DataLoader(dataset, batch_size=sampler.local_batch_size, sampler=sampler,
    drop_last=True)``.

    Args:
        num_samples: N, the dataset's length.
        batch_size: samples per optimiser step over all processes.
        seed: the run's seed (>= 0).
        rank: this process's rank.
        world_size: the number of processes; must divide ``batch_size``.

    Raises:
        ValueError: N < batch_size, or a batch that does not split evenly.
    """

    def __init__(self, num_samples: int, batch_size: int, seed: int = 0, rank: int = 0, world_size: int = 1) -> None:
        if world_size < 1 or not 0 <= rank < world_size:
            raise ValueError(f"rank {rank} / world_size {world_size}: expected 0 <= rank < world_size")
        if batch_size < 1 or batch_size % world_size:
            raise ValueError(
                f"batch_size {batch_size}: must be a positive multiple of the number of processes ({world_size})"
            )
        if num_samples < batch_size:
            raise ValueError(f"the dataset has {num_samples} samples, fewer than one batch of {batch_size}")
        self.num_samples = num_samples
        self.batch_size = batch_size
        self.seed = seed
        self.rank = rank
        self.world_size = world_size
        self.local_batch_size = batch_size // world_size
        self.batches_per_epoch = num_samples // batch_size
        self.epoch = 0
        self.start_batch = 0

    def set_epoch(self, epoch: int, start_batch: int = 0) -> None:
        """Choose the epoch to iterate and the global batch to start from.

        Args:
            epoch: the epoch (>= 0): selects the permutation.
            start_batch: batches of this epoch already done (0 .. batches_per_epoch).
        """
        if epoch < 0 or not 0 <= start_batch <= self.batches_per_epoch:
            raise ValueError(
                f"epoch {epoch}, start_batch {start_batch}: expected epoch >= 0 and 0 <= start_batch <= "
                f"{self.batches_per_epoch}"
            )
        self.epoch = epoch
        self.start_batch = start_batch

    def permutation(self, epoch: int) -> np.ndarray:
        """The full visiting order of ``epoch`` (all processes), (N,) int64."""
        return np.random.default_rng([int(self.seed), int(epoch)]).permutation(self.num_samples)

    def batch_indices(self, epoch: int, batch: int) -> np.ndarray:
        """The samples this process takes in global batch ``batch`` of ``epoch``."""
        start = batch * self.batch_size + self.rank * self.local_batch_size
        return self.permutation(epoch)[start : start + self.local_batch_size]

    def __iter__(self) -> Iterator[int]:
        order = self.permutation(self.epoch)
        for k in range(self.start_batch, self.batches_per_epoch):
            start = k * self.batch_size + self.rank * self.local_batch_size
            yield from (int(i) for i in order[start : start + self.local_batch_size])

    def __len__(self) -> int:
        return (self.batches_per_epoch - self.start_batch) * self.local_batch_size
