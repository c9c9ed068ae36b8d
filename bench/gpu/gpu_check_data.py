"""Make the small data set that ``bench/gpu/gpu_check.sh`` carries to the GPU machine (run it on the CPU machine).

The GPU machines have no open3d, so the synthetic world and the cache are made here:

* ``OUT/train.h5``: a ``kittiprep cache`` of ``--train-frames`` annotated frames of one
  synthetic drive at 256 x 512 (the paper's size), about 1.6 MiB a frame;
* ``OUT/eval/``: ``--eval-frames`` later frames of the same drive, held out of the cache,
  as ``semidepth evaluate --split`` reads them: ``raw/<date>/<drive>/image_02/data/*.png``,
  ``annotated/train/<drive>/proj_depth/groundtruth/image_02/*.png`` and ``split.txt``.

The whole folder must stay well under the 64 MiB that travels with the working tree
(checked here). The drive comes from ``--synth`` (a ``kittiprep synth`` root, e.g. the one
``bench/cache.py`` makes in ``data/bench/synth100``), or is generated there if absent.

Usage: python bench/gpu/gpu_check_data.py [--synth data/bench/synth100] [--out data/gpu_check]
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
from pathlib import Path

from kitbase.resize import PAPER_SIZE
from kittiprep.io.layout import GROUNDTRUTH, DrivePaths, SynthRoot, depth_maps, depth_subset, drive_name
from kittiprep.io.splits import FrameRef, split_line
from kittiprep.synth.annotate import WINDOW
from kittiprep.synth.kitti_calib import DEFAULT_DATE

REPO = Path(__file__).resolve().parents[2]
LIMIT_MIB = 56  # leaves room for the repository itself under the 64 MiB that travels


def folder_mib(path: Path) -> float:
    return sum(p.stat().st_size for p in path.rglob("*") if p.is_file()) / 2**20


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--synth", type=Path, default=REPO / "data" / "bench" / "synth100")
    p.add_argument("--drive", default="9100", help="the synthetic drive's number (generated if absent)")
    p.add_argument("--out", type=Path, default=REPO / "data" / "gpu_check")
    p.add_argument("--train-frames", type=int, default=24)
    p.add_argument("--eval-frames", type=int, default=8)
    args = p.parse_args(argv)
    root = SynthRoot(args.synth)
    date = DEFAULT_DATE
    drive = drive_name(date, args.drive)
    raw, annotated = root.raw, root.annotated
    first = WINDOW  # synthetic drives have annotated maps from frame WINDOW on (the accumulation window)
    frames = args.train_frames + args.eval_frames + 5
    if not (raw / date / drive).is_dir():
        subprocess.run(
            [
                sys.executable,
                "-m",
                "kittiprep.cli",
                "synth",
                "--out",
                str(args.synth),
                "--frames",
                str(first + frames + 5),
                "--drive",
                args.drive,
                "--quiet",
            ],
            check=True,
        )
    if args.out.exists():
        shutil.rmtree(args.out)
    args.out.mkdir(parents=True)
    train = range(first, first + args.train_frames)
    held = range(first + args.train_frames + 5, first + args.train_frames + 5 + args.eval_frames)  # 5-frame gap
    split = args.out / "train_split.txt"
    split.write_text("".join(split_line(FrameRef(date, drive, i)) + "\n" for i in train))
    subprocess.run(
        [
            sys.executable,
            "-m",
            "kittiprep.cli",
            "cache",
            "--raw",
            str(raw),
            "--annotated",
            str(annotated),
            "--split",
            str(split),
            "--out",
            str(args.out / "train.h5"),
            "--height",
            str(PAPER_SIZE[0]),
            "--width",
            str(PAPER_SIZE[1]),
            "--quiet",
        ],
        check=True,
    )
    ev = args.out / "eval"
    subset = depth_subset(drive)
    source_images, source_maps = DrivePaths(raw / date / drive), depth_maps(annotated, drive, GROUNDTRUTH, subset)
    images, maps = DrivePaths(ev / "raw" / date / drive), depth_maps(ev / "annotated", drive, GROUNDTRUTH, subset)
    for i in held:
        for src, dst in ((source_images.image(2, i), images.image(2, i)), (source_maps.path(2, i), maps.path(2, i))):
            dst.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(src, dst)
    (ev / "split.txt").write_text("".join(split_line(FrameRef(date, drive, i)) + "\n" for i in held))
    size = folder_mib(args.out)
    print(
        f"{args.out}: {args.train_frames} training frames (train.h5), {args.eval_frames} held-out frames (eval/), "
        f"{size:.1f} MiB"
    )
    if size > LIMIT_MIB:
        print(f"error: {size:.1f} MiB is over the {LIMIT_MIB} MiB that may travel; use fewer frames", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
