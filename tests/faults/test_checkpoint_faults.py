"""Bad checkpoints in ``train --resume``, ``evaluate`` and ``predict``: one line naming the file and the
cause, exit 2, never the advice to load with ``weights_only=False``; a crafted pickle runs nothing."""

from __future__ import annotations

import io
import os
import pickle
from pathlib import Path

import pytest
import torch

from semidepth.cli import main
from semidepth.models import DepthNet, DepthNetConfig, ModelDescription, save_depth_net
from semidepth.train.config import TrainConfig
from semidepth.train.session import write_config


class Crafted:
    """Unpickling it opens (creates) a file: any code could run instead."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (open, (str(self.marker), "w"))


def _files(folder: Path, marker: Path) -> dict[str, Path]:
    good = folder / "good.pt"
    save_depth_net(
        good, DepthNet(DepthNetConfig(encoder="resnet18", decoder_base_channels=4)), ModelDescription(64, 128)
    )
    data = good.read_bytes()
    zipped = io.BytesIO()
    torch.save({"format": "semidepth.DepthNet", "config": Crafted(marker)}, zipped)
    contents = {
        "truncated": data[: len(data) // 2],
        "random bytes": os.urandom(4096),
        "empty": b"",
        "crafted pickle": pickle.dumps(Crafted(marker)),
        "crafted torch.save": zipped.getvalue(),
        "a list of tensors": _saved([torch.zeros(2)]),
    }
    paths = {}
    for name, content in contents.items():
        paths[name] = folder / (name.replace(" ", "_") + ".pt")
        paths[name].write_bytes(content)
    return paths


def _saved(obj) -> bytes:
    buffer = io.BytesIO()
    torch.save(obj, buffer)
    return buffer.getvalue()


@pytest.fixture(scope="module")
def bad(tmp_path_factory):
    folder = tmp_path_factory.mktemp("bad_checkpoints")
    marker = folder / "CODE_RAN"
    files = _files(folder, marker)
    pickle.loads(files["crafted pickle"].read_bytes()).close()  # the crafted file is live: a plain unpickle runs it
    assert marker.exists()
    marker.unlink()
    return files, marker


COMMANDS = ("train --resume", "evaluate", "predict")


@pytest.mark.parametrize(
    "kind", ["truncated", "random bytes", "empty", "crafted pickle", "crafted torch.save", "a list of tensors"]
)
@pytest.mark.parametrize("command", COMMANDS)
def test_a_bad_checkpoint_is_one_line_and_runs_nothing(bad, kind, command, tiny_cache, synth_drive, tmp_path, capsys):
    files, marker = bad
    synth, _ = synth_drive
    path = files[kind]
    if command == "train --resume":
        run_dir = tmp_path / "run"
        run_dir.mkdir()
        write_config(
            TrainConfig(
                out=run_dir,
                cache=tiny_cache,
                height=64,
                width=128,
                batch_size=2,
                max_steps=2,
                encoder="resnet18",
                decoder_channels=4,
                progress=False,
            )
        )
        path = run_dir / "checkpoint.pt"
        path.write_bytes(files[kind].read_bytes())
        argv = ["train", "--resume", str(run_dir), "--threads", "1"]
    elif command == "evaluate":
        argv = [
            "evaluate",
            "--checkpoint",
            str(path),
            "--cache",
            str(tiny_cache),
            "--annotated",
            str(synth.out / "data_depth_annotated"),
            "--quiet",
        ]
    else:
        image = next((synth.out / "raw").rglob("image_02/data/*.png"))
        argv = ["predict", str(image), "--checkpoint", str(path), "--out", str(tmp_path / "pred")]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    assert err.startswith(
        f"semidepth {command.split()[0]}: error: not a semidepth checkpoint (or damaged): {path} ("
    ), err
    assert "weights_only" not in err and "Traceback" not in err
    assert not marker.exists()
    if command == "train --resume":
        assert sorted(p.name for p in path.parent.iterdir()) == ["checkpoint.pt", "config.json"]  # nothing written
    if command == "predict":
        assert not list((tmp_path / "pred").glob("*.png")) if (tmp_path / "pred").exists() else True
