"""The demo's training over several seeds: how far its held-out Abs Rel moves with the seed (prints a table).

The demo (``python -m pipelines demo``) trains once, with seed 0, and its report gives one
figure. This script trains the same configuration (:func:`pipelines.demo.train_options`,
with ``--steps`` / ``--lidar-weight`` / ``--lr`` / ``--lr-milestones`` / ``--lr-gamma`` / ``--batch`` as in the demo's options) on the caches an
earlier demo run left in ``WORK`` (``WORK/cache/train.h5`` and ``val.h5``), once per seed,
and evaluates each network on the held-out drive as the demo does, plain (the paper's
protocol) and with Monodepth's post-processing. It prints one row per seed, the mean +- std,
and a one-sided one-sample t-test (scipy) of "the mean Abs Rel against the dense truth is
below ``--below``" (default :data:`ABS_REL_BELOW`).

Runs go ``--parallel`` at a time with ``--threads`` intra-op threads each (default two at a
time, one thread each, on two cores); their step times then say nothing about the demo's
(which trains alone on both cores), their accuracies do not depend on it. The thread count
changes floating-point rounding, so a seed's figure here is not bit-identical to the demo's.

Usage:
    python -m pipelines demo --out runs/demo            # once, for the caches and the synthetic drives
    python bench/studies/demo_seeds.py runs/demo --seeds 0 1 2 3 [--steps 600] [--batch 4] [--parallel 2] [--threads 1]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from kittiprep.io.layout import SynthRoot
from pipelines.demo import train_options
from pipelines.steps import Scoring, evaluate_run, train_run
from semidepth.train.config import DEMO, Preset

ABS_REL_BELOW = 0.20  # the held-out dense Abs Rel the seeds' mean is tested to be below


def one_seed(work: Path, out: Path, training: Preset, seed: int, threads: int) -> dict:
    """Train seed ``seed`` into ``out/seed<N>`` and evaluate it (plain and post-processed)."""
    run_dir = out / f"seed{seed}"
    model = train_run(
        work / "cache" / "train.h5",
        run_dir / "run",
        **train_options(training, work / "cache" / "val.h5", seed, threads),
    )
    layout = SynthRoot(work / "synth")
    heldout = Scoring(layout.raw, layout.annotated, work / "test_split.txt", layout.truth)
    row: dict = {"seed": seed}
    size = training["height"], training["width"]
    for name, post in (("plain", False), ("post_processed", True)):
        m = evaluate_run(model, heldout, run_dir / f"metrics_{name}.json", *size, post_process=post)
        row[name] = {k: v["abs_rel"] for k, v in m["mean"].items()}
    records = [json.loads(line) for line in (run_dir / "run" / "metrics.jsonl").read_text().splitlines()]
    row["step_s"] = statistics.median(r["seconds"] for r in records if "seconds" in r)
    row["validation"] = [r["val_abs_rel"] for r in records if "val_abs_rel" in r]
    return row


def summary(rows: list[dict], below: float) -> str:
    """The table: a row per seed, mean +- std, and the t-test of a mean below ``below``."""
    lines = [
        "| seed | dense truth | dense, post-processed | annotated maps (Garg) | above the LiDAR | validation, last | step s |",
        "|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        p, q = r["plain"], r["post_processed"]
        lines.append(
            f"| {r['seed']} | {p['dense']:.4f} | {q['dense']:.4f} | {p['sparse']:.4f} | {p['beyond_lidar']:.4f} | "
            f"{r['validation'][-1]:.4f} | {r['step_s']:.3f} |"
        )
    text = "\n".join(lines) + "\n"
    for name, key in (("dense truth", "plain"), ("dense truth, post-processed", "post_processed")):
        values = [r[key]["dense"] for r in rows]
        if len(values) < 2:
            text += f"\n{name}: one seed, no spread\n"
            continue
        from scipy import stats

        test = stats.ttest_1samp(values, below, alternative="less")
        text += (
            f"\n{name}: mean {statistics.mean(values):.4f} +- {statistics.stdev(values):.4f} (std, n = {len(values)}); "
            f"mean < {below:g}: t = {test.statistic:.2f}, one-sided p = {test.pvalue:.3f}\n"
        )
    return text


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument(
        "work", type=Path, help="a finished demo's --out folder (its caches, synthetic drives and test split are read)"
    )
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3])
    d = DEMO
    p.add_argument("--steps", type=int, default=d["max_steps"])
    p.add_argument("--lidar-weight", type=float, default=d["lidar_weight"])
    p.add_argument("--lr", type=float, default=d["lr"])
    p.add_argument("--batch", type=int, default=d["batch_size"])
    p.add_argument(
        "--lr-milestones",
        type=float,
        nargs="+",
        default=d["lr_milestones"],
        help="fractions of the steps (default: the demo's)",
    )
    p.add_argument("--lr-gamma", type=float, default=d["lr_gamma"])
    p.add_argument("--below", type=float, default=ABS_REL_BELOW, help="the Abs Rel the mean is tested to be below")
    p.add_argument("--parallel", type=int, default=2, help="runs at a time")
    p.add_argument("--threads", type=int, default=1, help="intra-op threads per run")
    p.add_argument("--out", type=Path, default=None, help="where the runs go (default WORK/seeds)")
    args = p.parse_args(argv)
    needed = [args.work / "cache" / "train.h5", args.work / "cache" / "val.h5", args.work / "test_split.txt"]
    missing = [str(f) for f in needed if not f.is_file()]
    if missing:
        raise SystemExit(
            f"{args.work}: not a finished demo folder (missing {', '.join(missing)}); run python -m pipelines demo --out {args.work}"
        )
    out = args.out or args.work / "seeds"
    out.mkdir(parents=True, exist_ok=True)
    training = d.with_overrides(
        max_steps=args.steps,
        lidar_weight=args.lidar_weight,
        lr=args.lr,
        batch_size=args.batch,
        lr_milestones=tuple(args.lr_milestones),
        lr_gamma=args.lr_gamma,
    )
    with ProcessPoolExecutor(max_workers=args.parallel) as pool:
        rows = list(pool.map(one_seed, *zip(*[(args.work, out, training, s, args.threads) for s in args.seeds])))
    print(f"demo training: {training}; {args.parallel} at a time, {args.threads} thread(s) each\n")
    print(summary(rows, args.below))
    (out / "seeds.json").write_text(json.dumps(rows, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
