"""Checkpoints: weights_only loading, exact restore (weights, optimiser, RNG), atomic replacement."""

from __future__ import annotations

import random

import numpy as np
import pytest
import torch

from semidepth.models import DepthNet, DepthNetConfig, ModelDescription, load_depth_net, read_model_file
from semidepth.train.checkpoint import (
    Checkpointer,
    Position,
    atomic_torch_save,
    describe_run,
    load_checkpoint,
    model_payload,
    restore,
    rng_state,
    save_checkpoint,
    set_rng_state,
)

CONFIG = {"encoder": "resnet18", "note": [1, 2], "height": 64, "width": 128, "recipe": "paper", "cache": None}


def small_net() -> DepthNet:
    return DepthNet(DepthNetConfig(encoder="resnet18", decoder_base_channels=2))


def trained(seed: int = 0):
    torch.manual_seed(seed)
    net = small_net()
    opt = torch.optim.Adam(net.parameters(), lr=1e-3)
    for _ in range(2):
        opt.zero_grad()
        net(torch.rand(1, 3, 64, 64))[0].mean().backward()
        opt.step()
    return net, opt


def test_round_trip_with_weights_only(tmp_path):
    net, opt = trained()
    path = save_checkpoint(
        tmp_path / "c.pt",
        position=Position(7, 1, 3),
        model=net,
        optimizer=opt,
        schedule={"base_lr": 1e-4, "boundaries": [6, 8]},
        config=CONFIG,
    )
    payload = torch.load(path, weights_only=True)  # plain torch.load, no trusted classes needed
    assert payload["format"] == "semidepth.TrainCheckpoint" and payload["step"] == 7
    assert (payload["epoch"], payload["batch_in_epoch"]) == (1, 3)
    assert payload["config"] == CONFIG and payload["schedule"]["boundaries"] == [6, 8]

    torch.manual_seed(99)
    net2 = small_net()
    opt2 = torch.optim.Adam(net2.parameters(), lr=1e-3)
    pos = restore(load_checkpoint(path), model=net2, optimizer=opt2)
    assert pos == Position(7, 1, 3)
    for a, b in zip(net.state_dict().values(), net2.state_dict().values()):
        assert torch.equal(a, b)
    s1, s2 = opt.state_dict()["state"], opt2.state_dict()["state"]
    assert s1.keys() == s2.keys()
    for k in s1:
        assert torch.equal(s1[k]["exp_avg_sq"], s2[k]["exp_avg_sq"]) and torch.equal(s1[k]["step"], s2[k]["step"])


def test_model_payload_is_a_depth_net_file(tmp_path):
    net, _ = trained()
    atomic_torch_save(model_payload(net, ModelDescription(64, 64)), tmp_path / "net.pt")
    loaded = load_depth_net(tmp_path / "net.pt")
    x = torch.rand(1, 3, 64, 64)
    with torch.no_grad():
        assert torch.equal(loaded(x)[0], net.eval()(x)[0])


def test_the_checkpoint_and_the_model_file_describe_the_network_alike(tmp_path, raw_cache):
    net, opt = trained()
    config = {
        **CONFIG,
        "cache": str(raw_cache),
        "mode": "semi",
        "use_lr": True,
        "lidar_weight": 150.0,
        "census": "mean",
        "smoothness": "paper",
        "supervision": "upsample-prediction",
        "target_resize": "zbuffer",
    }
    from semidepth.train.session import cache_facts

    identity = cache_facts(raw_cache, None, identity=True).identity  # the session reads the cache, once
    description = describe_run(config, identity)
    checkpointer = Checkpointer(
        tmp_path / "checkpoint.pt", model=net, optimizer=opt, schedule={}, config=config, description=description
    )
    checkpointer(Position(3, 0, 3))
    checkpointer.save_model_file(tmp_path / "depth_net.pt")
    from_checkpoint, alone = read_model_file(tmp_path / "checkpoint.pt"), read_model_file(tmp_path / "depth_net.pt")
    assert from_checkpoint.description == alone.description == checkpointer.description
    d = alone.description
    assert (d.height, d.width) == (64, 128) and d.recipe["name"] == "paper" and d.recipe["lidar_weight"] == 150.0
    assert d.cache["path"] == str(raw_cache.resolve()) and d.cache["samples"] == 12 and d.cache["source"] == "raw"
    assert (d.cache["height"], d.cache["width"]) == (64, 128) and len(d.cache["checksums_blake2b"]) == 32
    assert len(d.cache["build_key"]) == 64
    for a, b in zip(from_checkpoint.net.state_dict().values(), alone.net.state_dict().values()):
        assert torch.equal(a, b)


def test_rng_states_round_trip():
    torch.manual_seed(1)
    np.random.seed(2)
    random.seed(3)
    state = rng_state()
    expected = (torch.rand(3), np.random.rand(3), [random.random() for _ in range(3)])
    torch.rand(10), np.random.rand(10), random.random()
    set_rng_state(state)
    assert torch.equal(torch.rand(3), expected[0])
    assert np.array_equal(np.random.rand(3), expected[1])
    assert [random.random() for _ in range(3)] == expected[2]


def test_atomic_replace_keeps_old_file_on_failure(tmp_path):
    path = tmp_path / "c.pt"
    atomic_torch_save({"v": 1}, path)

    class Unsaveable:
        def __reduce__(self):
            raise RuntimeError("boom")

    with pytest.raises(RuntimeError, match="boom"):
        atomic_torch_save({"v": Unsaveable()}, path)
    assert torch.load(path, weights_only=True) == {"v": 1}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.pt"]  # no temporary left behind


def test_load_refuses_other_files(tmp_path):
    torch.save({"format": "something else"}, tmp_path / "x.pt")
    with pytest.raises(
        ValueError,
        match=r"not a semidepth checkpoint \(or damaged\): .*x.pt \(format .something else., expected .semidepth.TrainCheckpoint.\)",
    ):
        load_checkpoint(tmp_path / "x.pt")


def test_checkpointer_describes_the_last_one(tmp_path):
    net, opt = trained()
    ck = Checkpointer(tmp_path / "checkpoint.pt", model=net, optimizer=opt, schedule={}, config=CONFIG)
    assert "no checkpoint was written" in ck.describe_last()
    ck(Position(4, 0, 4))
    assert ck.describe_last() == f"{tmp_path / 'checkpoint.pt'} (step 4)"
    assert load_checkpoint(tmp_path / "checkpoint.pt")["step"] == 4
