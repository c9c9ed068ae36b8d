"""ResumableSampler: seeded per-epoch order, resume mid-epoch, split across processes."""

from __future__ import annotations

import numpy as np
import pytest
from torch.utils.data import DataLoader

from semidepth.train.data import ResumableSampler


def test_epoch_order_is_a_seeded_permutation():
    s = ResumableSampler(10, 4, seed=3)
    assert s.batches_per_epoch == 2 and len(s) == 8
    first = list(s)
    assert len(set(first)) == 8 and set(first) <= set(range(10))
    assert list(ResumableSampler(10, 4, seed=3)) == first
    s.set_epoch(1)
    second = list(s)
    assert second != first
    assert list(ResumableSampler(10, 4, seed=4)) != first


def test_resume_mid_epoch_continues_the_same_order():
    s = ResumableSampler(23, 4, seed=0)
    s.set_epoch(2)
    full = list(s)
    s.set_epoch(2, start_batch=3)
    assert list(s) == full[12:]
    assert len(s) == len(full) - 12
    s.set_epoch(2, start_batch=s.batches_per_epoch)
    assert list(s) == []
    with pytest.raises(ValueError, match="start_batch"):
        s.set_epoch(2, start_batch=6)


def test_processes_split_each_global_batch():
    single = ResumableSampler(20, 4, seed=1)
    ranks = [ResumableSampler(20, 4, seed=1, rank=r, world_size=2) for r in range(2)]
    for s in (single, *ranks):
        s.set_epoch(5)
    order = list(single)
    local = [list(r) for r in ranks]
    assert ranks[0].local_batch_size == 2 and ranks[0].batches_per_epoch == 5
    for k in range(5):
        step = order[4 * k : 4 * k + 4]
        assert local[0][2 * k : 2 * k + 2] + local[1][2 * k : 2 * k + 2] == step
    assert not set(local[0]) & set(local[1])
    assert np.array_equal(ranks[1].batch_indices(5, 3), np.array(order[14:16]))


def test_with_a_dataloader():
    s = ResumableSampler(9, 3, seed=0)
    loader = DataLoader(list(range(100, 109)), batch_size=3, sampler=s, drop_last=True)
    batches = [b.tolist() for b in loader]
    assert [x - 100 for b in batches for x in b] == list(s)


def test_invalid():
    with pytest.raises(ValueError, match="fewer than one batch"):
        ResumableSampler(3, 4)
    with pytest.raises(ValueError, match="multiple of the number of processes"):
        ResumableSampler(10, 3, world_size=2)
    with pytest.raises(ValueError, match="rank"):
        ResumableSampler(10, 4, rank=2, world_size=2)
