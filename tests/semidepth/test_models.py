"""DepthNet: shapes, output range, configuration, parameter counts, save/load round trip."""

from __future__ import annotations

import pytest
import torch

from semidepth.models import (
    DepthNet,
    DepthNetConfig,
    ModelDescription,
    ResidualEncoder,
    count_parameters,
    load_depth_net,
    read_model_file,
    save_depth_net,
)


@pytest.fixture(scope="module")
def resnet50() -> DepthNet:
    torch.manual_seed(0)
    return DepthNet().eval()


@pytest.fixture(scope="module")
def resnet18() -> DepthNet:
    torch.manual_seed(0)
    return DepthNet(DepthNetConfig(encoder="resnet18")).eval()


def _shapes(outputs: list[torch.Tensor]) -> list[tuple[int, ...]]:
    return [tuple(o.shape) for o in outputs]


def test_resnet50_outputs_at_256x512(resnet50):
    with torch.no_grad():
        out = resnet50(torch.rand(1, 3, 256, 512))
    assert _shapes(out) == [(1, 1, 256, 512), (1, 1, 128, 256), (1, 1, 64, 128), (1, 1, 32, 64)]
    for rho in out:
        assert rho.min().item() > 0.0 and rho.max().item() < 1.0


def test_resnet18_outputs_at_64x128_and_batch_free(resnet18):
    with torch.no_grad():
        out3 = resnet18(torch.rand(3, 3, 64, 128))
        out1 = resnet18(torch.rand(1, 3, 128, 64))
    assert _shapes(out3) == [(3, 1, 64 >> s, 128 >> s) for s in range(4)]
    assert _shapes(out1) == [(1, 1, 128 >> s, 64 >> s) for s in range(4)]
    assert all(((o > 0) & (o < 1)).all() for o in out3)


def test_samples_are_independent(resnet18):
    # No layer mixes the batch: a sample's output does not depend on its batch mates.
    torch.manual_seed(1)
    x = torch.rand(2, 3, 64, 64)
    with torch.no_grad():
        both = resnet18(x)
        alone = resnet18(x[1:])
    assert all(torch.allclose(b[1:], a, atol=1e-6) for b, a in zip(both, alone))


def test_encoder_features():
    enc = ResidualEncoder("resnet50")
    assert enc.skip_channels == (64, 64, 256, 512, 1024, 2048)
    with torch.no_grad():
        feats = enc(torch.rand(1, 3, 64, 128))
    expected = [(c, 64 >> (i + 1), 128 >> (i + 1)) for i, c in enumerate(enc.skip_channels)]
    assert [tuple(f.shape[1:]) for f in feats] == expected
    assert ResidualEncoder("resnet18").skip_channels == (64, 64, 64, 128, 256, 512)


def test_parameter_counts():
    counts = {
        (enc, sc): count_parameters(DepthNet(DepthNetConfig(encoder=enc, shortcut=sc)))
        for enc in ("resnet50", "resnet18")
        for sc in ("projection", "identity")
    }
    print({f"{e}/{s}": f"{n / 1e6:.2f}M" for (e, s), n in counts.items()})
    # Monodepth's resnet50 (2 output channels, projection shortcut in every block): about 58.5M.
    assert counts["resnet50", "projection"] == 58_448_836
    assert counts["resnet50", "identity"] == 49_462_980
    assert counts["resnet18", "identity"] == 20_205_188
    assert 15e6 < counts["resnet18", "projection"] < 25e6


