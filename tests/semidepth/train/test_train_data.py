"""The synthetic stereo dataset (geometry it claims) and the on-load resizing of samples."""

from __future__ import annotations

import pytest
import torch

from kitbase.resize import resize_image
from semidepth.data.sample import check_sample, to_float, to_uint8
from semidepth.losses import reconstruct_left_from_right
from semidepth.testing import SyntheticStereo
from semidepth.train.data import ResizedDataset, resize_sparse


def test_synthetic_follows_the_contract_and_its_geometry():
    ds = SyntheticStereo(3, 64, 128, seed=0, density=0.1)
    assert len(ds) == 3
    s = ds[1]
    check_sample(s, 64, 128)
    assert s["index"].item() == 1 and s["bf"].item() == pytest.approx(0.31 * 128)
    rho = ds.true_rho(1)
    assert rho[0, 0, 0].item() == pytest.approx(1 / 40) and rho[0, -1, 0].item() == pytest.approx(1 / 5)
    assert s["left"].dtype == torch.uint8 and s["left"].max() > 200  # 8-bit, full range used
    for view in ("left", "right"):
        m = s[f"rho_{view}"] > 0
        assert 0.05 < m.float().mean() < 0.09  # 10% of the lower two thirds
        assert not m[:, : 64 // 3].any()
        assert torch.allclose(s[f"rho_{view}"][m], rho[m])
    # right(x - d) == left(x) with the claimed disparity (up to linear interpolation, applied twice)
    errors = {}
    for factor in (0.9, 1.0, 1.1):
        rebuilt = reconstruct_left_from_right(to_float(s["right"][None]), factor * s["bf"] * rho[None])
        errors[factor] = (rebuilt - to_float(s["left"][None]))[..., 10:].abs().mean().item()
    assert errors[1.0] < 0.025
    assert errors[1.0] < 0.7 * min(errors[0.9], errors[1.1])
    assert not torch.equal(ds[0]["left"], ds[1]["left"])
    assert torch.equal(SyntheticStereo(3, 64, 128, seed=0, density=0.1)[1]["right"], s["right"])


def test_resize_sparse_keeps_the_nearest_surface():
    rho = torch.zeros(1, 4, 4)
    rho[0, 0, 0], rho[0, 1, 1], rho[0, 3, 3] = 0.1, 0.5, 0.2
    rho[0, 2, 2] = float("nan")  # invalid pixel: ignored
    out = resize_sparse(rho, 2, 2, "zbuffer")
    assert out.tolist() == [[[0.5, 0.0], [0.0, pytest.approx(0.2)]]]
    assert out[0, 1, 1].item() == rho[0, 3, 3].item()  # values copied, not recomputed through 1 / depth
    # A non-integer ratio uses the same rule (pixel containing the centre).
    out3 = resize_sparse(rho, 3, 3, "zbuffer")
    assert (out3 > 0).sum().item() == 3 and out3.max().item() == pytest.approx(0.5)
    # nearest: output pixel (i, j) samples source (floor((2i+1)*4/4), ...) = (2i+1, 2j+1) at 2 x 2
    assert resize_sparse(rho, 2, 2, "nearest").tolist() == [[[0.5, 0.0], [0.0, pytest.approx(0.2)]]]
    rho[0, 1, 1] = 0.0
    assert resize_sparse(rho, 2, 2, "nearest").tolist() == [[[0.0, 0.0], [0.0, pytest.approx(0.2)]]]
    assert resize_sparse(rho, 2, 2, "zbuffer")[0, 0, 0].item() == pytest.approx(0.1)
    with pytest.raises(ValueError, match="target resize: expected one of"):
        resize_sparse(rho, 2, 2, "bilinear")


def test_resized_dataset_scales_bf_and_keeps_the_contract():
    base = SyntheticStereo(2, 128, 256, seed=1, density=0.1)
    ds = ResizedDataset(base, 64, 128)
    assert ds.target_resize == "zbuffer"  # a dataset that records no rule
    s, b = ds[0], base[0]
    check_sample(s, 64, 128)
    assert s["bf"].item() == pytest.approx(b["bf"].item() / 2)
    # the cache stage's area rule; an exact 2 x 2 reduction is the block mean, rounded
    assert torch.equal(s["left"], torch.from_numpy(resize_image(b["left"].permute(1, 2, 0).numpy(), 64, 128)))
    block_mean = to_uint8(torch.nn.functional.avg_pool2d(to_float(b["left"][None]), 2)[0])
    assert (s["left"].int() - block_mean.int()).abs().max().item() <= 1
    # inverse depth is a physical quantity: resizing leaves the values, only the disparity scale changes
    kept = s["rho_left"][s["rho_left"] > 0]
    assert kept.min() >= b["rho_left"][b["rho_left"] > 0].min() - 1e-6
    assert (s["rho_left"] > 0).float().mean() > (b["rho_left"] > 0).float().mean()  # 2x2 blocks gather points


def test_resized_cache_follows_the_rule_its_targets_were_built_with(synth_drive, tmp_path):
    """A cache built with ``--target-resize nearest`` is served at another size by nearest
    sampling, a z-buffer cache by the z-buffer (which keeps more points)."""
    from kittiprep.cache.build import build_cache
    from kittiprep.cache.config import CacheConfig
    from semidepth.data.dataset import CacheDataset

    cfg, _ = synth_drive
    built = {}
    for rule in ("zbuffer", "nearest"):
        path = tmp_path / f"{rule}.h5"
        build_cache(
            CacheConfig(raw=cfg.out / "raw", out=path, source="raw", height=64, width=128, jobs=1, target_resize=rule),
            progress=False,
        )
        built[rule] = CacheDataset(path)
        assert built[rule].target_resize == rule
    for rule, base in built.items():
        ds = ResizedDataset(base, 32, 64)
        assert ds.target_resize == rule
        rho = base[1]["rho_left"]
        out = ds[1]["rho_left"]
        rows = (2 * torch.arange(32) + 1) * 64 // 64
        cols = (2 * torch.arange(64) + 1) * 128 // 128
        sampled = rho[0][rows][:, cols]
        if rule == "nearest":
            assert torch.equal(out[0], sampled)
        else:
            # every sampled point lands where it is sampled, and the z-buffer keeps the others too
            assert bool((out[0] > 0)[sampled > 0].all())
            assert (out > 0).float().mean() > (sampled > 0).float().mean() + 0.03


def test_contract_conversions_round_trip_8_bit_values():
    values = torch.arange(256, dtype=torch.uint8).view(1, 16, 16)
    assert torch.equal(to_uint8(to_float(values)), values)
    assert to_float(values).max().item() == 1.0 and to_float(values).dtype == torch.float32
    assert to_uint8(torch.tensor([-0.5, 0.5 / 255, 0.6 / 255, 2.0])).tolist() == [0, 0, 1, 255]  # round half even


def test_check_sample_rejects_float_images_masks_and_negative_targets():
    s = SyntheticStereo(1, 64, 128)[0]
    check_sample(s, 64, 128)
    with pytest.raises(ValueError, match=r"sample\['left'\]: expected \(3, 64, 128\) torch.uint8"):
        check_sample(dict(s, left=to_float(s["left"])), 64, 128)
    with pytest.raises(ValueError, match="unexpected keys \\['mask_left'\\]"):
        check_sample(dict(s, mask_left=s["rho_left"] > 0), 64, 128)
    with pytest.raises(ValueError, match="finite and >= 0"):
        check_sample(dict(s, rho_left=-s["rho_left"]), 64, 128)


def test_training_at_another_size_than_the_cache_s_says_so_and_config_json_records_it(raw_cache, tmp_path, capsys):
    """A 64 x 128 cache trained at 128 x 256 is upsampled on loading: one line says so, config.json
    records the samples' size, and a resume reads that config back."""
    import json

    from semidepth.data.dataset import CacheDataset
    from semidepth.train.config import TrainConfig
    from semidepth.train.session import SERVED_FROM, read_config, train

    config = TrainConfig(
        out=tmp_path / "run",
        cache=raw_cache,
        height=128,
        width=256,
        encoder="resnet18",
        decoder_channels=4,
        batch_size=2,
        max_steps=1,
        progress=False,
        threads=1,
    )
    train(config, CacheDataset(raw_cache), tensorboard=False)
    lines = [ln for ln in capsys.readouterr().out.splitlines() if "on loading" in ln]
    assert lines == [
        f"semidepth train: the samples are 64x128, the run trains at 128x256: each is upsampled on "
        f"loading (images by area, targets by the zbuffer rule, bf with the width); "
        f"{tmp_path / 'run' / 'config.json'} records it "
        f"({SERVED_FROM})"
    ]
    assert json.loads((tmp_path / "run" / "config.json").read_text())[SERVED_FROM] == {"height": 64, "width": 128}
    assert read_config(tmp_path / "run") == config
    train(
        TrainConfig(
            out=tmp_path / "same",
            cache=raw_cache,
            height=64,
            width=128,
            encoder="resnet18",
            decoder_channels=4,
            batch_size=2,
            max_steps=1,
            progress=False,
            threads=1,
        ),
        CacheDataset(raw_cache),
        tensorboard=False,
    )
    assert "on loading" not in capsys.readouterr().out
    assert SERVED_FROM not in json.loads((tmp_path / "same" / "config.json").read_text())
