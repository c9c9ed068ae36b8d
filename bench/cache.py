"""Benchmark of ``kittiprep cache`` and its reader (prints its figures; not a timed test).

(a) layout: read + decode time and size per sample of the storage options for the
    targets (dense maps: none / lzf / gzip; sparse index + rho: none / shuffle+lzf) and
    the images (none / lzf / gzip), on samples of the synthetic cache; this is the
    measurement behind the choices in kittiprep/cache/schema.py;
(b) build rate of ``kittiprep cache`` (annotated and raw sources) on the 100-frame
    synthetic drive with ``--jobs 1`` and ``--jobs 2``, start-up included;
(c) size per frame (synthetic and the real KITTI frame) and the estimate for eigen_zhou;
(d) read rate at 256 x 512 through CacheDataset: one process, and a DataLoader with
    batch 8, 2 workers, shuffled (the default collate, and index-list batches).

Usage: python bench/cache.py [--data data/bench] [--sample ../shared/kitti_sample] [--skip-build]
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import h5py
import numpy as np
import torch
from torch.utils.data import BatchSampler, DataLoader, RandomSampler

from kitbase.resize import PAPER_SIZE
from kittiprep.cache.file import open_cache
from kittiprep.io.layout import DrivePaths
from kittiprep.synth.config import SynthConfig
from kittiprep.synth.drive import generate
from semidepth.data.dataset import CacheDataset

REPO = Path(__file__).resolve().parents[1]
EIGEN_ZHOU_LINES, EIGEN_ZHOU_FRAMES = 39_810, 21_880  # lines; distinct stereo frames (l and r lines merged)
H, W = PAPER_SIZE


def load() -> str:
    return "load average " + " ".join(open("/proc/loadavg").read().split()[:3])


def _burn(n: int) -> float:
    t0, x = time.perf_counter(), 0
    for i in range(n):
        x += i * i
    return time.perf_counter() - t0


def cpu_scaling() -> float:
    """How many times the work of one process two processes get done now (2.0 on an idle 2-core machine)."""
    from multiprocessing import Pool

    rates = []
    for procs in (1, 2):
        with Pool(procs) as pool:
            t0 = time.perf_counter()
            pool.map(_burn, [2_000_000] * 4)
            rates.append(1 / (time.perf_counter() - t0))
    return rates[1] / rates[0]


def kittiprep_cache(args: list[str]) -> float:
    """Run ``kittiprep cache`` in a child process; returns wall seconds."""
    t0 = time.perf_counter()
    subprocess.run(
        [sys.executable, "-m", "kittiprep.cli", "cache", *args, "--overwrite", "--quiet"],
        check=True,
        stdout=subprocess.DEVNULL,
    )
    return time.perf_counter() - t0


# --- (a) layout --------------------------------------------------------------------------


def _write_variant(path: Path, samples: list[dict], kind: str, filters: dict) -> None:
    # A storage trial, not a cache: plain HDF5 datasets of one layout each, written and read here only.
    with h5py.File(path, "w") as f:
        n = len(samples)
        if kind == "images":
            f.create_dataset("x", data=np.stack([s["left"] for s in samples]), chunks=(1, 3, H, W), **filters)
        elif kind == "dense":
            dense = np.zeros((n, H * W), np.float32)
            for i, s in enumerate(samples):
                dense[i, s["targets/left/index"]] = s["targets/left/rho"]
            f.create_dataset("x", data=dense.reshape(n, 1, H, W), chunks=(1, 1, H, W), **filters)
        else:
            f.create_dataset(
                "index", data=np.concatenate([s["targets/left/index"] for s in samples]), chunks=(32768,), **filters
            )
            f.create_dataset(
                "rho", data=np.concatenate([s["targets/left/rho"] for s in samples]), chunks=(32768,), **filters
            )
            f.create_dataset("offsets", data=np.cumsum([0] + [s["targets/left/index"].size for s in samples]))


def _read_variant(path: Path, kind: str, order: np.ndarray) -> float:
    """Mean ms to read and decode one sample's view into what the Dataset returns
    (dataset objects opened once, as CacheDataset does)."""
    with h5py.File(path, "r") as f:
        if kind == "sparse":
            index_ds, rho_ds, off = f["index"], f["rho"], f["offsets"][:]
        else:
            ds = f["x"]
        t0 = time.perf_counter()
        for i in order:
            if kind == "images":
                np.divide(ds[i], np.float32(255), dtype=np.float32)
            elif kind == "dense":
                rho = ds[i]
                _ = rho > 0
            else:
                a, b = int(off[i]), int(off[i + 1])
                rho = np.zeros(H * W, np.float32)
                rho[index_ds[a:b].astype(np.intp)] = rho_ds[a:b]
                _ = rho > 0
        return (time.perf_counter() - t0) / len(order) * 1000


def layout(cache: Path, tmp: Path) -> None:
    with open_cache(cache) as c:
        samples = [c.read(i) for i in range(min(40, len(c)))]
    order = np.random.default_rng(0).permutation(len(samples))
    density = np.mean([s["targets/left/index"].size for s in samples]) / (H * W)
    print(
        f"(a) layout, one view of {len(samples)} synthetic samples at {H}x{W} (target density {100 * density:.0f}%), random order:"
    )
    variants = [
        ("targets", "dense", "dense float32, gzip 4", dict(compression="gzip", compression_opts=4)),
        ("targets", "dense", "dense float32, lzf", dict(compression="lzf")),
        ("targets", "dense", "dense float32, no filter", {}),
        ("targets", "sparse", "sparse index+rho, no filter", {}),
        ("targets", "sparse", "sparse index+rho, shuffle+lzf", dict(compression="lzf", shuffle=True)),
        ("images", "images", "image uint8, no filter", {}),
        ("images", "images", "image uint8, lzf", dict(compression="lzf")),
        ("images", "images", "image uint8, gzip 1", dict(compression="gzip", compression_opts=1)),
    ]
    for what, kind, label, filters in variants:
        path = tmp / f"layout_{label.replace(' ', '_').replace(',', '').replace('+', '_')}.h5"
        _write_variant(path, samples, kind, filters)
        ms = min(_read_variant(path, kind, order) for _ in range(3))
        size = path.stat().st_size / len(samples) / 1024
        print(f"    {what:7s} {label:32s} {ms:6.2f} ms/view  {size:7.0f} KiB/view")


# --- (b), (c) build and size ---------------------------------------------------------------


def dataset_bytes(path: Path) -> dict[str, int]:
    out: dict[str, int] = {}
    with open_cache(path, structure=False) as c:
        c.h5.visititems(
            lambda name, obj: (
                out.__setitem__(name, obj.id.get_storage_size()) if isinstance(obj, h5py.Dataset) else None
            )
        )
    return out


def sizes(cache: Path, label: str) -> float:
    """Print and return the bytes per sample of ``cache``."""
    parts = dataset_bytes(cache)
    with open_cache(cache) as c:
        n = len(c)
        targets = [int(c.offsets(v)[-1]) / n for v in ("left", "right")]
    images = parts["left"] + parts["right"]
    sparse = sum(v for k, v in parts.items() if k.startswith("targets/"))
    other = sum(parts.values()) - images - sparse
    per = os.path.getsize(cache) / n
    print(
        f"    {label}: {per / 2**20:.3f} MiB per frame in the file = images {images / n / 1024:.0f} KiB + targets "
        f"{sparse / n / 1024:.0f} KiB ({targets[0]:,.0f} + {targets[1]:,.0f} target pixels, "
        f"{100 * np.mean(targets) / (H * W):.0f}% of {H}x{W}) + tables {other / n / 1024:.1f} KiB"
    )
    return (images + sparse + other) / n


def build_rates(synth: SynthConfig, out: Path) -> Path:
    raw, annotated = synth.root.raw, synth.root.annotated
    print("(b) build rate, 100-frame synthetic drive at 256x512 (child process, start-up included):")
    print(f"    CPU available now: 2 processes do {cpu_scaling():.2f}x the work of 1 ({load()})")
    for source, frames in (("annotated", 90), ("raw", 100)):
        for jobs in (1, 2):
            path = out / f"{source}.h5"
            extra = ["--annotated", str(annotated)] if source == "annotated" else []
            seconds = kittiprep_cache(
                ["--raw", str(raw), "--out", str(path), "--source", source, "--jobs", str(jobs), *extra]
            )
            print(
                f"    --source {source:9s} --jobs {jobs}: {frames} frames in {seconds:5.1f} s = {frames / seconds:5.1f} frames/s  ({load()})"
            )
    return out / "annotated.h5"


def size_report(synth_cache: Path, raw_cache: Path, sample: Path, out: Path) -> None:
    print("(c) size per frame at 256x512:")
    per_synth = sizes(synth_cache, "synthetic, annotated")
    sizes(raw_cache, "synthetic, raw LiDAR ")
    per_real = None
    if (sample / "raw").is_dir():
        real = out / "real.h5"
        kittiprep_cache(
            [
                "--raw",
                str(sample / "raw"),
                "--annotated",
                str(sample / "data_depth_annotated"),
                "--out",
                str(real),
                "--jobs",
                "1",
            ]
        )
        with open_cache(real) as c:
            counts = [int(c.offsets(v)[-1]) for v in ("left", "right")]
        # One sample cannot amortise the chunks of the tables and targets: count the bytes.
        per_real = 2 * 3 * H * W + 8 * sum(counts) + 3 * 1024
        print(
            f"    real KITTI 0001/5, annotated: {per_real / 2**20:.3f} MiB per frame = images 768 KiB + targets "
            f"{8 * sum(counts) / 1024:.0f} KiB ({counts[0]:,} + {counts[1]:,} target pixels, "
            f"{100 * np.mean(counts) / (H * W):.0f}% of {H}x{W}) + tables ~3 KiB"
        )
    else:
        print(f"    real sample not found at {sample}: skipped")
    for label, per in (("synthetic density", per_synth), ("real-frame density", per_real)):
        if per is None:
            continue
        print(
            f"    eigen_zhou train at {label}: {EIGEN_ZHOU_FRAMES:,} distinct stereo frames x {per / 2**20:.2f} MiB = "
            f"{EIGEN_ZHOU_FRAMES * per / 2**30:.1f} GiB  (one sample per line, {EIGEN_ZHOU_LINES:,}: {EIGEN_ZHOU_LINES * per / 2**30:.1f} GiB)"
        )


# --- (d) read rate -------------------------------------------------------------------------


class _AllocateOnly(torch.utils.data.Dataset):
    """Batches of the contract's shapes that are only allocated (the loader's own ceiling)."""

    def __init__(self, ds: CacheDataset) -> None:
        self.ds = ds

    def __len__(self) -> int:
        return len(self.ds)

    def __getitem__(self, indices):
        batch = self.ds._allocate(len(indices), shared=torch.utils.data.get_worker_info() is not None)
        for t in batch.values():
            t.zero_()  # touch the pages, as decoding does
        return batch


def _rate(ds, n: int, batched: bool) -> float:
    best = 0.0
    for _ in range(3):
        sampler = RandomSampler(ds, replacement=True, num_samples=n)
        if batched:
            loader = DataLoader(ds, batch_size=None, sampler=BatchSampler(sampler, 8, False), num_workers=2)
        else:
            loader = DataLoader(ds, batch_size=8, sampler=sampler, num_workers=2)
        it = iter(loader)
        next(it)  # workers started and warm
        t0, seen = time.perf_counter(), 0
        for batch in it:
            seen += len(batch["index"])
        best = max(best, seen / (time.perf_counter() - t0))
    return best


def read_rates(cache: Path, n: int = 1200) -> None:
    torch.set_num_threads(1)
    ds = CacheDataset(cache)
    print(f"(d) read rate, CPU available now: 2 processes do {cpu_scaling():.2f}x the work of 1")
    print(f"    {len(ds)}-sample cache at {H}x{W} ({os.path.getsize(cache) / 2**20:.0f} MiB, in the page cache):")
    t0 = time.perf_counter()
    for i in np.random.default_rng(0).integers(0, len(ds), 300):
        ds[int(i)]
    print(f"    CacheDataset, one process:                 {300 / (time.perf_counter() - t0):6.0f} samples/s")
    print(f"    DataLoader batch 8, 2 workers, shuffled:   {_rate(ds, n, False):6.0f} samples/s (best of 3, {load()})")
    print(f"    same, index-list batches (BatchSampler):   {_rate(ds, n, True):6.0f} samples/s (best of 3, {load()})")
    print(
        f"    ceiling: batches only allocated, no read:  {_rate(_AllocateOnly(ds), n, True):6.0f} samples/s (best of 3, {load()})"
    )
    batch = ds._allocate(8, shared=False)
    per_sample = sum(t.numel() * t.element_size() for t in batch.values()) / 8
    t0 = time.perf_counter()
    for _ in range(20):
        for t in ds._allocate(8, shared=True).values():
            t.zero_()
    shm = (time.perf_counter() - t0) / 160 * 1000
    print(
        f"    a sample is {per_sample / 2**20:.2f} MiB of tensors; allocating and touching it in shared memory "
        f"costs {shm:.2f} ms here"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--data", type=Path, default=REPO / "data" / "bench")
    parser.add_argument("--sample", type=Path, default=REPO.parent / "shared" / "kitti_sample")
    parser.add_argument(
        "--skip-build", action="store_true", help="reuse the caches of a previous run for (a), (c), (d)"
    )
    args = parser.parse_args()
    synth = SynthConfig(out=args.data / "synth100", frames=100, seed=0, drive="9100")
    if not DrivePaths.in_raw(synth.root.raw, synth.date, synth.drive_name).scan(99).exists():
        print("generating the 100-frame synthetic drive (once) ...")
        generate(dataclasses.replace(synth, overwrite=True), progress=False)
    out = args.data / "cache"
    out.mkdir(parents=True, exist_ok=True)
    cache = out / "annotated.h5" if args.skip_build and (out / "annotated.h5").exists() else build_rates(synth, out)
    with tempfile.TemporaryDirectory(dir=args.data) as tmp:
        layout(cache, Path(tmp))
    size_report(cache, out / "raw.h5", args.sample, out)
    read_rates(cache)


if __name__ == "__main__":
    main()