def test_save_load_round_trip(tmp_path):
    torch.manual_seed(3)
    net = DepthNet(DepthNetConfig(encoder="resnet18", decoder_base_channels=8, shortcut="identity")).eval()
    path = tmp_path / "net.pt"
    save_depth_net(path, net, ModelDescription(64, 192, recipe={"name": "paper"}, cache={"path": "c.h5"}))
    payload = torch.load(path, weights_only=True)
    assert (payload["format"], payload["version"]) == ("semidepth.DepthNet", 2)
    assert payload["config"] == {
        "encoder": "resnet18",
        "decoder_base_channels": 8,
        "shortcut": "identity",
        "input_normalisation": "none",
    }
    assert payload["inference"]["height"] == 64 and payload["inference"]["width"] == 192
    assert (payload["inference"]["min_depth"], payload["inference"]["max_depth"]) == (1e-3, 80.0)
    assert payload["inference"]["convention"]["unit"] == "1/m"
    assert payload["training"] == {"recipe": {"name": "paper"}, "cache": {"path": "c.h5"}, "initialised_from": None}
    read = read_model_file(path)
    assert read.version == 2 and read.description == ModelDescription(
        64, 192, recipe={"name": "paper"}, cache={"path": "c.h5"}
    )
    loaded = load_depth_net(path)
    assert loaded.config == net.config and not loaded.training
    x = torch.rand(2, 3, 64, 128)
    with torch.no_grad():
        assert all(torch.equal(a, b) for a, b in zip(net(x), loaded(x)))
    torch.save({"format": "other"}, tmp_path / "bad.pt")
    with pytest.raises(
        ValueError,
        match=r"not a semidepth checkpoint \(or damaged\): .*bad.pt \(format .other., expected .semidepth.DepthNet. or a training checkpoint holding one\)",
    ):
        load_depth_net(tmp_path / "bad.pt")


def test_a_file_of_another_version_or_convention_is_refused(tmp_path):
    torch.manual_seed(4)
    net = DepthNet(DepthNetConfig(encoder="resnet18", decoder_base_channels=2)).eval()
    path = tmp_path / "old.pt"
    torch.save(
        {"format": "semidepth.DepthNet", "version": 1, "config": net.config.to_dict(), "state_dict": net.state_dict()},
        path,
    )
    with pytest.raises(ValueError, match=r"old.pt \(semidepth.DepthNet version 1, expected 2\)"):
        read_model_file(path)
    changed = torch.load(path, weights_only=True)
    changed["version"], changed["inference"] = (
        2,
        {"height": 64, "width": 128, "min_depth": 1e-3, "max_depth": 80.0, "convention": {"output": "depth"}},
    )
    torch.save(changed, path)
    with pytest.raises(ValueError, match=r"description of the network is malformed \(output convention"):
        read_model_file(path)


def test_model_description_is_checked():
    with pytest.raises(ValueError, match=r"ModelDescription.height: expected a positive multiple of 64, got 100"):
        ModelDescription(100, 128)
    with pytest.raises(ValueError, match=r"depth range: expected 0 < min < max, got 80.0 .. 1.0"):
        ModelDescription(64, 128, 80.0, 1.0)


def test_bad_inputs_and_configs(resnet18):
    with pytest.raises(ValueError, match=r"multiples of 64.*H=60, W=128"):
        resnet18(torch.rand(1, 3, 60, 128))
    with pytest.raises(ValueError, match=r"expected shape \(B, 3, H, W\), got \(1, 1, 64, 64\)"):
        resnet18(torch.rand(1, 1, 64, 64))
    with pytest.raises(TypeError, match=r"floating-point"):
        resnet18(torch.zeros(1, 3, 64, 64, dtype=torch.uint8))
    with pytest.raises(
        ValueError,
        match=r"DepthNetConfig.encoder: expected one of \['resnet50', 'resnet18', 'tv-resnet18', 'tv-resnet50'\]",
    ):
        DepthNetConfig(encoder="vgg")
    with pytest.raises(ValueError, match=r"decoder_base_channels"):
        DepthNetConfig(decoder_base_channels=0)
    with pytest.raises(ValueError, match=r"DepthNetConfig.shortcut"):
        DepthNetConfig(shortcut="none")
    with pytest.raises(ValueError, match=r"unknown keys \['width'\]"):
        DepthNetConfig.from_dict({"encoder": "resnet18", "width": 3})


def test_light_decoder_trains_a_step():
    torch.manual_seed(2)
    net = DepthNet(DepthNetConfig(encoder="resnet18", decoder_base_channels=4))
    x = torch.rand(2, 3, 64, 64)
    loss = sum(o.mean() for o in net(x))
    loss.backward()
    grads = [p.grad for p in net.parameters()]
    assert all(g is not None and torch.isfinite(g).all() for g in grads)
    assert sum(bool(g.abs().sum() > 0) for g in grads) == len(grads)
