"""What a small real-data run learns: the network against the image-blind baseline (prints a table).

    python bench/real_learning.py [--train-raw RAW --train-drives DRIVE ...] [--test-raw RAW
        --test-annotated ANNOT --test-split SPLIT] [--seeds 0 1 2] [--steps N] --out DIR

Defaults: the real KITTI frames of ``../shared/kitti_real`` (train on drive 0009's 25 frames,
score on drive 0001's annotated frames 5, 25 and 45, camera 2). The chain is the user's:
``kittiprep project`` (motion-compensated where OXTS exists) -> ``kittiprep cache --source raw``
-> ``semidepth train`` with the small-budget real-data preset -> ``semidepth evaluate`` at the
frames' own size against the annotated maps (Garg crop, 1e-3 to 80 m). The image-blind
baseline (:mod:`semidepth.evaluation.image_blind`: the training frames' LiDAR depth, median per
pixel) is scored by the same ``semidepth evaluate``, as another method's predictions.

Writes ``DIR/results.json`` (``{"network": [Abs Rel per seed], "image_blind": Abs Rel,
"config": {...}, "cpu_minutes": [...], "wall_minutes": [...], ...}``) and ``DIR/table.md``, and
prints the table: each seed, mean +- std, the baseline, the ratio, and a one-sided one-sample
t-test of "the network's Abs Rel is more than 30% below the baseline's".
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared" / "kitti_real"
DEFAULT_TEST = ("2011_09_26/2011_09_26_drive_0001_sync", (5, 25, 45))
TARGET_RATIO = 0.7  # the network's Abs Rel at least 30% below the baseline's
PRESET = "real-small"


def _bin(name: str) -> str:
    return str(Path(sys.executable).with_name(name))


def _start(cmd: list[str], log: Path, mode: str = "w") -> subprocess.Popen:
    """Start one stage, its output into ``log`` (``mode`` ``a``: after what is there)."""
    with open(log, mode) as f:
        f.write("$ " + " ".join(cmd) + "\n")
        f.flush()
        return subprocess.Popen(cmd, stdout=f, stderr=subprocess.STDOUT)  # the child holds its own copy of f


def _wait(proc: subprocess.Popen, log: Path) -> float:
    """Wait for a started stage; its CPU seconds (user + system, its own and its children's).
    A failure stops the benchmark with the stage's last lines."""
    _, status, usage = os.wait4(proc.pid, 0)
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode != 0:
        tail = log.read_text().splitlines()[-5:]
        raise SystemExit(f"real_learning: `{' '.join(proc.args[:2])}` failed (rc {proc.returncode}); last lines of {log}:\n"
                         + "\n".join(tail))
    return usage.ru_utime + usage.ru_stime


def _run(cmd: list[str], log: Path) -> None:
    """Run one stage to its end, its output appended to ``log``."""
    _wait(_start(cmd, log, "a"), log)


def _default_split(out: Path) -> Path:
    drive, frames = DEFAULT_TEST
    path = out / "test_split.txt"
    path.write_text("".join(f"{drive} {f} l\n" for f in frames))
    return path


def image_blind(projected: Path, drives: list[str], split: Path, out: Path, log: Path, args: argparse.Namespace) -> dict:
    """The baseline from the training frames' projected maps, scored by ``semidepth evaluate --predictions``."""
    from kittiprep.io.layout import VELODYNE_RAW, depth_maps
    from semidepth.evaluation.image_blind import baseline_from_files

    paths = sorted(p for d in drives for p in depth_maps(projected, d, VELODYNE_RAW).cam_dir(2).glob("*.png"))
    baseline, used = baseline_from_files(paths)
    np.save(out / "image_blind.npy", baseline[None])  # one map: the prediction of every line
    metrics = out / "image_blind.json"
    _run([_bin("semidepth"), "evaluate", "--predictions", str(out / "image_blind.npy"), "--prediction-kind", "depth",
          "--scaling", "none", "--raw", str(args.test_raw), "--annotated", str(args.test_annotated), "--split", str(split),
          "--out", str(metrics), "--quiet"], log)
    return {"frames": used, "metrics": json.loads(metrics.read_text())}


def train(seeds: list[int], cache: Path, out: Path, args: argparse.Namespace) -> dict[int, dict]:
    """Train one run per seed, ``args.parallel`` at a time, each with ``args.threads`` threads;
    each run's CPU minutes (its own process tree's) and wall minutes."""
    timing: dict[int, dict] = {}
    todo = list(seeds)
    while todo:
        batch, todo = todo[: args.parallel], todo[args.parallel :]
        started = []
        for seed in batch:
            run = out / f"seed_{seed}"
            cmd = [_bin("semidepth"), "train", "--cache", str(cache), "--out", str(run), "--preset", PRESET, "--seed", str(seed),
                   "--threads", str(args.threads), "--workers", "0", "--device", "cpu", "--quiet"]
            cmd += ["--max-steps", str(args.steps)] if args.steps else []
            started.append((seed, time.perf_counter(), _start(cmd, out / f"train_{seed}.log")))
        for seed, t0, proc in started:
            cpu = _wait(proc, out / f"train_{seed}.log")
            timing[seed] = {"cpu_minutes": cpu / 60, "wall_minutes": (time.perf_counter() - t0) / 60}
    return timing


def score(seed: int, split: Path, out: Path, log: Path, args: argparse.Namespace) -> dict:
    run = out / f"seed_{seed}"
    metrics = run / "test_metrics.json"
    _run([_bin("semidepth"), "evaluate", "--checkpoint", str(run / "depth_net.pt"), "--raw", str(args.test_raw),
          "--annotated", str(args.test_annotated), "--split", str(split), "--device", "cpu", "--out", str(metrics), "--quiet"], log)
    return {"seed": seed, "config": json.loads((run / "config.json").read_text()), "metrics": json.loads(metrics.read_text())}


def _abs_rel(metrics: dict) -> float:
    return float(metrics["mean"]["sparse"]["abs_rel"])


def table(results: dict) -> str:
    from scipy import stats

    net, base = results["network"], results["image_blind"]
    lines = ["| run | Abs Rel | vs image-blind | CPU min | wall min |", "| --- | ---: | ---: | ---: | ---: |"]
    for s, a, c, w in zip(results["seeds"], net, results["cpu_minutes"], results["wall_minutes"]):
        lines.append(f"| seed {s} | {a:.4f} | {a / base - 1:+.1%} | {c:.1f} | {w:.1f} |")
    mean = statistics.fmean(net)
    std = statistics.stdev(net) if len(net) > 1 else float("nan")
    lines.append(f"| mean +- std ({len(net)} seeds) | {mean:.4f} +- {std:.4f} | {mean / base - 1:+.1%} | | |")
    lines.append(f"| image-blind baseline | {base:.4f} | | | |")
    if len(net) > 1:
        test = stats.ttest_1samp(net, TARGET_RATIO * base, alternative="less")
        verdict = "met" if test.pvalue < 0.05 else ("missed" if mean >= TARGET_RATIO * base else "undecided")
        lines.append(f"\nTarget: mean Abs Rel <= {TARGET_RATIO} x baseline = {TARGET_RATIO * base:.4f}; "
                     f"one-sided one-sample t-test t = {test.statistic:.2f}, p = {test.pvalue:.3g}: {verdict}.")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--train-raw", type=Path, default=SHARED / "raw")
    p.add_argument("--train-drives", nargs="+", default=["2011_09_26_drive_0009_sync"])
    p.add_argument("--test-raw", type=Path, default=SHARED / "raw")
    p.add_argument("--test-annotated", type=Path, default=SHARED / "data_depth_annotated")
    p.add_argument("--test-split", type=Path, default=None, help="default: drive 0001 frames 5, 25, 45 (l)")
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    p.add_argument("--steps", type=int, default=None, help=f"training steps (default: the {PRESET} preset's)")
    p.add_argument("--threads", type=int, default=1, help="threads per training run (default 1: its CPU minutes are its compute)")
    p.add_argument("--parallel", type=int, default=min(2, os.cpu_count() or 1), help="training runs at a time (default: 2 on 2 cores)")
    p.add_argument("--out", type=Path, required=True)
    args = p.parse_args(argv)
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    log = out / "log.txt"
    split = args.test_split or _default_split(out)
    projected, cache = out / "projected", out / "train.h5"
    for d in args.train_drives:
        date = d[:10]
        _run([_bin("kittiprep"), "project", "--drive", str(args.train_raw / date / d), "--out", str(projected)], log)
    if not cache.exists():
        _run([_bin("kittiprep"), "cache", "--raw", str(args.train_raw), "--drives", *args.train_drives, "--source", "raw",
              "--projected", str(projected), "--height", "128", "--width", "256", "--out", str(cache)], log)
    blind = image_blind(projected, args.train_drives, split, out, log, args)
    timing = train(args.seeds, cache, out, args)
    runs = [score(s, split, out, log, args) | timing[s] for s in args.seeds]
    results = {
        "network": [_abs_rel(r["metrics"]) for r in runs],
        "image_blind": _abs_rel(blind["metrics"]),
        "seeds": args.seeds,
        "cpu_minutes": [r["cpu_minutes"] for r in runs],
        "wall_minutes": [r["wall_minutes"] for r in runs],
        "config": runs[0]["config"] if runs else {},
        "train_drives": args.train_drives,
        "test_split": str(split),
        "image_blind_frames": blind["frames"],
        "metrics": {"image_blind": blind["metrics"]["mean"]["sparse"], **{f"seed_{r['seed']}": r["metrics"]["mean"]["sparse"] for r in runs}},
    }
    (out / "results.json").write_text(json.dumps(results, indent=2) + "\n")
    text = table(results)
    (out / "table.md").write_text(text + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
