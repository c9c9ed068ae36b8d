"""kittiprep verify-cache: a sound cache passes; each kind of damage is reported with its sample."""

from __future__ import annotations

import shutil

import h5py
import numpy as np
import pytest

from kitbase.errors import KittiFormatError
from kittiprep.cache.file import verify_cache
from kittiprep.cli import main
from kittiprep.testing import empty_cache


@pytest.fixture()
def cache(small_cache, tmp_path):
    """A private copy of the sound 4-sample cache, to damage."""
    path = tmp_path / "c.h5"
    shutil.copy(small_cache[0], path)
    return path


def flip_byte(path, dataset: str, coord: tuple[int, ...], offset: int = 0) -> None:
    """Flip one byte of the file inside the stored chunk of ``dataset`` that holds ``coord``."""
    with h5py.File(path, "r") as f:
        info = f[dataset].id.get_chunk_info_by_coord(coord)
    with open(path, "r+b") as fh:
        fh.seek(info.byte_offset + offset)
        byte = fh.read(1)
        fh.seek(info.byte_offset + offset)
        fh.write(bytes([byte[0] ^ 0x5A]))


def test_a_sound_cache_passes(small_cache, capsys):
    report = verify_cache(small_cache[0])
    assert report.ok and report.samples == 4
    assert main(["verify-cache", str(small_cache[0])]) == 0
    assert "4 samples, OK" in capsys.readouterr().out


def test_a_flipped_byte_is_reported_with_its_sample(cache, capsys):
    flip_byte(cache, "right", (2, 0, 0, 0), offset=5000)
    report = verify_cache(cache)
    assert report.problems == [
        "sample 2 (2011_09_26/2011_09_26_drive_9001_sync frame 2): checksum mismatch (data changed since the build)"
    ]
    assert main(["verify-cache", str(cache)]) == 1
    assert "1 problem(s)" in capsys.readouterr().out


def test_a_flipped_byte_in_the_sparse_targets(cache):
    with h5py.File(cache, "r") as f:
        start = int(f["targets/left/offsets"][3])
    # One chunk holds several samples' targets: flip the first rho byte of sample 3.
    flip_byte(cache, "targets/left/rho", (0,), offset=4 * start + 1)
    problems = verify_cache(cache).problems
    assert problems[0].startswith("sample 3 (") and "checksum mismatch" in problems[0]
    assert all(p.startswith("sample 3 (") for p in problems)


@pytest.mark.parametrize(
    "value, fragment",
    [
        (np.nan, "left targets hold NaN or inf"),
        (np.inf, "left targets hold NaN or inf"),
        (-0.5, "left inverse depth outside (0, 10] 1/m"),
        (25.0, "left inverse depth outside (0, 10] 1/m"),
    ],
)
def test_bad_target_values(cache, value, fragment):
    with h5py.File(cache, "r+") as f:
        f["targets/left/rho"][int(f["targets/left/offsets"][1]) + 7] = value
    problems = verify_cache(cache).problems
    assert any(p.startswith("sample 1 (") and fragment in p for p in problems), problems
    assert any("sample 1 (" in p and "checksum mismatch" in p for p in problems)


def test_bad_pixel_indices_and_scalars(cache):
    with h5py.File(cache, "r+") as f:
        a = int(f["targets/right/offsets"][0])
        f["targets/right/index"][a + 1] = f["targets/right/index"][a]  # not ascending
        f["bf"][2] = -1.0
        f["K_left"][3, 0, 0] = np.nan
    text = "\n".join(verify_cache(cache).problems)
    assert "sample 0 (" in text and "right target pixels not ascending inside 64x128" in text
    assert "bf = -1.0, expected > 0" in text and "K_left holds NaN or inf" in text


def test_structure_problems(cache):
    with h5py.File(cache, "r+") as f:
        f["checksum"].resize(3, axis=0)
    assert any("sample counts disagree" in p for p in verify_cache(cache).problems)
    with h5py.File(cache, "r+") as f:
        del f["bf"]
        f.attrs["height"] = 32
    problems = verify_cache(cache).problems
    assert "dataset 'bf' is missing" in problems
    assert any("dataset 'left': expected (N, 3, 32, 128) uint8, got (4, 3, 64, 128) uint8" in p for p in problems)


def test_another_schema_version_or_not_a_cache(cache, tmp_path, capsys):
    with h5py.File(cache, "r+") as f:
        f.attrs["schema_version"] = 2
    with pytest.raises(
        KittiFormatError, match="cache schema version 2, but this version of kittiprep reads version 1 only"
    ):
        verify_cache(cache)
    assert main(["verify-cache", str(cache)]) == 2
    assert "rebuild the cache" in capsys.readouterr().err
    junk = tmp_path / "junk.h5"
    junk.write_bytes(b"nope")
    with pytest.raises(KittiFormatError, match="not a readable HDF5 file"):
        verify_cache(junk)
    with h5py.File(tmp_path / "other.h5", "w") as f:
        f["x"] = 1
    with pytest.raises(KittiFormatError, match="not a kittiprep cache"):
        verify_cache(tmp_path / "other.h5")
    with pytest.raises(KittiFormatError, match="cache file does not exist"):
        verify_cache(tmp_path / "none.h5")


def test_an_unfinished_cache_fails_in_one_line(cache, capsys):
    with h5py.File(cache, "r+") as f:
        f.attrs["complete"] = False
    with pytest.raises(KittiFormatError, match="did not finish"):
        verify_cache(cache)
    assert main(["verify-cache", str(cache)]) == 2
    captured = capsys.readouterr()
    assert captured.err.count("\n") == 1 and str(cache) in captured.err and "complete=False" in captured.err


def test_an_empty_cache_fails_in_one_line(cache, capsys):
    empty_cache(cache)
    with pytest.raises(KittiFormatError, match="holds no samples"):
        verify_cache(cache)
    assert main(["verify-cache", str(cache)]) == 2
    captured = capsys.readouterr()
    assert captured.err.count("\n") == 1 and str(cache) in captured.err
