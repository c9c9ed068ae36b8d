"""Prepare, on the CPU machine, what the GPU ablation (``bench/gpu/ablation_gpu.sh``) carries to the device.

The device has PyTorch, h5py, OpenCV and NumPy but neither open3d nor joblib, so the
synthetic world, its projection, its audit and the caches are made here, by the same
stages as ``python -m pipelines ablation`` (same drives and seeds, at the GPU's
resolution). The working tree travels with at most 64 MiB, and the training caches of
the ablation hold the same images and differ only in their targets, so they travel as
one full cache (``images.h5``: the largest) plus, for each other one, its targets,
checksums and attributes (``targets_<key>.h5``, gzip);
``bench/gpu/ablation_gpu.py restore`` reassembles them on the device and checks the
assembled files against the originals' size, frame list and per-sample checksum list.
The held-out drives travel as the files evaluation reads (left image, annotated map,
dense truth of each frame of the test split).

Usage::

    python bench/gpu/ablation_gpu_data.py [--out data/ablation_gpu] [--height 128 --width 256]
                                      [--reuse DIR]   # a CPU ablation's folder: its synth, projection and audit
                                      [--study density --target-resize nearest]   # the rows and rule of the CPU pipeline's options

then copy the working tree with ``data/ablation_gpu/carry`` to the GPU machine and run
``bash bench/gpu/ablation_gpu.sh`` there.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path

import h5py

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from kitbase.resize import TARGET_RESIZES  # noqa: E402
from kittiprep.cache.file import create_file, open_cache  # noqa: E402
from pipelines import ablation  # noqa: E402
from pipelines.ablation_rows import STUDIES  # noqa: E402

LIMIT = 60 * 2**20  # bytes: the carry limit is 64 MiB, for the working tree and the carried paths together
TARGET_PARTS = ("targets", "checksum", "provenance")


def pipeline_args(out: Path, cli: argparse.Namespace) -> argparse.Namespace:
    """The ablation pipeline's arguments for the GPU's caches (training settings are the GPU script's)."""
    rule = ["--target-resize", cli.target_resize] if cli.target_resize else []
    return ablation.parse_args(
        [
            "--out",
            str(out),
            "--study",
            cli.study,
            *rule,
            "--train-drives",
            str(cli.train_drives),
            "--frames",
            str(cli.frames),
            "--test-drives",
            str(cli.test_drives),
            "--test-frames",
            str(cli.test_frames),
            "--height",
            str(cli.height),
            "--width",
            str(cli.width),
            "--seeds",
            "0",
            "--curve-rows",
            "--jobs",
            str(cli.jobs),
            "--threads",
            "1",
        ]
    )


def reuse(src: Path, work: Path) -> None:
    """Hard-link a CPU ablation's synth, projection and audit (resolution-free) and their stamps."""
    for name in ("synth", "projected", "audit"):
        if (src / name).is_dir() and not (work / name).exists():
            shutil.copytree(src / name, work / name, copy_function=_link)
    (work / ".stages").mkdir(parents=True, exist_ok=True)
    for stage in ("synth", "split", "project", "audit"):
        stamp = src / ".stages" / f"{stage}.json"
        if stamp.is_file() and not (work / ".stages" / stamp.name).exists():
            shutil.copy2(stamp, work / ".stages" / stamp.name)


def _link(a: str, b: str) -> None:
    Path(b).hardlink_to(a)


def targets_only(cache: Path, out: Path) -> None:
    """Copy the targets, checksums, provenance and attributes of ``cache`` (gzip), without its images."""
    with open_cache(cache) as c, create_file(out) as dst:
        src = c.h5
        dst.attrs.update(dict(src.attrs))
        for part in TARGET_PARTS:
            if isinstance(src[part], h5py.Group):
                src.copy(src[part], dst, name=part)
                for name, ds in list(_datasets(dst[part])):
                    data = ds[...]
                    del dst[part][name]
                    dst[part].create_dataset(name, data=data, compression="gzip", compression_opts=6, shuffle=True)
            else:
                dst.create_dataset(part, data=src[part][...], compression="gzip")


def _datasets(group: h5py.Group):
    for name, item in group.items():
        if isinstance(item, h5py.Dataset):
            yield name, item
        else:
            for sub, ds in _datasets(item):
                yield f"{name}/{sub}", ds


def copy_eval_files(work: Path, carry: Path) -> None:
    """The held-out frames' left image, annotated map and dense truth, under the same relative paths."""
    from kittiprep.io.layout import SynthRoot
    from kittiprep.io.splits import split_line
    from semidepth.evaluation.frames import items_from_split

    synth = work / "synth"
    layout = SynthRoot(synth)
    items, _ = items_from_split(layout.raw, layout.annotated, work / "test_split.txt", layout.truth)
    for item in items:
        for path in (item.image, item.gt, item.dense):
            if path is None:
                continue
            target = carry / "synth" / Path(path).relative_to(synth)
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(path, target)
    # The carried split names only the frames evaluation scores (the others' images stay behind).
    from kittiprep.io.splits import read_split

    scored = {item.name for item in items}
    lines = (work / "test_split.txt").read_text().splitlines()
    kept = [
        lines[ref.line - 1]
        for ref in read_split(work / "test_split.txt").frames
        if any(split_line(ref, cam) in scored for cam in ref.cams)
    ]
    if not kept:
        raise SystemExit(f"{work / 'test_split.txt'}: none of its frames has the files evaluation reads")
    (carry / "test_split.txt").write_text("\n".join(kept) + "\n")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", type=Path, default=Path("data/ablation_gpu"))
    p.add_argument("--height", type=int, default=64)
    p.add_argument("--width", type=int, default=128)
    p.add_argument(
        "--reuse", type=Path, default=None, help="a CPU ablation's --out: reuse its synth, projection and audit"
    )
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument(
        "--study",
        choices=list(STUDIES),
        default="paper",
        help="the rows to carry caches for (python -m pipelines ablation --study)",
    )
    p.add_argument(
        "--target-resize",
        choices=TARGET_RESIZES,
        default=None,
        help="every row's targets by this rule (python -m pipelines ablation --target-resize); default: each recipe's",
    )
    world = ablation.parse_args([])  # the world: the CPU ablation's defaults (python -m pipelines ablation)
    for name in ("train_drives", "frames", "test_drives", "test_frames"):
        p.add_argument(f"--{name.replace('_', '-')}", type=int, default=getattr(world, name))
    args = p.parse_args(argv)
    work, carry = (args.out / "work").resolve(), (args.out / "carry").resolve()
    work.mkdir(parents=True, exist_ok=True)
    if args.reuse is not None:
        reuse(args.reuse.resolve(), work)
    pargs = pipeline_args(work, args)
    pipeline = ablation.build(pargs)
    trained = set(ablation.training_stages(pipeline)) | {"table"}
    pipeline.run([s.name for s in pipeline.stages if s.name not in trained])
    if carry.exists():
        shutil.rmtree(carry)
    (carry / "cache").mkdir(parents=True)
    keys = sorted({r.cache_key(args.target_resize) for r in STUDIES[args.study].rows})
    # Every training cache holds the same frames' images: the largest (the most targets, which would cost
    # the most to carry on their own) travels whole, the others as their targets.
    images_key = max(keys, key=lambda k: (work / "cache" / f"train_{k}.h5").stat().st_size)
    shutil.copy2(work / "cache" / f"train_{images_key}.h5", carry / "cache" / "images.h5")
    for key in keys:
        if key != images_key:
            targets_only(work / "cache" / f"train_{key}.h5", carry / "cache" / f"targets_{key}.h5")
    shutil.copy2(work / "cache" / "val.h5", carry / "cache" / "val.h5")
    shutil.copy2(work / "cache" / "artifact_share.json", carry / "artifact_share.json")
    copy_eval_files(work, carry)
    manifest = {
        "height": args.height,
        "width": args.width,
        "images": images_key,
        "keys": keys,
        "study": args.study,
        "target_resize": args.target_resize,
        "world": {k: getattr(pargs, k) for k in ("train_drives", "frames", "test_drives", "test_frames")},
        "caches": {key: _summary(work / "cache" / f"train_{key}.h5") for key in keys},
    }
    (carry / "manifest.json").write_text(json.dumps(manifest, indent=1) + "\n")
    size = sum(f.stat().st_size for f in carry.rglob("*") if f.is_file())
    print(f"carry: {carry} holds {size / 2**20:.1f} MiB in {sum(1 for f in carry.rglob('*') if f.is_file())} files")
    for f in sorted(carry.glob("cache/*.h5")):
        print(f"  {f.name}: {f.stat().st_size / 2**20:.1f} MiB")
    if size > LIMIT:
        print(
            f"too big to carry: {size / 2**20:.1f} MiB > {LIMIT / 2**20:.0f} MiB; lower --height/--width",
            file=sys.stderr,
        )
        return 2
    return 0


def _summary(cache: Path) -> dict:
    """What ``restore`` checks the reassembled cache against."""
    with open_cache(cache) as c:
        return {
            "bytes": cache.stat().st_size,
            "n_samples": c.attrs.n_samples,
            "source": c.attrs.source,
            "checksums": [x.decode() for x in c.checksums()],
        }


if __name__ == "__main__":
    sys.exit(main())
