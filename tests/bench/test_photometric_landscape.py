"""bench/studies/photometric_landscape.py, run as a script on the 12-frame synthetic drive's raw cache.

With the true inverse depth, the right view warps onto the left: the reconstruction error of
every bin nearer than 40 m is least at k = 1 (no scaling) and grows on both sides. Beyond 40 m
a disparity at 64 x 128 is under a pixel and the curve is flat (2 frames: minimum at k = 1.1).
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

SCRIPT = Path(__file__).resolve().parents[2] / "bench" / "studies" / "photometric_landscape.py"


def _table(stdout: str) -> dict[str, list[float]]:
    """``{bin: [error at each k]}`` from the printed table (the last column is the arg-min)."""
    rows = {}
    for line in stdout.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) > 3 and cells[0][:1].isdigit():
            rows[cells[0]] = [float(c) for c in cells[2:-1]]
    return rows


def test_the_minimum_of_every_near_bin_is_at_the_true_depth(synth_drive, raw_cache, tmp_path):
    cfg, _ = synth_drive
    work = tmp_path / "demo"
    (work / "cache").mkdir(parents=True)
    (work / "synth").symlink_to(cfg.out)
    (work / "cache" / "val.h5").symlink_to(raw_cache)
    done = subprocess.run(
        [sys.executable, str(SCRIPT), str(work), "--frames", "2"], capture_output=True, text=True, timeout=300
    )
    assert done.returncode == 0, done.stderr
    assert "2 frames at 64 x 128" in done.stdout
    rows = _table(done.stdout)
    assert set(rows) >= {"5-10", "10-20", "20-40"}, done.stdout
    scales = [0.6, 0.7, 0.8, 0.9, 1.0, 1.1, 1.25, 1.4, 1.6]
    at_one = scales.index(1.0)
    for name in ("5-10", "10-20", "20-40"):
        values = rows[name]
        assert len(values) == len(scales), (name, values)
        assert min(range(len(values)), key=values.__getitem__) == at_one, (name, values)
        assert values[0] > values[at_one] * 1.2 and values[-1] > values[at_one] * 1.2, (name, values)


def test_a_bad_frame_count_is_refused(tmp_path):
    done = subprocess.run(
        [sys.executable, str(SCRIPT), str(tmp_path), "--frames", "0"], capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 2 and "--frames: expected at least 1, got 0" in done.stderr
