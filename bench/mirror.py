"""Time ``kittiprep synth-mirror`` and ``python -m pipelines kitti`` on the mirror it writes.

    python bench/mirror.py --out runs/mirror --split ../shared/splits/eigen/test_files.txt \
        --drives-per-date 1 --frames-per-drive 1 --map-window 5

Prints the mirror's drives and image sizes, the seconds to generate it (and per generated
frame), the pipeline's seconds per stage at the tiny budget given (``--steps``, 64 x 128,
ResNet18), the sizes the cache and the evaluation saw, and the machine's load average (the
timings are the machine's only if it stayed near 0). Results: bench/results/mirror.md.
"""

from __future__ import annotations

import argparse
import json
import shutil
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", type=Path, required=True, help="scratch folder (replaced)")
    p.add_argument("--split", type=Path, default=REPO.parent / "shared" / "splits" / "eigen" / "test_files.txt")
    p.add_argument("--drives-per-date", type=int, default=1)
    p.add_argument("--frames-per-drive", type=int, default=1)
    p.add_argument("--map-window", type=int, default=5)
    p.add_argument("--drop-scans", type=int, default=0)
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--steps", type=int, default=2)
    p.add_argument("--height", type=int, default=64)
    p.add_argument("--width", type=int, default=128)
    args = p.parse_args()

    from kittiprep.cache.file import open_cache
    from kittiprep.cli import main as kittiprep_main
    from kittiprep.io.layout import SynthRoot
    from pipelines.kitti import main as kitti_main

    if args.out.exists():
        shutil.rmtree(args.out)
    load_before = Path("/proc/loadavg").read_text().split()[:3]
    root = SynthRoot(args.out / "kitti")
    t0 = time.perf_counter()
    code = kittiprep_main(
        [
            "synth-mirror",
            "--out",
            str(root.root),
            "--split",
            str(args.split),
            "--drives-per-date",
            str(args.drives_per_date),
            "--frames-per-drive",
            str(args.frames_per_drive),
            "--map-window",
            str(args.map_window),
            "--drop-scans",
            str(args.drop_scans),
            "--jobs",
            str(args.jobs),
            "--quiet",
        ]
    )
    synth_s = time.perf_counter() - t0
    assert code == 0, "synth-mirror failed"
    manifest = json.loads(root.manifest.read_text())
    frames = sum(d["count"] for d in manifest["drives"])
    split = root.split_file(args.split)
    work = args.out / "run"
    t0 = time.perf_counter()
    code = kitti_main(
        [
            "--raw",
            str(root.raw),
            "--annotated",
            str(root.annotated),
            "--train-split",
            str(split),
            "--test-split",
            str(split),
            "--truth",
            str(root.truth),
            "--out",
            str(work),
            "--encoder",
            "resnet18",
            "--steps",
            str(args.steps),
            "--batch-size",
            "2",
            "--height",
            str(args.height),
            "--width",
            str(args.width),
            "--workers",
            "0",
            "--jobs",
            str(args.jobs),
        ]
    )
    pipeline_s = time.perf_counter() - t0
    assert code == 0, "pipelines kitti failed"
    stages = {s.stem: json.loads(s.read_text())["seconds"] for s in sorted((work / ".stages").glob("*.json"))}
    with open_cache(work / "cache" / "train.h5") as c:
        cached = sorted({tuple(int(v) for v in c.read(i)["original_size"][::-1]) for i in range(len(c))})
    scored = sorted({tuple(r["size"]) for r in json.loads((work / "metrics.json").read_text())["per_image"]})
    print(
        f"drives {len(manifest['drives'])}, named frames {sum(len(d['frames']) for d in manifest['drives'])}, generated frames {frames}, "
        f"map window {args.map_window}, removed scans {len(manifest['dropped_scans'])}"
    )
    print(f"synth-mirror: {synth_s:.1f} s ({synth_s / frames:.2f} s per frame, {args.jobs} jobs)")
    print(f"pipelines kitti: {pipeline_s:.1f} s; " + ", ".join(f"{k} {v:.1f} s" for k, v in stages.items()))
    print(
        f"load average before / after: {' '.join(load_before)} / {' '.join(Path('/proc/loadavg').read_text().split()[:3])} (2 cores)"
    )
    print(f"cache original sizes: {cached}")
    print(f"evaluated at sizes:   {scored}")


if __name__ == "__main__":
    main()
