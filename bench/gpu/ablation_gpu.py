"""The ablation on one GPU: restore the carried caches, train every row x seed, evaluate, tabulate.

Runs where PyTorch, h5py and NumPy are (no open3d, joblib or scipy): ``restore`` and
``run`` on the device (``bench/gpu/ablation_gpu.sh``), ``table`` back here, where scipy
computes the tests, with the same table code as ``python -m pipelines ablation``.

- ``restore CARRY WORK``: reassemble the training caches from ``images.h5`` and the
  ``targets_<key>.h5`` files of ``bench/gpu/ablation_gpu_data.py`` and check each against its
  manifest entry (sample count, source, every per-sample checksum; the images are the
  same frames, so the original checksums hold only if the assembly is exact).
- ``run WORK OUT``: ``semidepth train`` + ``semidepth evaluate`` of every row x seed (seeds
  outermost) and of the learning curve's runs, ``--parallel`` processes at a time on the
  one GPU; a run is started only if the slowest finished run says it ends before
  ``--deadline`` seconds, so the script always ends in time, with whole seeds first.
  Writes ``OUT/runs/<run>/metrics.jsonl``, ``OUT/metrics/<run>.json``, ``OUT/log.txt``
  and ``OUT/budget.json`` (the settings, the card, the times).
- ``table OUT``: ``OUT/ablation.md`` (the rows that finished), as the CPU pipeline writes it.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from kittiprep.cache.file import edit_file, open_cache  # noqa: E402
from kittiprep.io.layout import SynthRoot  # noqa: E402
from pipelines.ablation_rows import BUDGET, ROW, STUDIES, Study, run_name, train_options  # noqa: E402
from semidepth.train.config import Preset  # noqa: E402

TARGET_PARTS = ("targets", "checksum", "provenance")


def restore(carry: Path, work: Path) -> None:
    manifest = json.loads((carry / "manifest.json").read_text())
    (work / "cache").mkdir(parents=True, exist_ok=True)
    for key in manifest["keys"]:
        out = work / "cache" / f"train_{key}.h5"
        shutil.copy2(carry / "cache" / "images.h5", out)
        if key != manifest["images"]:
            with open_cache(carry / "cache" / f"targets_{key}.h5", structure=False) as targets, edit_file(out) as dst:
                src = targets.h5  # a targets-only file: its images were left behind, so only the schema is checked
                for part in TARGET_PARTS:
                    del dst[part]
                    src.copy(src[part], dst, name=part)
                for name in list(dst.attrs):
                    del dst.attrs[name]
                dst.attrs.update(dict(src.attrs))
        want = manifest["caches"][key]
        with open_cache(out) as c:
            got = {
                "n_samples": c.attrs.n_samples,
                "source": c.attrs.source,
                "checksums": [x.decode() for x in c.checksums()],
            }
        for k, v in got.items():
            if want[k] != v:
                raise SystemExit(
                    f"restore: {out}: {k} differs from the manifest ({str(v)[:60]} against {str(want[k])[:60]})"
                )
        print(f"restored {out.name}: {got['n_samples']} samples, source {got['source']}")
    shutil.copy2(carry / "cache" / "val.h5", work / "cache" / "val.h5")
    shutil.copy2(carry / "artifact_share.json", work / "artifact_share.json")
    if (work / "synth").exists():
        shutil.rmtree(work / "synth")
    shutil.copytree(carry / "synth", work / "synth")
    shutil.copy2(carry / "test_split.txt", work / "test_split.txt")
    shutil.copy2(carry / "manifest.json", work / "manifest.json")


def _flags(options: dict) -> list[str]:
    out = []
    for k, v in options.items():
        if k == "use_lr":
            out += [] if v else ["--no-lr"]
        else:
            out += ["--" + k.replace("_", "-"), str(v)]
    return out


def carried_study(manifest: dict, curve_rows: list[str] | None) -> tuple[Study, list[str]]:
    """The carry's study (``paper`` for a manifest that names none) and the curve's rows (its own unless given)."""
    study = STUDIES[manifest.get("study", "paper")]
    return study, list(study.curve_rows) if curve_rows is None else curve_rows


def jobs(args: argparse.Namespace, budget: Preset, manifest: dict) -> list[tuple[str, list[list[str]]]]:
    """``(run name, [train command, evaluate command or nothing])`` in launch order, for the
    manifest's study and target resize (as ``python -m pipelines ablation --study --target-resize``)."""
    work, out, py = args.work, args.out, sys.executable
    synth = SynthRoot(work / "synth")
    (study, curve_rows), rule = carried_study(manifest, args.curve_rows), manifest.get("target_resize")
    todo = []

    def train_cmd(row, seed, steps, every, run_dir):
        opts = train_options(row, seed, steps, every, budget, rule)
        return [
            py,
            "-m",
            "semidepth.cli",
            "train",
            "--cache",
            str(work / "cache" / f"train_{row.cache_key(rule)}.h5"),
            "--out",
            str(run_dir),
            "--val-cache",
            str(work / "cache" / "val.h5"),
            "--checkpoint-every",
            str(steps),
            "--log-every",
            "50",
            "--image-every",
            str(steps),
            "--quiet",
            "--device",
            args.device,
            *_flags(opts),
        ]

    for name in curve_rows:
        for seed in args.curve_seeds:
            run = f"curve-{run_name(name, seed)}"
            todo.append((run, [train_cmd(ROW[name], seed, args.curve_steps, args.curve_every, out / "runs" / run)]))
    for seed in args.seeds:
        for row in study.rows:
            run = run_name(row.name, seed)
            run_dir = out / "runs" / run
            evaluate = [
                py,
                "-m",
                "semidepth.cli",
                "evaluate",
                "--checkpoint",
                str(run_dir / "depth_net.pt"),
                "--raw",
                str(synth.raw),
                "--annotated",
                str(synth.annotated),
                "--split",
                str(work / "test_split.txt"),
                "--truth",
                str(synth.truth),
                "--height",
                str(budget["height"]),
                "--width",
                str(budget["width"]),
                "--device",
                args.device,
                "--quiet",
                "--out",
                str(out / "metrics" / f"{run}.json"),
            ]
            todo.append((run, [train_cmd(row, seed, args.steps, max(1, args.steps // 4), run_dir), evaluate]))
    return todo


def run(args: argparse.Namespace) -> None:
    manifest = json.loads((args.work / "manifest.json").read_text())
    budget = BUDGET.with_overrides(
        max_steps=args.steps, height=manifest["height"], width=manifest["width"], batch_size=args.batch, lr=args.lr
    )
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "metrics").mkdir(exist_ok=True)
    log = (args.out / "log.txt").open("a")
    queue, running, finished = jobs(args, budget, manifest), {}, {}
    study, curve_rows = carried_study(manifest, args.curve_rows)
    if (args.work / "artifact_share.json").is_file():
        shutil.copy2(args.work / "artifact_share.json", args.out / "artifact_share.json")
    t0 = time.perf_counter()
    env = dict(os.environ, OMP_NUM_THREADS=str(max(1, (os.cpu_count() or 2) // args.parallel)))

    def start(name, cmds):
        script = " && ".join(" ".join(f"'{c}'" for c in cmd) for cmd in cmds)
        running[name] = (
            subprocess.Popen(["bash", "-c", script], stdout=log, stderr=subprocess.STDOUT, env=env),
            time.perf_counter(),
            cmds,
        )

    skipped = []
    while queue or running:
        for name, (proc, started, _cmds) in list(running.items()):
            if proc.poll() is not None:
                finished[name] = {
                    "rc": proc.returncode,
                    "seconds": round(time.perf_counter() - started, 1),
                    "curve": name.startswith("curve-"),
                }
                print(
                    f"{time.perf_counter() - t0:6.0f} s  {name}: rc {proc.returncode} in {finished[name]['seconds']} s",
                    flush=True,
                )
                del running[name]
        while queue and len(running) < args.parallel:
            name, cmds = queue[0]
            kind = [v["seconds"] for v in finished.values() if v["curve"] == name.startswith("curve-") and v["rc"] == 0]
            estimate = max(kind) if kind else 0.0
            if time.perf_counter() - t0 + estimate > args.deadline:
                skipped.append(queue.pop(0)[0])
                continue
            start(*queue.pop(0))
        time.sleep(1.0)
    card = (
        "cpu (a rehearsal)"
        if args.device == "cpu"
        else subprocess.run(
            ["nvidia-smi", "--query-gpu=name,memory.total", "--format=csv,noheader"], capture_output=True, text=True
        ).stdout.strip()
    )
    (args.out / "budget.json").write_text(
        json.dumps(
            {
                "card": card,
                "steps": args.steps,
                "batch": args.batch,
                "lr": args.lr,
                "height": budget["height"],
                "width": budget["width"],
                "study": study.name,
                "target_resize": manifest.get("target_resize"),
                "seeds": args.seeds,
                "curve_rows": curve_rows,
                "curve_seeds": args.curve_seeds,
                "curve_steps": args.curve_steps,
                "curve_every": args.curve_every,
                "parallel": args.parallel,
                "deadline": args.deadline,
                "world": manifest["world"],
                "wall_seconds": round(time.perf_counter() - t0, 1),
                "runs": finished,
                "skipped": skipped,
            },
            indent=1,
        )
        + "\n"
    )
    print(
        f"done in {time.perf_counter() - t0:.0f} s: {sum(v['rc'] == 0 for v in finished.values())} runs, {len(skipped)} skipped"
    )


def table(out: Path) -> None:
    from pipelines.ablation import write_table

    b = json.loads((out / "budget.json").read_text())
    rows = STUDIES[b.get("study", "paper")].rows
    done = {n for n, v in b["runs"].items() if v["rc"] == 0}
    seeds = [
        k
        for k in b["seeds"]
        if all(
            run_name(r.name, k) in done and (out / "metrics" / f"{run_name(r.name, k)}.json").is_file() for r in rows
        )
    ]
    results = [
        (
            r.name,
            k,
            out / "metrics" / f"{run_name(r.name, k)}.json",
            out / "runs" / run_name(r.name, k) / "metrics.jsonl",
        )
        for k in seeds
        for r in rows
    ]
    curves = [
        (n, out / "runs" / f"curve-{run_name(n, k)}" / "metrics.jsonl")
        for n in b["curve_rows"]
        for k in b["curve_seeds"]
        if f"curve-{run_name(n, k)}" in done
    ]
    w = b["world"]
    args = argparse.Namespace(
        seeds=seeds,
        frames=w["frames"],
        test_frames=w["test_frames"],
        train_drives=w["train_drives"],
        test_drives=w["test_drives"],
        height=b["height"],
        width=b["width"],
        batch=b["batch"],
        lr=b["lr"],
        steps=b["steps"],
        curve_rows=b["curve_rows"],
        curve_seeds=b["curve_seeds"],
        curve_steps=b["curve_steps"],
        curve_every=b["curve_every"],
        out=out,
        study=b.get("study", "paper"),
        target_resize=b.get("target_resize"),
    )
    write_table(out, results, curves, args, out / "artifact_share.json")
    print(f"{out / 'ablation.md'}: {len(seeds)} complete seeds ({b['card']}, {b['wall_seconds']} s)")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("restore")
    r.add_argument("carry", type=Path)
    r.add_argument("work", type=Path)
    g = sub.add_parser("run")
    g.add_argument("work", type=Path)
    g.add_argument("out", type=Path)
    g.add_argument("--device", choices=("cuda", "cpu"), default="cuda")
    g.add_argument("--steps", type=int, default=1500)
    g.add_argument("--batch", type=int, default=8)
    g.add_argument("--lr", type=float, default=BUDGET["lr"])
    g.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4, 5, 6, 7])
    g.add_argument("--curve-rows", nargs="*", choices=list(ROW), default=None, help="default: the carried study's")
    g.add_argument("--curve-seeds", type=int, nargs="*", default=[0, 1])
    g.add_argument("--curve-steps", type=int, default=3000)
    g.add_argument("--curve-every", type=int, default=250)
    g.add_argument("--parallel", type=int, default=8, help="training processes sharing the GPU")
    g.add_argument("--deadline", type=float, default=400.0, help="seconds: start no run that would end after it")
    t = sub.add_parser("table")
    t.add_argument("out", type=Path)
    args = p.parse_args(argv)
    if args.cmd == "restore":
        restore(args.carry, args.work)
    elif args.cmd == "run":
        run(args)
    else:
        table(args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
