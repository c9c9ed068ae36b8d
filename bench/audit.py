"""Benchmark of ``audit-occlusions`` when the projected maps exist (prints its figures).

Target: at least 50 frame-camera comparisons per second per core. Uses the 100-frame
synthetic drive of ``bench/projection.py`` (generated if missing).

Usage: python bench/audit.py [--data data/bench]
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

from kittiprep.agreement import compare_maps
from kittiprep.audit.config import AuditConfig
from kittiprep.audit.run import run_audit
from kittiprep.io.images import read_depth_png
from kittiprep.io.layout import GROUNDTRUTH, VELODYNE_RAW, DrivePaths, depth_maps
from kittiprep.project.config import ProjectConfig
from kittiprep.project.run import run_projection
from kittiprep.synth.config import SynthConfig
from kittiprep.synth.drive import generate

REPO = Path(__file__).resolve().parents[1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--data", type=Path, default=REPO / "data" / "bench")
    args = parser.parse_args()
    cfg = SynthConfig(out=args.data / "synth100", frames=100, seed=0, drive="9100")
    drive = cfg.root.raw / cfg.date / cfg.drive_name
    if not DrivePaths(drive).scan(99).exists():
        generate(dataclasses.replace(cfg, overwrite=True), progress=False)
    projected = args.data / "proj_audit"
    projected.mkdir(parents=True, exist_ok=True)
    run_projection(ProjectConfig(drive=drive, out=projected, jobs=2), progress=False)
    annotated = cfg.root.annotated
    for jobs in (1, 2):
        t0 = time.perf_counter()
        result = run_audit(
            AuditConfig(
                drive=drive,
                annotated=annotated,
                out=args.data / f"audit_j{jobs}",
                projected=projected,
                jobs=jobs,
                figures=0,
                overwrite=True,
            ),
            progress=False,
        )
        seconds = time.perf_counter() - t0
        n = len(result.entries)
        print(
            f"audit --projected --jobs {jobs}: {n} frame-camera comparisons in {seconds:.2f} s = {n / seconds:.0f}/s "
            f"({n / seconds / jobs:.0f}/s per core), start-up and report included"
        )
    # The comparison itself, without process start-up: read both maps and compare.
    folder = depth_maps(projected, cfg.drive_name, VELODYNE_RAW).cam_dir(2)
    ann = depth_maps(annotated, cfg.drive_name, GROUNDTRUTH, "train").cam_dir(2)
    frames = sorted(int(p.stem) for p in ann.glob("*.png"))
    t0 = time.perf_counter()
    for f in frames:
        compare_maps(read_depth_png(folder / f"{f:010d}.png"), read_depth_png(ann / f"{f:010d}.png"))
    per = (time.perf_counter() - t0) / len(frames)
    print(f"one comparison (two PNG reads + classes + metrics), one core: {1000 * per:.1f} ms = {1 / per:.0f}/s")


if __name__ == "__main__":
    main()
