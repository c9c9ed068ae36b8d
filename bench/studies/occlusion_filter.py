"""Precision/recall of annotation-free occlusion filters (prints the table; picks defaults).

Scored against (1) the true visibility of every LiDAR point in a synthetic drive and
(2) the artifacts that the annotated map reveals on the real sample frame. The default
of ``kittiprep.geometry.occlusion`` is the candidate with the best worst case of the
four figures (precision and recall on both): the scan method's default
(``filter_occluded_scan_maps``) is the best candidate overall, the window method's
(``filter_occluded``, map only) the best window. ``R real>20%`` is the recall over
the real artifacts more than 20% farther than the annotation (the clear ones). The
cost of the default scan method is timed on the real frame.

Usage: python bench/occlusion_filter.py [--synth DIR] [--sample ../shared/kitti_sample] [--top N]
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

from kittiprep.geometry import occlusion
from kittiprep.io.layout import GROUNDTRUTH, DrivePaths, depth_maps
from kittiprep.lidar_maps import project_frame
from occlusion_eval.filter_eval import candidates, clear_recall, mesh_name, real_maps, score, synthetic_maps
from kittiprep.synth.config import SynthConfig
from kittiprep.synth.drive import generate

REPO = Path(__file__).resolve().parents[1]


def default_name() -> str:
    """The candidate name of the library's default scan method."""
    window = f"window k={occlusion.SCAN_KERNEL} t={occlusion.SCAN_THRESHOLD} r={occlusion.SCAN_RELATIVE}"
    return f"{window} & {mesh_name(occlusion.DEFAULT_VETO)} | s={occlusion.DEFAULT_SURE.skirt:g}"


def time_default(real, repeats: int = 5) -> tuple[float, float]:
    """Milliseconds per frame of ``project_frame`` and of the default scan filter (same cameras)."""
    m = real[0]
    cams = tuple(x.cam for x in real)
    out = []
    for fn in (lambda: project_frame(m.scan, m.calib, cams, m.motion), lambda: occlusion.filter_occluded_scan_maps(m.scan, m.calib, cams, m.motion)):
        fn()
        t0 = time.perf_counter()
        for _ in range(repeats):
            fn()
        out.append((time.perf_counter() - t0) / repeats * 1e3)
    return out[0], out[1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--synth", type=Path, default=REPO / "data" / "bench" / "synth50")
    parser.add_argument("--sample", type=Path, default=REPO.parent / "shared" / "kitti_sample")
    parser.add_argument("--top", type=int, default=30, help="rows of the table to print (0: all)")
    args = parser.parse_args()
    cfg = SynthConfig(out=args.synth, frames=50, seed=0)
    drive = cfg.out / "raw" / cfg.date / cfg.drive_name
    if not DrivePaths(drive).scan(49).exists():
        print("generating the 50-frame synthetic drive (once) ...")
        generate(dataclasses.replace(cfg, overwrite=True), progress=False)
    synth = synthetic_maps(drive, cfg.out / "truth" / cfg.drive_name, range(5, 45, 4))
    sample_drive = args.sample / "raw/2011_09_26/2011_09_26_drive_0001_sync"
    real = real_maps(sample_drive, depth_maps(args.sample / "data_depth_annotated", sample_drive.name, GROUNDTRUTH, "train").folder, 5) if sample_drive.is_dir() else []
    rows = []
    for name, fn in candidates().items():
        ps, rs, ns = score(fn, synth)
        pr, rr, nr = score(fn, real) if real else (float("nan"),) * 2 + (0,)
        rows.append((name, ps, rs, pr, rr, clear_recall(fn, real) if real else float("nan")))
    nc = sum(int((m.clear & m.scored).sum()) for m in real)
    print(f"labels: synthetic {ns} occluded points in {len(synth)} maps; real {nr} artifacts ({nc} clear) in {len(real)} maps")
    worst = lambda r: min(v for v in r[1:5] if v == v)  # noqa: E731
    rows.sort(key=lambda r: -worst(r))
    print(f"{'filter':<52} {'P synth':>8} {'R synth':>8} {'P real':>8} {'R real':>8} {'R real>20%':>11} {'worst':>7}")
    for row in rows[: args.top or None]:
        name, *values = row
        print(f"{name:<52} " + " ".join(f"{v:>8.3f}" for v in values[:4]) + f" {values[4]:>11.3f} {worst(row):>7.3f}")
    synth_worst = lambda r: min(r[1], r[2])  # noqa: E731
    print("best on the synthetic truth alone (worst of P synth, R synth):")
    for row in sorted(rows, key=lambda r: -synth_worst(r))[:5]:
        name, *values = row
        print(f"{name:<52} " + " ".join(f"{v:>8.3f}" for v in values[:4]) + f" {values[4]:>11.3f} {worst(row):>7.3f}")
    current = default_name()
    mine = next((r for r in rows if r[0] == current), None)
    print(f"best worst-case: {rows[0][0]}; library default (scan method): {current}" + (f", worst {worst(mine):.3f}" if mine else " (not a candidate)"))
    window = f"window k={occlusion.DEFAULT_KERNEL} t={occlusion.DEFAULT_THRESHOLD} r={occlusion.DEFAULT_RELATIVE}"
    print(f"library default (window method, map only): {window}")
    if real:
        t_project, t_filter = time_default(real)
        n = len(real)
        print(f"cost on the real frame ({n} cameras): project_frame {t_project:.0f} ms, filter_occluded_scan_maps {t_filter:.0f} ms "
              f"({t_filter / n:.0f} ms per camera, {(t_filter - t_project) / n:.0f} ms per camera over the projection)")


if __name__ == "__main__":
    main()
