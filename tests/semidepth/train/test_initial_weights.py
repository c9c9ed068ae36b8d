"""A new run's first weights: another model's (same network required), ImageNet's, or the seeded ones."""

from __future__ import annotations

import urllib.error
from types import SimpleNamespace

import pytest
import torch

from semidepth.models import DepthNet, DepthNetConfig, ImageNetResNet, ModelDescription, save_depth_net
from semidepth.models.imagenet_weights import IMAGENET_WEIGHTS, PretrainedWeightsError
from semidepth.models.torch_files import CheckpointError
from semidepth.train.checkpoint import (
    InitFromError,
    StartingWeights,
    network_config,
    starting_weights,
    weights_origin,
)


def _run(**kw) -> SimpleNamespace:
    """The TrainConfig fields the starting weights read."""
    return SimpleNamespace(
        **({"encoder": "tv-resnet18", "decoder_channels": 2, "pretrained": False, "init_from": None} | kw)
    )


def test_network_config_follows_the_run():
    assert network_config(_run()) == DepthNetConfig(encoder="tv-resnet18", decoder_base_channels=2)
    assert network_config(_run(pretrained=True)).input_normalisation == "imagenet"
    assert network_config(_run(encoder="resnet50", decoder_channels=16)) == DepthNetConfig()
    with pytest.raises(ValueError, match=r"'imagenet' is for the ImageNet encoders .*got encoder 'resnet18'"):
        network_config(_run(encoder="resnet18", pretrained=True))


def test_weights_origin_for_the_model_file():
    assert weights_origin({"encoder": "resnet18", "pretrained": False, "init_from": None}) is None
    assert weights_origin({"encoder": "tv-resnet50", "pretrained": True, "init_from": None}) == {
        "encoder": "imagenet",
        "weights": "https://download.pytorch.org/models/resnet50-0676ba61.pth",
    }
    assert weights_origin({"encoder": "tv-resnet50", "pretrained": True, "init_from": "/runs/a/depth_net.pt"}) == {
        "model": "/runs/a/depth_net.pt"
    }
    assert weights_origin({"encoder": "resnet18"}) is None  # a config written before the options


def test_init_from_a_model_file_gives_every_weight(tmp_path):
    torch.manual_seed(0)
    source = DepthNet(network_config(_run(pretrained=True))).eval()
    path = tmp_path / "depth_net.pt"
    save_depth_net(path, source, ModelDescription(64, 128))
    start = starting_weights(_run(pretrained=True, init_from=str(path)))
    assert start.origin == {"model": str(path)}
    torch.manual_seed(1)
    net = DepthNet(network_config(_run(pretrained=True)))
    start.apply(net)
    assert all(torch.equal(a, b) for a, b in zip(net.state_dict().values(), source.state_dict().values()))


def test_init_from_another_network_or_no_model_is_one_line(tmp_path):
    path = tmp_path / "depth_net.pt"
    save_depth_net(
        path, DepthNet(DepthNetConfig(encoder="resnet18", decoder_base_channels=2)), ModelDescription(64, 128)
    )
    with pytest.raises(InitFromError) as caught:
        starting_weights(_run(init_from=path))
    assert str(caught.value) == (
        f"--init-from {path}: another network than this run's: encoder 'resnet18' (the run: "
        "'tv-resnet18'), shortcut 'projection' (the run: 'identity'); start the run with "
        "--encoder resnet18 to continue from its weights"
    )
    assert isinstance(caught.value, ValueError)
    with pytest.raises(
        FileNotFoundError, match=r"--init-from .*nothing.pt: no such file \(a depth_net.pt or a run's checkpoint.pt\)"
    ):
        starting_weights(_run(init_from=tmp_path / "nothing.pt"))
    (tmp_path / "notes.pt").write_text("not weights")
    with pytest.raises(CheckpointError, match=r"notes.pt"):
        starting_weights(_run(init_from=tmp_path / "notes.pt"))


def test_pretrained_takes_the_encoder_only_and_leaves_the_seeded_decoder(tmp_path, monkeypatch):
    monkeypatch.setenv("TORCH_HOME", str(tmp_path))
    torch.manual_seed(3)
    published = ImageNetResNet("tv-resnet18").state_dict()
    path = IMAGENET_WEIGHTS["tv-resnet18"].cache_path()
    path.parent.mkdir(parents=True)
    torch.save(published, path)
    start = starting_weights(_run(pretrained=True), progress=False)
    assert start.origin == {"encoder": "imagenet", "weights": IMAGENET_WEIGHTS["tv-resnet18"].url}
    assert all(k.startswith("encoder.") for k in start.state) and len(start.state) == len(published)
    torch.manual_seed(4)
    net = DepthNet(network_config(_run(pretrained=True)))
    decoder = {k: v.clone() for k, v in net.decoder.state_dict().items()}
    start.apply(net)
    assert all(torch.equal(net.encoder.state_dict()[k], v) for k, v in published.items())
    assert all(torch.equal(v, decoder[k]) for k, v in net.decoder.state_dict().items())


def test_pretrained_offline_refuses_before_anything_is_built(tmp_path, monkeypatch):
    monkeypatch.setenv("TORCH_HOME", str(tmp_path))

    def no_network(*args, **kwargs):
        raise urllib.error.URLError("no route to host")

    monkeypatch.setattr(torch.hub, "download_url_to_file", no_network)
    with pytest.raises(
        PretrainedWeightsError,
        match=r"tv-resnet18: download failed \(URLError: no route to host\); fetch "
        r"https://download.pytorch.org/models/resnet18-f37072fd.pth",
    ):
        starting_weights(_run(pretrained=True), progress=False)


def test_from_scratch_changes_nothing():
    torch.manual_seed(5)
    net = DepthNet(network_config(_run()))
    before = {k: v.clone() for k, v in net.state_dict().items()}
    start = starting_weights(_run())
    assert start == StartingWeights() and start.origin is None
    start.apply(net)
    assert all(torch.equal(v, before[k]) for k, v in net.state_dict().items())
