"""Precision/recall of annotation-free occlusion filters (prints the table; picks defaults).

Scored against (1) the true visibility of every LiDAR point in a synthetic drive and
(2) the artifacts that the annotated map reveals on the real sample frame. The default
of ``kittiprep.geometry.occlusion`` is the candidate with the best worst case of the
four figures (precision and recall on both).

Usage: python bench/occlusion_filter.py [--synth DIR] [--sample ../shared/kitti_sample]
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

from kittiprep.audit.filter_eval import candidates, real_maps, score, synthetic_maps
from kittiprep.geometry import occlusion
from kittiprep.synth.config import SynthConfig
from kittiprep.synth.drive import generate

REPO = Path(__file__).resolve().parents[1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--synth", type=Path, default=REPO / "data" / "bench" / "synth50")
    parser.add_argument("--sample", type=Path, default=REPO.parent / "shared" / "kitti_sample")
    args = parser.parse_args()
    cfg = SynthConfig(out=args.synth, frames=50, seed=0)
    drive = cfg.out / "raw" / cfg.date / cfg.drive_name
    if not (drive / "velodyne_points" / "data" / "0000000049.bin").exists():
        print("generating the 50-frame synthetic drive (once) ...")
        generate(dataclasses.replace(cfg, overwrite=True), progress=False)
    synth = synthetic_maps(drive, cfg.out / "truth" / cfg.drive_name, range(5, 45, 4))
    sample_drive = args.sample / "raw/2011_09_26/2011_09_26_drive_0001_sync"
    real = real_maps(sample_drive, args.sample / "data_depth_annotated/train/2011_09_26_drive_0001_sync/proj_depth/groundtruth", 5) if sample_drive.is_dir() else []
    rows = []
    for name, fn in candidates().items():
        ps, rs, ns = score(fn, synth)
        pr, rr, nr = score(fn, real) if real else (float("nan"),) * 2 + (0,)
        rows.append((name, ps, rs, pr, rr))
    print(f"labels: synthetic {ns} occluded points in {len(synth)} maps; real {nr} artifacts in {len(real)} maps")
    print(f"{'filter':<26} {'P synth':>8} {'R synth':>8} {'P real':>8} {'R real':>8}")
    for name, ps, rs, pr, rr in sorted(rows, key=lambda r: -min(v for v in r[1:] if v == v)):
        print(f"{name:<26} {ps:>8.3f} {rs:>8.3f} {pr:>8.3f} {rr:>8.3f}")
    best = max(rows, key=lambda r: min(v for v in r[1:] if v == v))
    current = f"window k={occlusion.DEFAULT_KERNEL} t={occlusion.DEFAULT_THRESHOLD} r={occlusion.DEFAULT_RELATIVE}"
    print(f"best worst-case: {best[0]}; library default: {current}")


if __name__ == "__main__":
    main()
