"""The KITTI submission folder: the devkit's rules refused one by one on hand-made maps, and a
failed write that leaves nothing behind."""

from __future__ import annotations

import zipfile
from pathlib import Path

import cv2
import numpy as np
import pytest

from kitbase.errors import KittiFormatError
from kittiprep.io.images import write_depth_png
from semidepth.cli import main
from semidepth.evaluation import predict as submission
from semidepth.evaluation.files import check_submission, submission_warnings, zip_path

RANGE = (0.1, 80.0)


def _folder(root: Path, images: list[Path]) -> Path:
    folder = root / "submission"
    folder.mkdir()
    for image in images:
        write_depth_png(folder / image.name, np.full((8, 16), 10.0, np.float32))
    return folder


def _zip(folder: Path) -> None:
    with zipfile.ZipFile(zip_path(folder), "w") as z:
        for p in sorted(folder.iterdir()):
            z.write(p, arcname=p.name)


@pytest.mark.parametrize(
    "broken, message",
    [
        ("uint8", "expected a one-channel 16-bit PNG"),
        ("size", "expected a one-channel 16-bit PNG of its image's size 16x8"),
        ("missing", "missing"),
        ("extra", "extra"),
        ("metres", "expected depth x 256"),
        ("zip", "at the zip's root"),
    ],
)
def test_check_submission_refuses_each_broken_rule(tmp_path, broken, message, colour_pngs):
    images = colour_pngs(tmp_path)
    folder = _folder(tmp_path, images)
    first = folder / images[0].name
    _zip(folder)
    check_submission(folder, images, RANGE)  # the whole one passes
    if broken == "uint8":
        cv2.imwrite(str(first), np.full((8, 16), 10, np.uint8))
    elif broken == "size":
        write_depth_png(first, np.full((8, 15), 10.0, np.float32))
    elif broken == "missing":
        first.unlink()
    elif broken == "extra":
        write_depth_png(folder / "0000000002.png", np.full((8, 16), 10.0, np.float32))
    elif broken == "metres":
        cv2.imwrite(str(first), np.full((8, 16), 10, np.uint16))  # 10 m written as 10, not 2560: 0.04 m
    if broken != "zip":
        _zip(folder)
    else:
        with zipfile.ZipFile(zip_path(folder), "w") as z:
            z.write(first, arcname="sub/" + first.name)
    with pytest.raises(KittiFormatError, match=message):
        check_submission(folder, images, RANGE)


def test_submission_warnings_name_a_count_or_names_not_the_test_sets():
    assert len(submission_warnings([Path(f"{i:010d}.png") for i in range(500)])) == 0
    few = submission_warnings([Path(f"{i:010d}.png") for i in range(3)])
    assert len(few) == 1 and "3 predictions" in few[0] and "500" in few[0]
    assert any("x.png is not" in w for w in submission_warnings([Path("x.png")]))


def test_a_submission_is_whole_or_absent(tiny_model, tmp_path, capsys, monkeypatch, colour_pngs):
    images = colour_pngs(tmp_path / "in")
    out = tmp_path / "sub"
    jpg = tmp_path / "in" / "image" / "0000000002.jpg"
    cv2.imwrite(str(jpg), np.full((8, 16, 3), 100, np.uint8))
    common = ["predict", "--checkpoint", str(tiny_model), "--device", "cpu", "--kitti-submission", str(out)]
    assert main([*common, *map(str, images), str(jpg)]) == 2  # refused before anything is written
    assert "expected a .png test image" in capsys.readouterr().err
    assert not out.exists() and not zip_path(out).exists()

    def failing(*args, **kwargs):
        raise KittiFormatError(args[0], "a broken rule")

    monkeypatch.setattr(submission, "check_submission", failing)
    assert main([*common, *map(str, images)]) == 2
    assert "a broken rule" in capsys.readouterr().err
    assert (
        not out.exists()
        and not zip_path(out).exists()
        and sorted(p.name for p in tmp_path.iterdir()) == ["in", "model.pt"]
    )
    monkeypatch.undo()
    assert main([*common, *map(str, images)]) == 0
    assert "2 predictions; the benchmark's test set has 500" in capsys.readouterr().err
    assert sorted(p.name for p in out.iterdir()) == [p.name for p in images]
    with zipfile.ZipFile(zip_path(out)) as z:
        assert sorted(z.namelist()) == [p.name for p in images]


def test_predict_help_states_the_constants(capsys):
    from kitbase.protocol import KB_HEIGHT, KB_WIDTH
    from semidepth.evaluation.pictures import NEAREST_SHOWN_M

    with pytest.raises(SystemExit):
        main(["predict", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert f"({NEAREST_SHOWN_M:g} m to the depth cap)" in text and f"{KB_WIDTH} x {KB_HEIGHT} window" in text
