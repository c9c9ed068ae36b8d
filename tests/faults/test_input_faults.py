"""Bad inputs to the semidepth commands: caches verify-cache would flag (checked at open; checksums with
--verify), predict's colliding output names and a file as --out."""

from __future__ import annotations

import shutil

import h5py
import pytest

from kittiprep.testing import empty_cache, flip_pixel
from semidepth.cli import main
from tests.faults.harness import TRAIN_OPTIONS


def _damaged(tiny_cache, tmp_path, damage):
    path = tmp_path / "damaged.h5"
    shutil.copy(tiny_cache, path)
    damage(path)
    return path


def _unfinished(path):
    with h5py.File(path, "r+") as f:
        f.attrs["complete"] = False


def _miscounted(path):
    with h5py.File(path, "r+") as f:
        f.attrs["n_samples"] = 99


@pytest.mark.parametrize(
    "damage, fragment",
    [
        (_unfinished, "did not finish (complete=False)"),
        (empty_cache, "the cache holds no samples"),
        (_miscounted, "attribute n_samples = 99, but the file holds 12 samples"),
    ],
)
def test_train_and_evaluate_refuse_what_verify_cache_refuses(
    tiny_cache, synth_drive, tmp_path, capsys, damage, fragment
):
    synth, _ = synth_drive
    cache = _damaged(tiny_cache, tmp_path, damage)
    run_dir = tmp_path / "run"
    assert main(["train", "--cache", str(cache), "--out", str(run_dir), *TRAIN_OPTIONS]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"{cache}: " in err and fragment in err, err
    assert not run_dir.exists()
    assert (
        main(
            [
                "evaluate",
                "--checkpoint",
                str(tmp_path / "never_read.pt"),
                "--cache",
                str(cache),
                "--annotated",
                str(synth.out / "data_depth_annotated"),
                "--quiet",
            ]
        )
        == 2
    )
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and fragment in err, err


def test_verify_checks_every_sample_read(tiny_cache, synth_drive, tmp_path, capsys, tiny_net):
    synth, _ = synth_drive
    cache = _damaged(tiny_cache, tmp_path, lambda p: [flip_pixel(p, i) for i in range(1, 12)])  # all but sample 0
    run_dir = tmp_path / "run"
    new = ["train", "--cache", str(cache), "--out", str(run_dir), "--max-steps", "1", *TRAIN_OPTIONS]
    assert main([*new, "--verify"]) == 2  # sample 0 passes (read first, at the start); the first batch does not
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "checksum mismatch (data changed since the build)" in err and str(cache) in err, err
    # The same from a DataLoader worker (torch re-raises it as a RuntimeError holding the worker's traceback).
    assert main([*new, "--verify", "--workers", "1"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "checksum mismatch (data changed since the build)" in err and str(cache) in err, err
    assert "Traceback" not in err and "DataLoader worker" not in err, err
    assert not (run_dir / "checkpoint.pt").exists()
    assert main([*new]) == 0  # without --verify the reader trusts the file (the retry is not blocked either)
    capsys.readouterr()
    annotated = ["--annotated", str(synth.out / "data_depth_annotated"), "--quiet"]
    checkpoint = str(run_dir / "checkpoint.pt")
    assert main(["evaluate", "--checkpoint", checkpoint, "--cache", str(cache), "--verify", *annotated]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "sample 1 (" in err and "checksum mismatch" in err, err
    assert main(["evaluate", "--checkpoint", checkpoint, "--cache", str(tiny_cache), "--verify", *annotated]) == 0


def test_predict_refuses_colliding_names_and_a_file_as_out(synth_drive, tmp_path, capsys):
    synth, _ = synth_drive
    image = next((synth.out / "raw").rglob("image_02/data/*.png"))
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    a, b = tmp_path / "a" / "x.png", tmp_path / "b" / "x.jpg"
    shutil.copy(image, a)
    shutil.copy(image, b)
    out = tmp_path / "pred"
    assert main(["predict", str(a), str(b), "--checkpoint", str(tmp_path / "never_read.pt"), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err == (
        f"semidepth predict: error: {a} and {b} would both write {out / 'x_depth.png'}; "
        "predict them into separate --out folders (or rename one)\n"
    )
    assert not out.exists()
    file_out = tmp_path / "taken.txt"
    file_out.write_text("mine")
    assert main(["predict", str(a), "--checkpoint", str(tmp_path / "never_read.pt"), "--out", str(file_out)]) == 2
    err = capsys.readouterr().err
    assert err == f"semidepth predict: error: --out {file_out}: is a file; expected a folder for the depth maps\n"
    assert file_out.read_text() == "mine"
