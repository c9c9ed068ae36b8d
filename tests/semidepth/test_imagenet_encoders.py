"""The ImageNet ResNet encoders: torchvision's keys and shapes, the decoder on their five maps,
ImageNet weights loaded from torch's cache (no network), one line when they cannot be fetched."""

from __future__ import annotations

import urllib.error

import pytest
import torch

from semidepth.models import (
    DepthNet,
    DepthNetConfig,
    ImageNetResNet,
    ModelDescription,
    count_parameters,
    read_model_file,
    save_depth_net,
)
from semidepth.models.imagenet_resnet import IMAGENET_MEAN, IMAGENET_STD
from semidepth.models.imagenet_weights import (
    IMAGENET_WEIGHTS,
    PretrainedWeightsError,
    fetch_imagenet_state_dict,
    load_imagenet_weights,
)

# A few of torchvision's ResNet state_dict entries (torchvision.models.resnet18 / resnet50), by hand.
TORCHVISION_KEYS = {
    "tv-resnet18": {
        "conv1.weight": (64, 3, 7, 7),
        "bn1.weight": (64,),
        "bn1.bias": (64,),
        "bn1.running_mean": (64,),
        "bn1.running_var": (64,),
        "bn1.num_batches_tracked": (),
        "layer1.0.conv1.weight": (64, 64, 3, 3),
        "layer1.1.bn2.running_var": (64,),
        "layer2.0.conv1.weight": (128, 64, 3, 3),
        "layer2.0.downsample.0.weight": (128, 64, 1, 1),
        "layer2.0.downsample.1.running_mean": (128,),
        "layer3.1.conv2.weight": (256, 256, 3, 3),
        "layer4.0.downsample.0.weight": (512, 256, 1, 1),
        "layer4.1.bn2.weight": (512,),
    },
    "tv-resnet50": {
        "conv1.weight": (64, 3, 7, 7),
        "bn1.num_batches_tracked": (),
        "layer1.0.conv1.weight": (64, 64, 1, 1),
        "layer1.0.conv2.weight": (64, 64, 3, 3),
        "layer1.0.conv3.weight": (256, 64, 1, 1),
        "layer1.0.downsample.0.weight": (256, 64, 1, 1),
        "layer1.0.downsample.1.weight": (256,),
        "layer2.0.conv1.weight": (128, 256, 1, 1),
        "layer2.3.bn3.running_mean": (512,),
        "layer3.5.conv3.weight": (1024, 256, 1, 1),
        "layer4.0.downsample.0.weight": (2048, 1024, 1, 1),
        "layer4.2.bn3.bias": (2048,),
    },
}
# torchvision's state_dict sizes (122 and 320 entries) less the classifier's two, and its
# parameter counts (11,689,512 and 25,557,032) less the classifier's (513,000 and 2,049,000).
KEY_COUNTS = {"tv-resnet18": 120, "tv-resnet50": 318}
PARAMETERS = {"tv-resnet18": 11_176_512, "tv-resnet50": 23_508_032}
ABSENT = {
    "tv-resnet18": ("layer1.0.downsample.0.weight", "fc.weight", "layer1.0.conv3.weight", "mean"),
    "tv-resnet50": ("layer2.1.downsample.0.weight", "fc.bias", "std"),
}


@pytest.mark.parametrize("name", ["tv-resnet18", "tv-resnet50"])
def test_state_dict_keys_and_shapes_are_torchvisions(name):
    encoder = ImageNetResNet(name)
    state = encoder.state_dict()
    assert {k: tuple(state[k].shape) for k in TORCHVISION_KEYS[name]} == TORCHVISION_KEYS[name]
    assert len(state) == KEY_COUNTS[name] and count_parameters(encoder) == PARAMETERS[name]
    assert not set(ABSENT[name]) & set(state)
    # torchvision's "v1.5": a downsampling bottleneck strides in its 3x3, not its first 1x1.
    first = encoder.layer2[0]
    strided = first.conv2 if name == "tv-resnet50" else first.conv1
    assert strided.stride == (2, 2) and first.downsample[0].stride == (2, 2)
    if name == "tv-resnet50":
        assert first.conv1.stride == (1, 1) and first.conv3.stride == (1, 1)


