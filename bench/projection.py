"""Benchmark of the projection stage (prints its figures; not a timed test).

(a) this project's projection of one scan into cameras 2 and 3, .bin read included;
(b) a straightforward reference following monodepth2's published ``generate_depth_map``
    algorithm: re-reads the calibration and the scan for each camera, projects with
    numpy, resolves duplicate pixels one group at a time in Python (with its sub2ind
    bug fixed and the pixel convention ``round(u)`` so that the maps can be compared);
(c) the whole ``kittiprep project`` on a 100-frame synthetic drive with ``--jobs 2``,
    PNG writing included, and its peak memory for 100 and 1000 frames.

Usage: python bench/projection.py [--data data/bench] [--sample ../shared/kitti_sample]
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from kittiprep.calibration import load_calibration
from kittiprep.geometry.projection import project_scan
from kittiprep.io.calib_files import read_calib_file
from kittiprep.io.images import encode_depth
from kittiprep.io.layout import DrivePaths
from kittiprep.io.velodyne import read_scan
from kittiprep.synth.config import SynthConfig
from kittiprep.synth.drive import generate
from kittiprep.testing import replicate_drive

REPO = Path(__file__).resolve().parents[1]


def reference_depth_map(date_dir: Path, scan_path: Path, cam: int) -> np.ndarray:
    """monodepth2-style projection of one scan into one camera (reads everything itself)."""
    cam2cam = read_calib_file(date_dir / "calib_cam_to_cam.txt")
    velo2cam = read_calib_file(date_dir / "calib_velo_to_cam.txt")
    T = np.eye(4)
    T[:3, :3] = velo2cam["R"].reshape(3, 3)
    T[:3, 3] = velo2cam["T"]
    width, height = cam2cam["S_rect_02"].astype(int)
    R_rect = np.eye(4)
    R_rect[:3, :3] = cam2cam["R_rect_00"].reshape(3, 3)
    P = cam2cam[f"P_rect_0{cam}"].reshape(3, 4)
    P_velo2im = P @ R_rect @ T
    velo = np.fromfile(scan_path, dtype=np.float32).reshape(-1, 4).astype(np.float64)
    velo[:, 3] = 1.0
    im = velo @ P_velo2im.T
    im = im[im[:, 2] > 0.1]
    im[:, :2] /= im[:, 2:3]
    col, row = np.rint(im[:, 0]).astype(int), np.rint(im[:, 1]).astype(int)
    ok = (col >= 0) & (row >= 0) & (col < width) & (row < height)
    col, row, z = col[ok], row[ok], im[ok, 2]
    depth = np.zeros((height, width), np.float32)
    depth[row, col] = z
    # Duplicates, one group at a time: keep the nearest point (monodepth2 keeps the
    # minimum too, but over a wrong linear index that merges neighbouring pixels).
    lin = row * width + col
    values, counts = np.unique(lin, return_counts=True)
    for dup in values[counts > 1]:
        members = np.nonzero(lin == dup)[0]
        depth[row[members[0]], col[members[0]]] = z[members].min()
    return depth


def best_ms(fn, repeats: int = 7, number: int = 20) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        times.append((time.perf_counter() - t0) / number * 1000)
    return float(np.median(times))


def per_frame(date_dir: Path, scan_path: Path, label: str) -> None:
    calib = load_calibration(date_dir)
    ours = project_scan(read_scan(scan_path), calib, (2, 3))
    for cam in (2, 3):
        ref = reference_depth_map(date_dir, scan_path, cam)
        if not (np.array_equal(ref, ours[cam]) and np.array_equal(encode_depth(ref), encode_depth(ours[cam]))):
            raise SystemExit(f"{label}: maps differ for camera {cam}")
    a = best_ms(lambda: project_scan(read_scan(scan_path), calib, (2, 3)))
    b = best_ms(lambda: [reference_depth_map(date_dir, scan_path, c) for c in (2, 3)], number=5)
    print(f"{label}: {len(read_scan(scan_path)):,} points; maps identical to the reference")
    print(f"  (a) ours, both cameras incl. .bin read: {a:.2f} ms/frame")
    print(f"  (b) monodepth2-style reference:        {b:.2f} ms/frame  -> (a) is {b / a:.1f}x faster")


def _tree_rss_mib(root: int) -> float:
    """Resident memory of a process and all its descendants (MiB), from /proc."""
    parents, rss = {}, {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat") as fh:
                fields = fh.read().rsplit(")", 1)[1].split()
        except OSError:
            continue
        parents[int(entry)] = int(fields[1])
        rss[int(entry)] = int(fields[21]) * os.sysconf("SC_PAGE_SIZE")
    tree, frontier = {root}, [root]
    while frontier:
        pid = frontier.pop()
        for child, parent in parents.items():
            if parent == pid and child not in tree:
                tree.add(child)
                frontier.append(child)
    return sum(rss.get(p, 0) for p in tree) / 2**20


def run_stage(drive: DrivePaths, out: Path) -> tuple[float, float]:
    """Run ``kittiprep project --jobs 2`` in a child; returns (seconds, peak MiB of its process tree)."""
    out.mkdir(parents=True, exist_ok=True)
    cmd = [
        sys.executable,
        "-m",
        "kittiprep.cli",
        "project",
        "--drive",
        str(drive.root),
        "--out",
        str(out),
        "--jobs",
        "2",
        "--overwrite",
        "--quiet",
    ]
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL)
    peak = 0.0
    while proc.poll() is None:
        peak = max(peak, _tree_rss_mib(proc.pid))
        time.sleep(0.05)
    if proc.returncode:
        raise SystemExit(f"kittiprep project failed with exit code {proc.returncode}")
    return time.perf_counter() - t0, peak


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--data", type=Path, default=REPO / "data" / "bench")
    parser.add_argument("--sample", type=Path, default=REPO.parent / "shared" / "kitti_sample")
    args = parser.parse_args()

    cfg = SynthConfig(out=args.data / "synth100", frames=100, seed=0, drive="9100")
    drive_dir = cfg.root.raw / cfg.date / cfg.drive_name
    if not DrivePaths(drive_dir).scan(99).exists():
        print("generating the 100-frame synthetic drive (once) ...")
        generate(dataclasses.replace(cfg, overwrite=True), progress=False)
    drive = DrivePaths(drive_dir)
    per_frame(drive.date_dir, drive.scan(50), "synthetic frame 50")
    sample = args.sample / "raw" / "2011_09_26"
    if sample.is_dir():
        per_frame(
            sample, sample / "2011_09_26_drive_0001_sync/velodyne_points/data/0000000005.bin", "real KITTI frame 0001/5"
        )
    else:
        print(f"real sample not found at {args.sample}: skipped")

    seconds100, rss100 = run_stage(drive, args.data / "proj100")
    long = replicate_drive(drive, args.data / "raw1000", 1000)
    seconds1000, rss1000 = run_stage(long, args.data / "proj1000")
    print(
        f"  (c) kittiprep project --jobs 2, 100 frames: {seconds100:.2f} s wall incl. start-up = {100 / seconds100:.0f} frames/s"
    )
    print(f"      1000 frames: {seconds1000:.2f} s = {1000 / seconds1000:.0f} frames/s")
    print(f"      peak memory of the process tree: {rss100:.0f} MiB for 100 frames, {rss1000:.0f} MiB for 1000 frames")


if __name__ == "__main__":
    main()
