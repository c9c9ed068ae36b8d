"""What a small real-data run learns: the network against the image-blind baseline (prints a table).

    python bench/real_learning.py [--train-drives DRIVE ...] [--seeds 0 1 2] [--steps N] --out DIR
    python bench/real_learning.py --compare ONE_DIR TWO_DIR     # Welch's t between two such runs

Defaults: the real KITTI frames of ``../shared/kitti_real``: train on drives 2011_09_26_0009
(25 frames, motion-compensated from OXTS) and 2011_09_30_0016 (26 frames of another date, no
OXTS, so not compensated), score on drive 0001's annotated frames 5, 25 and 45 (camera 2) at
their own size. The chain is the user's: ``kittiprep project`` -> ``kittiprep cache --source
raw`` at 128 x 256 (each frame resized from its own size, its intrinsics and ``bf`` scaled with
it) -> ``semidepth train --preset real-small`` -> ``semidepth evaluate`` against the annotated
maps (Garg crop, 1e-3 to 80 m, no scaling).

Validation during training scores drive 0001's frames 0-4 (raw LiDAR targets, never the test
frames) every ``--val-every`` steps: the held-out error over steps beside the training loss.

The image-blind baseline (:mod:`semidepth.evaluation.image_blind`, the median per pixel of the
training frames' LiDAR depth) is scored by the same ``semidepth evaluate``, under two rules for
training frames of another size than the test frame's:

* ``all``: every training frame, brought to the test frame's size by the cache's z-buffer rule
  (the frames as the network sees them, so the best an image-blind network could learn);
* ``same size``: only the training frames of the test frame's size (exact pixel geometry).

Writes ``DIR/results.json`` and ``DIR/table.md`` and prints the table: each seed (and each test
frame), mean +- std, the baselines, and a one-sided one-sample t-test of "the network's Abs Rel
is more than 30% below the ``all`` baseline's". ``--compare`` reads two such folders and tests
"the second's Abs Rel is below the first's" (Welch's t) and "its seeds spread less" (Levene).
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
TRAIN_DRIVES = ["2011_09_26_drive_0009_sync", "2011_09_30_drive_0016_sync"]
TEST_DRIVE, TEST_FRAMES, VAL_FRAMES = "2011_09_26/2011_09_26_drive_0001_sync", (5, 25, 45), (0, 1, 2, 3, 4)
TARGET_RATIO = 0.7  # the network's Abs Rel at least 30% below the baseline's
PRESET = "real-small"
SIZE = ("128", "256")  # the preset's training size: the cache is built at it
BASELINE_RULES = ("all", "same_size")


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
        raise SystemExit(
            f"real_learning: `{' '.join(proc.args[:2])}` failed (rc {proc.returncode}); last lines of {log}:\n"
            + "\n".join(tail)
        )
    return usage.ru_utime + usage.ru_stime


def _run(cmd: list[str], log: Path) -> None:
    """Run one stage to its end, its output appended to ``log``."""
    _wait(_start(cmd, log, "a"), log)


def _split(path: Path, frames: tuple[int, ...]) -> Path:
    path.write_text("".join(f"{TEST_DRIVE} {f} l\n" for f in frames))
    return path


def _image_size(raw: Path, drive: str) -> tuple[int, int]:
    """(H, W) of a drive's camera-2 images."""
    import cv2

    first = sorted((raw / drive[:10] / drive / "image_02" / "data").glob("*.png"))[0]
    return cv2.imread(str(first), cv2.IMREAD_UNCHANGED).shape[:2]


def image_blind(
    projected: Path, drives: list[str], split: Path, out: Path, log: Path, args: argparse.Namespace
) -> dict:
    """Both baselines (:data:`BASELINE_RULES`), each scored by ``semidepth evaluate --predictions``."""
    from kittiprep.io.layout import VELODYNE_RAW, depth_maps
    from semidepth.evaluation.image_blind import baseline_from_files

    test_size = _image_size(args.test_raw, TEST_DRIVE.split("/")[1])
    rules = {"all": drives, "same_size": [d for d in drives if _image_size(args.train_raw, d) == test_size]}
    scored = {}
    for rule, chosen in rules.items():
        paths = sorted(p for d in chosen for p in depth_maps(projected, d, VELODYNE_RAW).cam_dir(2).glob("*.png"))
        if not paths:
            scored[rule] = None  # no training frame has the test frame's size
            continue
        baseline, used = baseline_from_files(paths, size=test_size)
        np.save(out / f"image_blind_{rule}.npy", baseline[None])  # one map: the prediction of every line
        metrics = out / f"image_blind_{rule}.json"
        _run(
            [
                _bin("semidepth"),
                "evaluate",
                "--predictions",
                str(out / f"image_blind_{rule}.npy"),
                "--prediction-kind",
                "depth",
                "--scaling",
                "none",
                "--raw",
                str(args.test_raw),
                "--annotated",
                str(args.test_annotated),
                "--split",
                str(split),
                "--out",
                str(metrics),
                "--quiet",
            ],
            log,
        )
        scored[rule] = {"drives": chosen, "frames": used, "metrics": json.loads(metrics.read_text())}
    return scored


