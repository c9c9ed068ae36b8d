"""Benchmark of ``kittiprep inspect`` on a full-size fake KITTI root (prints its figures).

Builds a tree of KITTI's size: 5 dates, 30 drives each, 47,000 frames per camera, of
header-only images (a PNG signature + IHDR + IEND, or a JPEG SOI + SOF0 + EOI: 45-30 bytes
that the header readers accept, two of five dates as .jpg as monodepth2 users have them),
empty scans and OXTS packets, and annotated maps (empty files: inspect only lists them) for
all but the first and last 5 frames of each drive, under train/ (27 drives of 30) and val/.
Gaps are planted: 4 scans missing in the middle of one drive per date, one drive without
oxts/. Then times ``kittiprep inspect ROOT --annotated A --split S`` (a split of every 10th
frame), default headers and ``--all-headers``, as the command line a user runs (start-up
included), page cache warm (the tree was just written).

Usage: python bench/inspect_root.py (not inspect.py: that name would shadow the standard library module) [--work DIR] [--frames 47000] [--keep]
"""

from __future__ import annotations

import argparse
import shutil
import struct
import subprocess
import sys
import tempfile
import time
import zlib
from pathlib import Path

from kittiprep.io.layout import COLOR_CAMS, GROUNDTRUTH, DrivePaths, depth_maps, drive_name
from kittiprep.io.splits import FrameRef, split_line
from kittiprep.synth.kitti_calib import write_kitti_calibration

DATES = ("2011_09_26", "2011_09_28", "2011_09_29", "2011_09_30", "2011_10_03")
JPG_DATES = ("2011_09_28", "2011_10_03")
DRIVES_PER_DATE = 30
WIDTH, HEIGHT = 1242, 375  # every date's headers at 2011_09_26's size: its calibration is the one written


def png_header_only(width: int, height: int) -> bytes:
    ihdr = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    chunk = struct.pack(">I", len(ihdr)) + b"IHDR" + ihdr + struct.pack(">I", zlib.crc32(b"IHDR" + ihdr))
    return b"\x89PNG\r\n\x1a\n" + chunk + b"\x00\x00\x00\x00IEND\xaeB`\x82"


def jpeg_header_only(width: int, height: int) -> bytes:
    sof = struct.pack(">BHHB", 8, height, width, 3) + b"\x01\x22\x00\x02\x11\x01\x03\x11\x01"
    return b"\xff\xd8" + b"\xff\xc0" + struct.pack(">H", len(sof) + 2) + sof + b"\xff\xd9"


def build_tree(work: Path, n_frames: int) -> tuple[Path, Path, Path]:
    raw, annotated = work / "raw", work / "annotated"
    per_drive = n_frames // (len(DATES) * DRIVES_PER_DATE)
    images = {"png": png_header_only(WIDTH, HEIGHT), "jpg": jpeg_header_only(WIDTH, HEIGHT)}
    split_lines = []
    for date in DATES:
        write_kitti_calibration(raw / date)
        ext = "jpg" if date in JPG_DATES else "png"
        for d in range(DRIVES_PER_DATE):
            name = drive_name(date, f"{d + 1:04d}")
            paths = DrivePaths(raw / date / name, ext)
            folders = (
                [paths.image_dir(c) for c in COLOR_CAMS] + [paths.scan_dir] + ([] if d == 1 else [paths.oxts_dir])
            )  # d 1: no OXTS
            for folder in folders:
                folder.mkdir(parents=True)
            maps = depth_maps(annotated, name, GROUNDTRUTH, "val" if d >= DRIVES_PER_DATE - 3 else "train")
            for c in COLOR_CAMS:
                maps.cam_dir(c).mkdir(parents=True)
            for k in range(per_drive):
                for c in COLOR_CAMS:
                    paths.image(c, k).write_bytes(images[ext])
                if not (d == 0 and 100 <= k < 104):  # scans missing in the middle, as in 2011_09_26_drive_0009_sync
                    paths.scan(k).touch()
                if d != 1:
                    paths.oxts(k).touch()
                if 5 <= k < per_drive - 5:
                    for c in COLOR_CAMS:
                        maps.path(c, k).touch()
                if k % 10 == 0:
                    split_lines.append(split_line(FrameRef(date, name, k)) + "\n")
    split = work / "split.txt"
    split.write_text("".join(split_lines))
    return raw, annotated, split


def timed(args: list[str]) -> tuple[float, str]:
    t0 = time.perf_counter()
    out = subprocess.run(
        [sys.executable, "-m", "kittiprep.cli", "inspect", *args], check=True, capture_output=True, text=True
    ).stdout
    return time.perf_counter() - t0, out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--work", default=None, help="where to build the tree (default: a temporary folder)")
    parser.add_argument("--frames", type=int, default=47_000, help="frames per camera in the whole root")
    parser.add_argument("--keep", action="store_true", help="keep the tree")
    args = parser.parse_args()
    work = Path(args.work) if args.work else Path(tempfile.mkdtemp(prefix="inspect_bench_"))
    try:
        t0 = time.perf_counter()
        raw, annotated, split = build_tree(work, args.frames)
        n_files = sum(1 for _ in work.rglob("*") if _.is_file())
        print(f"tree: {n_files:,} files under {work} in {time.perf_counter() - t0:.1f} s")
        base = [str(raw), "--annotated", str(annotated), "--split", str(split)]
        seconds, text = timed(base)
        print(text)
        print(f"inspect (headers of first and last image per camera and drive): {seconds:.2f} s")
        seconds, _ = timed([*base, "--all-headers"])
        print(f"inspect --all-headers (every image's header): {seconds:.2f} s")
        seconds, _ = timed([*base, "--json"])
        print(f"inspect --json: {seconds:.2f} s")
        seconds, _ = timed(["--help"])
        print(f"start-up alone (kittiprep inspect --help): {seconds:.2f} s")
    finally:
        if not args.keep:
            shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