@pytest.mark.parametrize(
    "name, channels", [("tv-resnet18", (64, 64, 128, 256, 512)), ("tv-resnet50", (64, 256, 512, 1024, 2048))]
)
def test_five_features_to_h32_and_four_full_resolution_outputs(name, channels):
    torch.manual_seed(0)
    net = DepthNet(DepthNetConfig(encoder=name, decoder_base_channels=4)).eval()
    assert net.encoder.skip_channels == channels and net.config.shortcut == "identity"
    x = torch.rand(2, 3, 64, 128)
    with torch.no_grad():
        features = net.encoder(x)
        out = net(x)
    assert [tuple(f.shape) for f in features] == [(2, c, 64 >> (i + 1), 128 >> (i + 1)) for i, c in enumerate(channels)]
    assert [tuple(o.shape) for o in out] == [(2, 1, 64 >> s, 128 >> s) for s in range(4)]
    assert all(((o > 0) & (o < 1)).all() for o in out)
    # monodepth2's decoder widths with base 16: 256, 128, 64, 32, 16, coarse to fine.
    wide = DepthNet(DepthNetConfig(encoder=name))
    assert [u[0].out_channels for u in wide.decoder.upconvs] == [256, 128, 64, 32, 16]
    assert len(wide.decoder.heads) == 4


def test_a_tv_encoder_trains_a_step_through_batch_norm():
    torch.manual_seed(2)
    net = DepthNet(DepthNetConfig(encoder="tv-resnet18", decoder_base_channels=4))
    before = net.encoder.bn1.running_mean.clone()
    loss = sum(o.mean() for o in net(torch.rand(2, 3, 64, 64)))
    loss.backward()
    grads = [p.grad for p in net.parameters()]
    assert all(g is not None and torch.isfinite(g).all() for g in grads)
    assert not torch.equal(before, net.encoder.bn1.running_mean) and int(net.encoder.bn1.num_batches_tracked) == 1


def test_imagenet_normalisation_is_applied_inside_the_encoder():
    torch.manual_seed(5)
    plain = ImageNetResNet("tv-resnet18").eval()
    normalised = ImageNetResNet("tv-resnet18", normalise=True).eval()
    normalised.load_state_dict(plain.state_dict())
    x = torch.rand(1, 3, 64, 64)
    mean, std = torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1), torch.tensor(IMAGENET_STD).view(1, 3, 1, 1)
    with torch.no_grad():
        a, b = normalised(x), plain((x - mean) / std)
    assert all(torch.allclose(u, v, atol=1e-6) for u, v in zip(a, b))
    with torch.no_grad():
        assert not torch.allclose(normalised(x)[4], plain(x)[4], atol=1e-3)


def test_config_rules_and_old_config_dicts():
    assert DepthNetConfig().shortcut == "projection" and DepthNetConfig(encoder="resnet18").shortcut == "projection"
    assert DepthNetConfig(encoder="tv-resnet50").to_dict() == {
        "encoder": "tv-resnet50",
        "decoder_base_channels": 16,
        "shortcut": "identity",
        "input_normalisation": "none",
    }
    # A config written before input_normalisation existed: the paper's network, unnormalised.
    old = DepthNetConfig.from_dict({"encoder": "resnet50", "decoder_base_channels": 16, "shortcut": "projection"})
    assert old == DepthNetConfig() and old.input_normalisation == "none"
    with pytest.raises(
        ValueError, match=r"shortcut: tv-resnet18 has torchvision's shortcuts \('identity'\), got 'projection'"
    ):
        DepthNetConfig(encoder="tv-resnet18", shortcut="projection")
    with pytest.raises(
        ValueError, match=r"input_normalisation: 'imagenet' is for the ImageNet encoders .*got encoder 'resnet50'"
    ):
        DepthNetConfig(input_normalisation="imagenet")
    with pytest.raises(ValueError, match=r"input_normalisation: expected one of \('none', 'imagenet'\), got 'caffe'"):
        DepthNetConfig(encoder="tv-resnet18", input_normalisation="caffe")


def test_published_weights_are_torchvisions_imagenet1k_v1(tmp_path, monkeypatch):
    monkeypatch.setenv("TORCH_HOME", str(tmp_path))
    assert {k: w.url for k, w in IMAGENET_WEIGHTS.items()} == {
        "tv-resnet18": "https://download.pytorch.org/models/resnet18-f37072fd.pth",
        "tv-resnet50": "https://download.pytorch.org/models/resnet50-0676ba61.pth",
    }
    assert IMAGENET_WEIGHTS["tv-resnet50"].cache_path() == tmp_path / "hub" / "checkpoints" / "resnet50-0676ba61.pth"


def _no_network(*args, **kwargs):
    raise urllib.error.URLError(OSError(-3, "Temporary failure in name resolution"))


def _place(tmp_path, monkeypatch, name: str, state: dict) -> None:
    """Put ``state`` where torch.hub caches ``name``'s weights under TORCH_HOME=tmp_path; no download possible."""
    monkeypatch.setenv("TORCH_HOME", str(tmp_path))
    monkeypatch.setattr(torch.hub, "download_url_to_file", _no_network)
    path = IMAGENET_WEIGHTS[name].cache_path()
    path.parent.mkdir(parents=True, exist_ok=True)
    torch.save(state, path)


