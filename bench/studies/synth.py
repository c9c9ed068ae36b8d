"""How KITTI-like the synthetic world is: ``synth``, ``project`` and ``audit-occlusions`` on
the default synthetic drive and on the real KITTI frame, side by side (prints a Markdown table).

Targets (the real frame's figures): deskewed overlap 50-65% (real 60.0% cam 2), artifact fraction 0.7-2%
(real 0.98% cam 2, 0.90% cam 3), annotated density in the lower rows 20-40%, ``synth`` of
50 frames under a minute. The lower rows are the bottom half of the image (rows 188-374),
where the LiDAR's view lies; the upper rows hold almost no annotation in either.

Every stage runs as the user runs it, through the command line, so the time of ``synth``
includes start-up. Time it on an idle machine.

Usage: python bench/studies/synth.py [--out data/bench_synth] [--frames 50] [--seed 0] [--real ../shared/kitti_sample]
       (extra ``synth`` options after ``--``, e.g. ``-- --no-moving-vehicles``)
"""

from __future__ import annotations

import argparse
import json
import resource
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from kittiprep.io.images import read_depth_png
from kittiprep.synth.config import SynthConfig
from kittiprep.synth.kitti_calib import DEFAULT_DATE

REPO = Path(__file__).resolve().parents[2]
DATE = DEFAULT_DATE  # the synthetic drive's day, and the real sample's
LOWER_ROWS = slice(188, None)


def cli(*args: str) -> str:
    done = subprocess.run([sys.executable, "-m", "kittiprep.cli", *args], capture_output=True, text=True)
    if done.returncode:
        raise SystemExit(f"kittiprep {' '.join(args)} failed:\n{done.stdout}{done.stderr}")
    return done.stdout


def _children_cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def audit(raw_root: Path, annotated: Path, drive_name: str, work: Path) -> dict:
    """Project (deskewed, the default) and audit one drive; figures per camera."""
    drive = raw_root / DATE / drive_name
    proj, report = work / "proj", work / "audit"
    for folder in (proj, report):
        shutil.rmtree(folder, ignore_errors=True)
    proj.mkdir(parents=True)
    cli("project", "--drive", str(drive), "--out", str(proj), "--quiet")
    cli(
        "audit-occlusions",
        "--drive",
        str(drive),
        "--annotated",
        str(annotated),
        "--out",
        str(report),
        "--projected",
        str(proj),
        "--figures",
        "0",
        "--quiet",
    )
    from kittiprep.io.layout import audit_report

    doc = json.loads(audit_report(report, drive_name).read_text())
    out = {}
    for group in doc["summary"]:
        cam = group["cam"]
        maps = sorted((annotated / "train" / drive_name / "proj_depth" / "groundtruth" / f"image_0{cam}").glob("*.png"))
        depth = np.stack([read_depth_png(p) for p in maps])
        out[cam] = {
            "frames": group["frames"],
            "deskew": group["deskew"],
            "overlap": group["overlap_fraction"],
            "artifacts": group["artifact_fraction"],
            "density": float(np.mean(depth > 0)),
            "lower": float(np.mean(depth[:, LOWER_ROWS] > 0)),
        }
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=REPO / "data" / "bench_synth")
    parser.add_argument("--frames", type=int, default=50)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--real", type=Path, default=REPO.parent / "shared" / "kitti_sample")
    parser.add_argument("synth_options", nargs="*", help="passed on to kittiprep synth (after --)")
    args = parser.parse_args()
    synth = args.out / "synth"
    t0, cpu0 = time.perf_counter(), _children_cpu()
    cli(
        "synth",
        "--out",
        str(synth),
        "--frames",
        str(args.frames),
        "--seed",
        str(args.seed),
        "--overwrite",
        "--quiet",
        *args.synth_options,
    )
    seconds, cpu = time.perf_counter() - t0, _children_cpu() - cpu0
    world = SynthConfig(out=synth)  # the drive `kittiprep synth` writes by default
    drive_name, root = world.drive_name, world.root
    meta = json.loads(root.truth_drive(drive_name).meta.read_text())["summary"]
    rows = {"synthetic": audit(root.raw, root.annotated, drive_name, args.out / "synthetic")}
    if (args.real / "raw" / DATE).is_dir():
        real_drive = next(p.name for p in (args.real / "raw" / DATE).iterdir() if p.is_dir())
        rows["real"] = audit(args.real / "raw", args.real / "data_depth_annotated", real_drive, args.out / "real")
    else:
        print(f"(real KITTI sample not found at {args.real}: synthetic figures only)")
    print(
        f"kittiprep synth {' '.join(args.synth_options)} --frames {args.frames} --seed {args.seed}: {seconds:.1f} s wall-clock ({cpu:.0f} s of CPU), "
        f"{meta['points_per_scan']:.0f} points/scan, {meta.get('moving_vehicles', 0)} moving vehicles, "
        f"{100 * meta.get('moving_fraction', 0.0):.2f}% of the points on them"
    )
    print()
    print("| drive | cam | annotated frames | deskewed overlap | artifacts | annotated density | lower rows |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for name, cams in rows.items():
        for cam, r in sorted(cams.items()):
            print(
                f"| {name} | {cam} | {r['frames']} | {100 * r['overlap']:.1f}% | {100 * r['artifacts']:.2f}% | "
                f"{100 * r['density']:.1f}% | {100 * r['lower']:.1f}% |"
            )
    print("| target | | | 50-65% | 0.7-2% | | 20-40% |")


if __name__ == "__main__":
    main()
