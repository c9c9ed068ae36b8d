"""``python -m pipelines kitti``: the paper's setting on real KITTI.

project -> audit every training drive (in parallel through joblib; ``--dask ADDRESS``
runs them on a Dask cluster through joblib's Dask backend; the audit reads project's maps
and leaves occlusion flags) -> cache the training split (``--source``: the paper's
annotated targets by default; ``raw`` and ``audited`` read project's maps, ``audited`` also
the audit's flags) -> train (the trainer's ``paper`` preset: ResNet50, 256 x 512, 25 epochs,
batch 8; each training option given overrides it) -> evaluate
on the Eigen test frames that have annotated maps (652 of 697; Garg crop, 80 m) ->
report.md. Expect ~175 GB of raw data plus ~14 GB for the annotated maps; the cache of
eigen_zhou at 256 x 512 is ~37 GB (see the README); training takes days on a CPU,
about a day on one modern GPU.
"""

from __future__ import annotations

import argparse
import json
from contextlib import nullcontext
from pathlib import Path

from joblib import delayed

from kittiprep.io.layout import DrivePaths
from pipelines import report as rep
from pipelines.stages import Pipeline, Stage
from pipelines.steps import audit_drives, audit_report, build_cache, evaluate_run, flags_folder, project_drives, projected_folder, train_run
from semidepth.train.presets import PAPER


def _train_drives(raw: Path, split: Path) -> list[Path]:
    from kittiprep.io.splits import read_split

    names = sorted({(f.date, f.drive) for f in read_split(split).frames})
    return [p.root for p in (DrivePaths.in_raw(raw, date, drive) for date, drive in names) if p.root.is_dir()]


# The training options: each overrides one field of the paper preset (flag, TrainConfig field, type, help).
_TRAIN_OPTIONS = (
    ("--encoder", "encoder", str, "resnet50 or resnet18"),
    ("--epochs", "epochs", int, "passes over the training split (none with --steps alone)"),
    ("--steps", "max_steps", int, "the run's length in steps (alone: no epoch bound)"),
    ("--batch-size", "batch_size", int, "stereo pairs per step"),
    ("--seed", "seed", int, "seeds the weights, the data order and the augmentation"),
    ("--workers", "workers", int, "DataLoader workers (default: chosen for the device)"),
)


def train_options(args: argparse.Namespace) -> dict:
    """The TrainConfig fields of the run (besides ``out`` and ``cache``): the paper preset's, the
    cache's resolution, and every training option given."""
    given = {name: getattr(args, dest) for dest, name in ((flag[2:].replace("-", "_"), name) for flag, name, _, _ in _TRAIN_OPTIONS)
             if getattr(args, dest, None) is not None}
    options = PAPER.options() | {"height": args.height, "width": args.width} | given
    PAPER.with_overrides(**options)  # checked now, not after the hours of preparation before training
    return options


def build(args: argparse.Namespace) -> Pipeline:
    work = args.out.resolve()
    raw, annotated = args.raw.resolve(), args.annotated.resolve()
    drives = _train_drives(raw, args.train_split)
    proj, audit, cache, run_dir, metrics = work / "projected", work / "audit", work / "cache" / "train.h5", work / "run", work / "metrics.json"
    opts = train_options(args)
    truth = args.truth.resolve() if args.truth else None

    def per_drive(fn, out_dir: Path):
        def run():
            backend = nullcontext()
            if args.dask:
                import joblib
                from distributed import Client

                Client(args.dask)
                backend = joblib.parallel_config(backend="dask")
            from kittiprep.stage_runner import worker_pool

            with backend, worker_pool(args.jobs) as pool:
                pool(delayed(fn)(d) for d in drives)
        return run

    def cache_run():
        lidar = args.source in ("raw", "audited")  # 'filtered' projects here, with the occlusion filter
        build_cache(raw, annotated, [d.name for d in drives], cache, args.source, args.height, args.width, args.jobs if args.jobs > 0 else 0,
                    split=args.train_split, projected=proj if lidar else None, audits=audit if args.source == "audited" else None)

    def report():
        m = json.loads(metrics.read_text())
        sections = [("Evaluation (Eigen test frames with annotated maps)", rep.metrics_table({f"{k} ({m['images']} images)": v for k, v in m["mean"].items()},
                                                                                            paper={"abs_rel": 0.078, "sq_rel": 0.417, "rmse": 3.464, "rmse_log": 0.126, "a1": 0.923, "a2": 0.984, "a3": 0.995}))]
        sections += [(f"Audit of {d.name}", rep.audit_section(flags_folder(audit, d.name))) for d in drives[:3] if audit_report(audit, d.name).exists()]
        rep.write_report(work / "report.md", "SemiDepth on KITTI", sections)

    stages = [
        Stage("project", per_drive(lambda d: project_drives([d], proj, 1), proj), tuple(projected_folder(proj, d.name) / "meta.json" for d in drives),
              inputs=(raw,)),
        Stage("audit", per_drive(lambda d: audit_drives([d], annotated, proj, audit, 1), audit), tuple(audit_report(audit, d.name) for d in drives),
              after=("project",), inputs=(annotated, *(projected_folder(proj, d.name) for d in drives))),
        Stage("cache", cache_run, (cache,), after=("audit",),
              inputs=(annotated, args.train_split, *(projected_folder(proj, d.name) for d in drives), *(flags_folder(audit, d.name) for d in drives)),
              params={"source": args.source, "height": args.height, "width": args.width}),
        Stage("train", lambda: train_run(cache, run_dir, **opts), (run_dir / "depth_net.pt",), after=("cache",), params=opts),
        Stage("evaluate", lambda: evaluate_run(run_dir / "depth_net.pt", raw, annotated, args.test_split, truth, metrics, args.height, args.width),
              (metrics,), after=("train",), inputs=(args.test_split,), params={"truth": str(truth) if truth else None}),
        Stage("report", report, (work / "report.md",), after=("evaluate", "audit")),
    ]
    return Pipeline(work, stages)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m pipelines kitti", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--raw", type=Path, required=True, help="KITTI raw root (<date>/<drive>_sync)")
    p.add_argument("--annotated", type=Path, required=True, help="data_depth_annotated root")
    p.add_argument("--train-split", type=Path, required=True, help="e.g. splits/eigen_zhou/train_files.txt")
    p.add_argument("--test-split", type=Path, required=True, help="e.g. splits/eigen/test_files.txt (652 of 697 have annotated maps)")
    p.add_argument("--out", type=Path, default=Path("runs/kitti"))
    p.add_argument("--source", choices=["annotated", "raw", "filtered", "audited"], default="annotated",
                   help="training targets (default annotated, the paper's); raw and audited read project's maps, audited the audit's flags")
    for flag, name, kind, what in _TRAIN_OPTIONS:
        default = "" if PAPER[name] is None else f" (default {PAPER[name]}, the paper preset's)"
        p.add_argument(flag, type=kind, default=None, help=what + default)
    p.add_argument("--height", type=int, default=PAPER["height"], help=f"cache and network resolution (multiples of 64; "
                                                                       f"default {PAPER['height']} x {PAPER['width']})")
    p.add_argument("--width", type=int, default=PAPER["width"])
    p.add_argument("--truth", type=Path, default=None, help="dense truth root (a synthetic mirror's truth/): also scored where present")
    p.add_argument("--jobs", type=int, default=-1, help="parallel drives (joblib)")
    p.add_argument("--dask", default=None, help="Dask scheduler address for the per-drive stages")
    p.add_argument("--only", nargs="*", default=())
    p.add_argument("--force", action="store_true")
    args = p.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    build(args).run(args.only, args.force)
    return 0
