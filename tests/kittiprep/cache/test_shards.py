"""Per-drive shards built on a local Dask cluster (2 workers), joined with virtual datasets:
the joined cache reads exactly as the single-machine one."""

from __future__ import annotations

import json

import h5py
import numpy as np
import pytest

from kittiprep.cache.build import build_cache
from kittiprep.cache.config import CacheConfig
from kittiprep.cache.file import verify_cache

distributed = pytest.importorskip(
    "distributed", reason="dask[distributed] is an optional dependency (extras 'test', 'cluster')"
)


@pytest.fixture(scope="module")
def client():
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None)
    with distributed.Client(cluster) as c:
        yield c
    cluster.close()


def test_sharded_build_on_dask_equals_the_single_machine_cache(linked, tmp_path, client, cache_io):
    from kittiprep.cache.build import build_sharded

    read_datasets, assert_same = cache_io
    raw, annotated, first = linked(5, drive="9001")
    _, _, second = linked(4, drive="9002")
    # A split that interleaves the drives: the join must follow its order, run by run.
    split = tmp_path / "split.txt"
    order = [(first, 0), (first, 1), (second, 3), (second, 0), (first, 4), (first, 2), (second, 1)]
    split.write_text("".join(f"2011_09_26/{d} {k} l\n" for d, k in order))
    single, joined = tmp_path / "single.h5", tmp_path / "joined.h5"
    base = dict(raw=raw, annotated=annotated, split=split, height=64, width=128)
    build_cache(CacheConfig(out=single, jobs=1, **base), progress=False)
    summary = build_sharded(CacheConfig(out=joined, jobs=2, **base), progress=False)
    assert summary.samples == 7
    shards = tmp_path / "joined.shards"
    assert sorted(p.name for p in shards.iterdir()) == [f"{first}.h5", f"{second}.h5"]
    with h5py.File(joined, "r") as f:
        assert f["left"].is_virtual and f["targets/right/rho"].is_virtual
        assert {s.file_name for s in f["left"].virtual_sources()} == {
            f"joined.shards/{first}.h5",
            f"joined.shards/{second}.h5",
        }
        assert json.loads(f.attrs["shards"]) == [f"joined.shards/{first}.h5", f"joined.shards/{second}.h5"]
    with h5py.File(shards / f"{second}.h5", "r") as f:
        assert f["frame_id/frame"][:].tolist() == [3, 0, 1]  # split order within the drive
    assert_same(joined, single)
    assert read_datasets(joined)["frame_id/frame"].tolist() == [k for _, k in order]
    assert verify_cache(joined).ok
    # A rerun keeps the finished shards; a missing shard is reported by verify-cache.
    stamp = (shards / f"{first}.h5").stat().st_mtime_ns
    build_sharded(CacheConfig(out=joined, jobs=2, overwrite=True, **base), progress=False)
    assert (shards / f"{first}.h5").stat().st_mtime_ns == stamp
    assert_same(joined, single)
    (shards / f"{second}.h5").unlink()
    assert any(f"virtual source file joined.shards/{second}.h5 is missing" in p for p in verify_cache(joined).problems)


def test_the_dataset_reads_a_joined_cache(linked, tmp_path, client):
    from kittiprep.cache.build import build_sharded
    from semidepth.data.dataset import CacheDataset

    raw, annotated, _ = linked(3, drive="9001")
    linked(2, drive="9002")
    single, joined = tmp_path / "single.h5", tmp_path / "joined.h5"
    base = dict(raw=raw, annotated=annotated, height=32, width=64)
    build_cache(CacheConfig(out=single, jobs=1, **base), progress=False)
    build_sharded(CacheConfig(out=joined, **base), progress=False)
    a, b = CacheDataset(single), CacheDataset(joined)
    assert len(a) == len(b) == 5
    for i in range(5):
        x, y = a[i], b[i]
        assert all(np.array_equal(x[k].numpy(), y[k].numpy()) for k in x)
