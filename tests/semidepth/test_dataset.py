"""semidepth's CacheDataset: the sample contract, the values in the file, lazy per-process handles, workers."""

from __future__ import annotations

import os
import pickle
from pathlib import Path
from types import SimpleNamespace

import h5py
import numpy as np
import pytest
import torch
from torch.utils.data import BatchSampler, DataLoader, SequentialSampler
from torch.utils.data._utils.collate import default_collate

from kitbase.errors import KittiFormatError
from semidepth.data.dataset import CacheDataset
from semidepth.data.sample import SAMPLE_KEYS, check_sample

H, W = 64, 128


@pytest.fixture(scope="module")
def cache(raw_cache) -> Path:
    """A raw-LiDAR cache of the 12-frame synthetic drive at 64 x 128 (the session's, read only)."""
    return raw_cache


def _expected(path: Path, i: int) -> dict[str, np.ndarray]:
    with h5py.File(path, "r") as f:
        out = {"left": f["left"][i], "right": f["right"][i], "bf": f["bf"][i]}
        for view in ("left", "right"):
            a, b = f[f"targets/{view}/offsets"][i : i + 2]
            rho = np.zeros(H * W, np.float32)
            rho[f[f"targets/{view}/index"][a:b]] = f[f"targets/{view}/rho"][a:b]
            out[f"rho_{view}"] = rho.reshape(1, H, W)
    return out


def test_samples_follow_the_contract_and_hold_the_file_values(cache):
    ds = CacheDataset(cache)
    assert len(ds) == 12 and (ds.height, ds.width, ds.source) == (H, W, "raw")
    for i in (0, 7, 11):
        sample = ds[i]
        check_sample(sample, H, W)
        assert tuple(sample) == SAMPLE_KEYS
        expected = _expected(cache, i)
        for view in ("left", "right"):
            np.testing.assert_array_equal(sample[view].numpy(), expected[view])
            np.testing.assert_array_equal(sample[f"rho_{view}"].numpy(), expected[f"rho_{view}"])
            assert 0.3 < (sample[f"rho_{view}"] > 0).float().mean() < 0.8  # raw LiDAR at 64 x 128
            assert sample[view].dtype == torch.uint8 and sample[view].max() > 100
        assert sample["bf"].item() == pytest.approx(float(expected["bf"]), rel=1e-7)
        assert sample["index"].item() == i
    # disparity = bf * rho: with bf ~ 0.54 * 721 * 128 / 1242 px.m, targets within a few pixels.
    sample = ds[3]
    disparity = sample["bf"] * sample["rho_left"][sample["rho_left"] > 0]
    assert 39 < sample["bf"].item() < 41 and 0 < disparity.min() and disparity.max() < 40
    assert torch.equal(ds[-1]["index"], torch.tensor(11))
    assert ds.frame_id(4) == ("2011_09_26", "2011_09_26_drive_9001_sync", 4)
    with pytest.raises(IndexError, match="out of range"):
        ds[12]


def test_batches_by_index_list_equal_default_collate(cache):
    ds = CacheDataset(cache)
    batch = ds[[5, 0, 9]]
    reference = default_collate([ds[5], ds[0], ds[9]])
    assert batch.keys() == reference.keys()
    for key in SAMPLE_KEYS:
        assert batch[key].dtype == reference[key].dtype and torch.equal(batch[key], reference[key]), key


def test_the_file_opens_once_per_process_and_pickles_without_its_handle(cache):
    ds = CacheDataset(cache)
    first = ds._handle  # the constructor's handle serves this process's reads
    assert first is not None and ds._pid == os.getpid()
    ds[0]
    ds[1]
    assert ds._handle is first and ds._pid == os.getpid()
    clone = pickle.loads(pickle.dumps(ds))
    assert clone._handle is None and torch.equal(clone[2]["rho_left"], ds[2]["rho_left"])
    ds._pid = -1  # as a forked child sees it: a handle opened by another process is not used
    ds[0]
    assert ds._handle is not first and ds._pid == os.getpid()
    ds.close()
    assert ds._handle is None


@pytest.mark.parametrize("context", ["fork", "spawn"])
def test_works_with_dataloader_workers(cache, context):
    ds = CacheDataset(cache)
    ds[0]  # a handle in the parent before the workers start
    loader = DataLoader(ds, batch_size=4, num_workers=2, shuffle=False, multiprocessing_context=context)
    batches = list(loader)
    assert [b["index"].tolist() for b in batches] == [[0, 1, 2, 3], [4, 5, 6, 7], [8, 9, 10, 11]]
    for b in batches:
        for j, i in enumerate(b["index"].tolist()):
            expected = _expected(cache, i)
            np.testing.assert_array_equal(b["rho_right"][j].numpy(), expected["rho_right"])
            np.testing.assert_array_equal(b["left"][j].numpy(), expected["left"])
    batched = DataLoader(ds, batch_size=None, sampler=BatchSampler(SequentialSampler(ds), 4, False), num_workers=2)
    for a, b in zip(batches, batched):
        assert all(torch.equal(a[k], b[k]) for k in SAMPLE_KEYS)


def test_refuses_other_schema_versions_and_unfinished_builds(cache, tmp_path):
    other = tmp_path / "v2.h5"
    other.write_bytes(cache.read_bytes())
    with h5py.File(other, "r+") as f:
        f.attrs["schema_version"] = 2
    with pytest.raises(
        KittiFormatError, match="cache schema version 2, but this version of kittiprep reads version 1 only"
    ):
        CacheDataset(other)
    with h5py.File(other, "r+") as f:
        f.attrs["schema_version"] = 1
        f.attrs["complete"] = False
    with pytest.raises(KittiFormatError, match="did not finish"):
        CacheDataset(other)
    with pytest.raises(KittiFormatError, match="does not exist"):
        CacheDataset(tmp_path / "none.h5")


def test_a_training_run_opens_its_cache_twice_in_the_main_process(cache, tmp_path, monkeypatch):
    """``semidepth train --cache``: the resolution is read once, then the reader's one handle
    serves the checks (schema, structure, target resize) and this process's sample reads."""
    import kittiprep.cache.file as cache_file
    from semidepth.cli import build_parser
    from semidepth.commands.train import config_from_args, load_cache
    from semidepth.train.config import check_target_resize

    opened = []
    counting = SimpleNamespace(File=lambda path, mode: opened.append((path, mode)) or h5py.File(path, mode))
    monkeypatch.setattr(cache_file, "h5py", counting)  # the module opens its files through h5py.File alone
    config, _ = config_from_args(
        build_parser().parse_args(["train", "--out", str(tmp_path / "r"), "--cache", str(cache)])
    )
    assert (config.height, config.width) == (H, W) and len(opened) == 1
    ds = load_cache(config.cache)
    check_target_resize(config, ds.target_resize)
    for i in range(3):
        ds[i]
    ds.frame_id(2)
    assert opened == [(cache, "r"), (cache, "r")]
