"""``kittiprep inspect``'s disk estimate against the caches built from the real frames of
../shared/kitti_real, at other resolutions than 256 x 512: the target density is measured at
the asked size (it rises as the size falls), and HDF5's whole chunks are counted."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from kittiprep.cli import main

REAL = Path(__file__).resolve().parents[3].parent / "shared" / "kitti_real"
RAW, ANNOTATED = REAL / "raw", REAL / "data_depth_annotated"
DRIVE = "2011_09_26_drive_0009_sync"

pytestmark = pytest.mark.skipif(
    not (RAW / "2011_09_26" / DRIVE).is_dir(), reason=f"the real KITTI frames ({REAL}) are absent"
)


@pytest.mark.parametrize(
    "source, height, width, density",
    [("annotated", 128, 256, (0.40, 0.48)), ("raw", 128, 256, (0.27, 0.35)), ("annotated", 64, 128, (0.50, 0.70))],
)
def test_inspect_estimates_the_cache_it_builds_within_15_percent(source, height, width, density, tmp_path, capsys):
    split = tmp_path / "split.txt"  # annotated: drive 0001's three annotated frames; raw: 12 frames of drive 0009
    split.write_text(
        "".join(f"2011_09_26/{DRIVE} {k} l\n" for k in range(12))
        if source == "raw"
        else "".join(f"2011_09_26/2011_09_26_drive_0001_sync {k} l\n" for k in (5, 25, 45))
    )
    roots = ["--annotated", str(ANNOTATED)] if source == "annotated" else []
    common = [*roots, "--split", str(split), "--source", source]
    assert main(["inspect", str(RAW), *common, "--resolution", f"{height}x{width}", "--json"]) == 0
    disk = json.loads(capsys.readouterr().out)["cache_disk"]
    # Measured at the asked size.
    assert disk["density_frames"] == 3 and density[0] < disk["target_fraction"] < density[1]
    out = tmp_path / "c.h5"
    assert (
        main(
            [
                "cache",
                "--raw",
                str(RAW),
                *common,
                "--height",
                str(height),
                "--width",
                str(width),
                "--out",
                str(out),
                "--jobs",
                "1",
                "--quiet",
            ]
        )
        == 0
    )
    built = out.stat().st_size
    assert abs(disk["estimate_bytes"] - built) / built < 0.15, (disk, built)