def test_weights_load_from_torchs_cache_without_the_network(tmp_path, monkeypatch):
    torch.manual_seed(7)
    published = ImageNetResNet("tv-resnet18").state_dict()
    # As the published file: with the classifier, and without the batch-norm step counters.
    saved = {k: v for k, v in published.items() if not k.endswith("num_batches_tracked")}
    saved |= {"fc.weight": torch.randn(1000, 512), "fc.bias": torch.randn(1000)}
    _place(tmp_path, monkeypatch, "tv-resnet18", saved)
    fetched = fetch_imagenet_state_dict("tv-resnet18", progress=False)
    assert "fc.weight" not in fetched and len(fetched) == len(saved) - 2
    torch.manual_seed(8)
    net = DepthNet(DepthNetConfig(encoder="tv-resnet18", decoder_base_channels=4, input_normalisation="imagenet"))
    decoder_before = {k: v.clone() for k, v in net.decoder.state_dict().items()}
    assert not torch.equal(net.encoder.conv1.weight, published["conv1.weight"])
    origin = load_imagenet_weights(net, progress=False)
    assert origin == {"encoder": "imagenet", "weights": "https://download.pytorch.org/models/resnet18-f37072fd.pth"}
    assert all(torch.equal(net.encoder.state_dict()[k], published[k]) for k in saved if not k.startswith("fc."))
    assert int(net.encoder.bn1.num_batches_tracked) == 0
    assert all(torch.equal(v, decoder_before[k]) for k, v in net.decoder.state_dict().items())
    # The model file records the normalisation and the origin; read back, the network is the same.
    path = tmp_path / "depth_net.pt"
    save_depth_net(path, net.eval(), ModelDescription(64, 128, initialised_from=origin))
    read = read_model_file(path)
    assert read.net.config.input_normalisation == "imagenet" and read.description.initialised_from == origin
    x = torch.rand(1, 3, 64, 128)
    with torch.no_grad():
        assert all(torch.equal(a, b) for a, b in zip(net(x), read.net(x)))


def test_offline_is_one_line_naming_the_address_and_the_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("TORCH_HOME", str(tmp_path))
    monkeypatch.setattr(torch.hub, "download_url_to_file", _no_network)
    net = DepthNet(DepthNetConfig(encoder="tv-resnet50", decoder_base_channels=2, input_normalisation="imagenet"))
    with pytest.raises(PretrainedWeightsError) as caught:
        load_imagenet_weights(net, progress=False)
    line = str(caught.value)
    target = tmp_path / "hub" / "checkpoints" / "resnet50-0676ba61.pth"
    assert line == (
        f"ImageNet weights for tv-resnet50: download failed (URLError: [Errno -3] Temporary failure in name "
        f"resolution); fetch https://download.pytorch.org/models/resnet50-0676ba61.pth on a machine with "
        f"network and place it at {target} (torch's cache, under $TORCH_HOME)"
    )
    assert isinstance(caught.value, ValueError) and "\n" not in line  # the command lines' one line, rc 2
    assert not target.exists()


def test_a_wrong_or_damaged_file_in_the_cache_is_one_line(tmp_path, monkeypatch):
    _place(tmp_path, monkeypatch, "tv-resnet18", ImageNetResNet("tv-resnet50").state_dict())
    net = DepthNet(DepthNetConfig(encoder="tv-resnet18", decoder_base_channels=2, input_normalisation="imagenet"))
    before = net.encoder.conv1.weight.clone()
    with pytest.raises(
        PretrainedWeightsError,
        match=r"resnet18-f37072fd.pth is not tv-resnet18's weights \(unexpected "
        r"\['layer1.0.bn3.bias', .*other shapes \['layer1.0.conv1.weight'",
    ):
        load_imagenet_weights(net, progress=False)
    assert torch.equal(before, net.encoder.conv1.weight)  # nothing half-loaded
    IMAGENET_WEIGHTS["tv-resnet18"].cache_path().write_bytes(b"not a torch file")
    with pytest.raises(PretrainedWeightsError, match=r"resnet18-f37072fd.pth does not load \(.*; fetch https://"):
        load_imagenet_weights(net, progress=False)


def test_imagenet_weights_need_an_imagenet_encoder_and_normalisation():
    with pytest.raises(
        ValueError, match=r"ImageNet weights exist for the encoders \['tv-resnet18', 'tv-resnet50'\], not 'resnet18'"
    ):
        load_imagenet_weights(DepthNet(DepthNetConfig(encoder="resnet18", decoder_base_channels=2)))
    with pytest.raises(ValueError, match=r"ImageNet-normalised input: input_normalisation 'imagenet', got 'none'"):
        load_imagenet_weights(DepthNet(DepthNetConfig(encoder="tv-resnet18", decoder_base_channels=2)))
