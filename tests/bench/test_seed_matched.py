"""bench/studies/seed_matched.py, run as a script on the measured results file: both studies'
per-seed tables are read and each claim tested seed by seed."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
SCRIPT = REPO / "bench" / "studies" / "seed_matched.py"


def _rows(stdout: str) -> dict[tuple[str, str], list[str]]:
    out = {}
    for line in stdout.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 9 and cells[1] in ("sparse", "dense", "beyond_lidar"):
            out[cells[0], cells[1]] = cells[2:]
    return out


def test_both_studies_read_seed_by_seed(tmp_path):
    done = subprocess.run([sys.executable, str(SCRIPT)], capture_output=True, text=True, timeout=120, cwd=REPO)
    assert done.returncode == 0, done.stderr
    assert "Study `paper` (5 seeds a row)" in done.stdout and "Study `density` (5 seeds a row)" in done.stdout
    rows = _rows(done.stdout)
    assert len(rows) == 21 + 9
    # Raw LiDAR with and without the audit's artifacts, the annotated maps, seeds 0-4 of the results file:
    # per-seed differences -0.0027 -0.0032 -0.0219 +0.0005 -0.0146, mean -0.0084, paired t -1.98 with 4 df.
    seeds, improvement, r, t, p, *_ = rows[
        "do artifacts hurt? raw LiDAR without the audit's artifacts beats raw LiDAR", "sparse"
    ]
    assert (seeds, t, p) == ("5", "-1.98 (4)", "0.12") and improvement.startswith("-0.0084 [")


def test_a_file_without_the_table_is_one_line(tmp_path):
    empty = tmp_path / "ablation.md"
    empty.write_text("# nothing measured\n")
    done = subprocess.run(
        [sys.executable, str(SCRIPT), "--results", str(empty)], capture_output=True, text=True, timeout=120, cwd=REPO
    )
    assert done.returncode == 2 and done.stderr.strip().splitlines() == [
        f"seed_matched.py: error: {empty}: no table of every run's Abs Rel (a line starting '| row | sparse s')"
    ]
    # A run's cell missing from a row is refused, naming the line (seeds other than 0-4 are read as they come).
    short = tmp_path / "short.md"
    short.write_text("| row | sparse s3 | sparse s7 |\n|---|---|---|\n| raw+lr | 0.1 | 0.2 |\n| annotated+lr | 0.1 |\n")
    done = subprocess.run(
        [sys.executable, str(SCRIPT), "--results", str(short)], capture_output=True, text=True, timeout=120, cwd=REPO
    )
    assert done.returncode == 2 and f"{short}:4: expected 3 cells (the row and its 2 runs), got 2" in done.stderr