def train(seeds: list[int], cache: Path, val: Path, out: Path, args: argparse.Namespace) -> dict[int, dict]:
    """Train one run per seed, ``args.parallel`` at a time, each with ``args.threads`` threads;
    each run's CPU minutes (its own process tree's) and wall minutes. A seed whose run finished
    before (its ``timing.json`` written) is kept, so a longer list of seeds adds to a folder."""
    timing: dict[int, dict] = {}
    for seed in seeds:
        if (done := out / f"seed_{seed}" / "timing.json").is_file():
            timing[seed] = json.loads(done.read_text())
    todo = [s for s in seeds if s not in timing]
    while todo:
        batch, todo = todo[: args.parallel], todo[args.parallel :]
        started = []
        for seed in batch:
            run = out / f"seed_{seed}"
            cmd = [
                _bin("semidepth"),
                "train",
                "--cache",
                str(cache),
                "--out",
                str(run),
                "--preset",
                PRESET,
                "--seed",
                str(seed),
                "--val-cache",
                str(val),
                "--val-every",
                str(args.val_every),
                "--threads",
                str(args.threads),
                "--workers",
                "0",
                "--device",
                "cpu",
                "--quiet",
            ]
            cmd += ["--max-steps", str(args.steps)] if args.steps else []
            started.append((seed, time.perf_counter(), _start(cmd, out / f"train_{seed}.log")))
        for seed, t0, proc in started:
            cpu = _wait(proc, out / f"train_{seed}.log")
            timing[seed] = {"cpu_minutes": cpu / 60, "wall_minutes": (time.perf_counter() - t0) / 60}
            (out / f"seed_{seed}" / "timing.json").write_text(json.dumps(timing[seed]) + "\n")
    return timing


def curves(run: Path, window: int = 50) -> dict:
    """From a run's metrics.jsonl: the held-out error at each validation, and the training loss
    and its terms averaged over the ``window`` steps before it."""
    from semidepth.train.loop import TERMS

    records = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines() if line.strip()]
    steps = [r for r in records if "total" in r]
    rows = []
    for v in (r for r in records if "val_abs_rel" in r):
        before = [r for r in steps if v["step"] - window < r["step"] <= v["step"]]
        mean = {k: statistics.fmean(r[k] for r in before) for k in ("total", *TERMS) if before and k in before[0]}
        rows.append({"step": v["step"], "val_abs_rel": v["val_abs_rel"], **{f"train_{k}": x for k, x in mean.items()}})
    return {"rows": rows}


def score(seed: int, split: Path, out: Path, log: Path, args: argparse.Namespace) -> dict:
    run = out / f"seed_{seed}"
    metrics = run / "test_metrics.json"
    _run(
        [
            _bin("semidepth"),
            "evaluate",
            "--checkpoint",
            str(run / "depth_net.pt"),
            "--raw",
            str(args.test_raw),
            "--annotated",
            str(args.test_annotated),
            "--split",
            str(split),
            "--device",
            "cpu",
            "--out",
            str(metrics),
            "--quiet",
        ],
        log,
    )
    return {
        "seed": seed,
        "config": json.loads((run / "config.json").read_text()),
        "metrics": json.loads(metrics.read_text()),
        "curve": curves(run),
    }


def _abs_rel(metrics: dict) -> float:
    return float(metrics["mean"]["sparse"]["abs_rel"])


def _per_frame(metrics: dict) -> list[float]:
    """Abs Rel of each test frame, in :data:`TEST_FRAMES`' order."""
    by_frame = {int(r["name"].split()[1]): float(r["sparse"]["abs_rel"]) for r in metrics["per_image"]}
    return [by_frame[f] for f in TEST_FRAMES]


def cache_geometry(cache: Path, raw: Path, drives: list[str]) -> list[dict]:
    """Per drive: its image size, fx and bf at cache size, and what they should be (the
    calibration's, scaled by the cache's width over the image's)."""
    import h5py

    from kittiprep.calibration import load_calibration

    rows = []
    with h5py.File(cache, "r") as h5:
        names = np.array([n.decode() for n in h5["frame_id/drive"][:]])
        bf, fx, original = h5["bf"][:], h5["K_left"][:, 0, 0], h5["original_size"][:]
        width = h5["left"].shape[-1]
    for d in drives:
        calib = load_calibration(raw / d[:10])
        pick = names == d
        scale = width / calib.image_size[0]
        rows.append(
            {
                "drive": d,
                "image_size": [int(x) for x in original[pick][0][::-1]],
                "samples": int(pick.sum()),
                "fx": float(fx[pick].mean()),
                "fx_expected": float(calib.K(2)[0, 0] * scale),
                "bf": float(bf[pick].mean()),
                "bf_expected": float(calib.baseline * calib.K(2)[0, 0] * scale),
            }
        )
    return rows


def table(results: dict) -> str:
    from scipy import stats

    net, base = results["network"], results["image_blind"]["all"]
    lines = [
        f"Training drives: {', '.join(results['train_drives'])}.",
        "",
        "| run | Abs Rel | frames 5 / 25 / 45 | vs image-blind | CPU min | wall min |",
        "| --- | ---: | --- | ---: | ---: | ---: |",
    ]
    for s, a, f, c, w in zip(
        results["seeds"], net, results["per_frame"], results["cpu_minutes"], results["wall_minutes"]
    ):
        lines.append(
            f"| seed {s} | {a:.4f} | {' / '.join(f'{x:.3f}' for x in f)} | {a / base - 1:+.1%} | {c:.1f} | {w:.1f} |"
        )
    mean = statistics.fmean(net)
    std = statistics.stdev(net) if len(net) > 1 else float("nan")
    lines.append(f"| mean +- std ({len(net)} seeds) | {mean:.4f} +- {std:.4f} | | {mean / base - 1:+.1%} | | |")
    for rule in BASELINE_RULES:
        if results["image_blind"].get(rule) is not None:
            b = results["image_blind"][rule]
            frames = " / ".join(f"{x:.3f}" for x in results["image_blind_per_frame"][rule])
            lines.append(
                f"| image-blind, {rule.replace('_', ' ')} ({results['image_blind_frames'][rule]} frames) "
                f"| {b:.4f} | {frames} | {b / base - 1:+.1%} | | |"
            )
    if len(net) > 1:
        test = stats.ttest_1samp(net, TARGET_RATIO * base, alternative="less")
        verdict = "met" if test.pvalue < 0.05 else ("missed" if mean >= TARGET_RATIO * base else "undecided")
        lines.append(
            f"\nTarget: mean Abs Rel <= {TARGET_RATIO} x baseline (all) = {TARGET_RATIO * base:.4f}; "
            f"one-sided one-sample t-test t = {test.statistic:.2f}, p = {test.pvalue:.3g}: {verdict}."
        )
    return "\n".join(lines)


def compare(one: Path, two: Path) -> str:
    """Welch's t of "``two``'s Abs Rel is below ``one``'s" and Levene's test of "its seeds spread less"."""
    from scipy import stats

    a, b = (json.loads((d / "results.json").read_text()) for d in (one, two))
    x, y = a["network"], b["network"]
    welch = stats.ttest_ind(y, x, equal_var=False, alternative="less")
    levene = stats.levene(x, y, center="median")
    sd = [statistics.stdev(v) for v in (x, y)]
    return "\n".join(
        [
            "| training drives | seeds | Abs Rel mean +- std | vs image-blind (all) | vs image-blind (same size) |",
            "| --- | ---: | ---: | ---: | ---: |",
            *(
                f"| {' + '.join(d[11:21] for d in r['train_drives'])} | {len(r['network'])} | "
                f"{statistics.fmean(r['network']):.4f} +- {statistics.stdev(r['network']):.4f} | "
                f"{statistics.fmean(r['network']) / r['image_blind']['all'] - 1:+.1%} | "
                f"{statistics.fmean(r['network']) / r['image_blind']['same_size'] - 1:+.1%} |"
                for r in (a, b)
            ),
            "",
            f"Welch's t ({len(y)} vs {len(x)} seeds), \"the second's Abs Rel is below the first's\": "
            f"t = {welch.statistic:.2f}, p = {welch.pvalue:.3g}.",
            f"Seed spread: std {sd[0]:.4f} -> {sd[1]:.4f}; Levene (median-centred) W = {levene.statistic:.2f}, "
            f"p = {levene.pvalue:.3g} (two-sided).",
        ]
    )


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--train-raw", type=Path, default=SHARED / "raw")
    p.add_argument("--train-drives", nargs="+", default=TRAIN_DRIVES)
    p.add_argument("--test-raw", type=Path, default=SHARED / "raw")
    p.add_argument("--test-annotated", type=Path, default=SHARED / "data_depth_annotated")
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    p.add_argument("--steps", type=int, default=None, help=f"training steps (default: the {PRESET} preset's)")
    p.add_argument("--val-every", type=int, default=100, help="steps between validations on drive 0001's frames 0-4")
    p.add_argument(
        "--threads", type=int, default=1, help="threads per training run (default 1: its CPU minutes are its compute)"
    )
    p.add_argument(
        "--parallel",
        type=int,
        default=min(2, os.cpu_count() or 1),
        help="training runs at a time (default: 2 on 2 cores)",
    )
    p.add_argument(
        "--compare", type=Path, nargs=2, metavar=("ONE_DIR", "TWO_DIR"), help="compare two finished runs and stop"
    )
    p.add_argument("--out", type=Path)
    args = p.parse_args(argv)
    if args.compare:
        print(compare(*args.compare))
        return 0
    if args.out is None:
        p.error("--out is required (unless --compare)")
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    log = out / "log.txt"
    split, val_split = _split(out / "test_split.txt", TEST_FRAMES), _split(out / "val_split.txt", VAL_FRAMES)
    projected, cache, val = out / "projected", out / "train.h5", out / "val.h5"
    for d in args.train_drives:
        _run([_bin("kittiprep"), "project", "--drive", str(args.train_raw / d[:10] / d), "--out", str(projected)], log)
    if not cache.exists():
        _run(
            [
                _bin("kittiprep"),
                "cache",
                "--raw",
                str(args.train_raw),
                "--drives",
                *args.train_drives,
                "--source",
                "raw",
                "--projected",
                str(projected),
                "--height",
                SIZE[0],
                "--width",
                SIZE[1],
                "--out",
                str(cache),
            ],
            log,
        )
    if not val.exists():
        _run(
            [
                _bin("kittiprep"),
                "cache",
                "--raw",
                str(args.test_raw),
                "--split",
                str(val_split),
                "--source",
                "raw",
                "--height",
                SIZE[0],
                "--width",
                SIZE[1],
                "--out",
                str(val),
            ],
            log,
        )
    blind = image_blind(projected, args.train_drives, split, out, log, args)
    timing = train(args.seeds, cache, val, out, args)
    runs = [score(s, split, out, log, args) | timing[s] for s in args.seeds]
    results = {
        "network": [_abs_rel(r["metrics"]) for r in runs],
        "per_frame": [_per_frame(r["metrics"]) for r in runs],
        "image_blind": {k: (_abs_rel(v["metrics"]) if v else None) for k, v in blind.items()},
        "image_blind_per_frame": {k: (_per_frame(v["metrics"]) if v else None) for k, v in blind.items()},
        "image_blind_frames": {k: (v["frames"] if v else 0) for k, v in blind.items()},
        "seeds": args.seeds,
        "cpu_minutes": [r["cpu_minutes"] for r in runs],
        "wall_minutes": [r["wall_minutes"] for r in runs],
        "config": runs[0]["config"] if runs else {},
        "train_drives": args.train_drives,
        "cache_geometry": cache_geometry(cache, args.train_raw, args.train_drives),
        "curves": {f"seed_{r['seed']}": r["curve"]["rows"] for r in runs},
        "metrics": {
            **{f"image_blind_{k}": v["metrics"]["mean"]["sparse"] for k, v in blind.items() if v},
            **{f"seed_{r['seed']}": r["metrics"]["mean"]["sparse"] for r in runs},
        },
    }
    (out / "results.json").write_text(json.dumps(results, indent=2) + "\n")
    text = table(results)
    (out / "table.md").write_text(text + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
