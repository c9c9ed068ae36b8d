"""A mini KITTI mirror: synthetic drives under the real names and days a split file names.

Each drive, on its day's rig, holds ``frames_per_drive`` of the frames named there (the closest
together, under their real indices), with the ``map_window`` scans around each; its annotated
maps go where KITTI's depth release files it. The split files are written again under
``ROOT/splits/``, cut to the frames held, so ``python -m pipelines kitti`` reads the mirror as it
reads KITTI; ``ROOT/mirror.json`` says what was generated from what. Options: ``.jpg`` images,
scans removed from the middle of drives (gaps as in real sync drives, the frame's maps too).
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from dataclasses import asdict, dataclass, replace
from functools import partial
from pathlib import Path

from kitbase.atomic import write_bytes_atomic
from kitbase.console import positive_int
from kitbase.options import option
from kittiprep import __version__
from kittiprep.io.images import png_to_jpeg
from kittiprep.io.layout import DrivePaths, SynthRoot, depth_subset
from kittiprep.io.splits import FrameRef, parse_split_text, read_split
from kittiprep.io.text import read_text
from kittiprep.stage_runner import run_chunks
from kittiprep.synth.annotate import WINDOW
from kittiprep.synth.config import NO_CARS
from kittiprep.synth.kitti_calib import DAYS, check_date


@dataclass(frozen=True)
class MirrorConfig:
    """What ``kittiprep synth-mirror`` generates (each field is one of its flags): ``drives_per_date``
    keeps the first drives of each day by name (None: all); ``drop_scans`` are removed one per drive
    in turn, never a named frame's; the drives' seeds derive from ``seed`` and their names."""

    out: Path = option(help="the mirror's root (raw/, data_depth_annotated/, truth/, splits/, mirror.json)")
    splits: tuple[Path, ...] = option(
        name="--split", metavar="SPLIT", append=True, help="a split file (repeat for train and test splits)"
    )
    frames_per_drive: int = option(2, read=positive_int, help="named frames each drive holds (default {default})")
    drives_per_date: int | None = option(
        None, read=positive_int, help="at most this many drives per day, the first by name (default all)"
    )
    map_window: int = option(
        WINDOW,
        help="scans accumulated on each side of an annotated map (default {default}, KITTI's; 1 generates ~4x faster)",
    )
    jpg: bool = option(False, switch=True, help="images as .jpg (quality 92, as monodepth2's users convert KITTI)")
    drop_scans: int = option(0, help="scans to remove from the middle of drives (gaps as in real sync drives)")
    seed: int = option(0, help=None)
    jobs: int = option(0, help="drives generated at once (0 = all cores)")
    overwrite: bool = option(False, switch=True, help="replace drives that exist")
    moving_vehicles: bool = option(True, name="--no-moving-vehicles", switch=False, help=NO_CARS)

    def __post_init__(self) -> None:
        object.__setattr__(self, "out", Path(self.out))
        object.__setattr__(self, "splits", tuple(Path(p) for p in self.splits))
        if not self.splits:
            raise ValueError("splits: expected at least one split file")
        targets = [SynthRoot(self.out).split_file(p) for p in self.splits]
        if len(set(targets)) != len(targets):
            raise ValueError(
                f"splits: two split files would be written to the same place under {self.out / 'splits'} "
                "(give files whose <folder>/<name> differ)"
            )
        if self.frames_per_drive < 1:
            raise ValueError(f"frames_per_drive: expected a positive count, got {self.frames_per_drive}")
        if self.drives_per_date is not None and self.drives_per_date < 1:
            raise ValueError(f"drives_per_date: expected a positive count or None, got {self.drives_per_date}")
        if not 0 <= self.map_window <= WINDOW:
            raise ValueError(f"map_window: expected 0..{WINDOW}, got {self.map_window}")
        if self.drop_scans < 0 or self.seed < 0 or self.jobs < 0:
            got = f"{self.drop_scans}, {self.seed}, {self.jobs}"
            raise ValueError(f"drop_scans, seed, jobs: expected non-negative integers, got {got}")

    @property
    def root(self) -> SynthRoot:
        return SynthRoot(self.out)


@dataclass(frozen=True)
class MirrorDrive:
    """One drive of the mirror: the named ``frames`` it holds (sorted), generated ``first_frame ..
    first_frame + count - 1``, its maps' ``subset``, world ``seed`` and the scans ``dropped`` after."""

    date: str
    name: str
    frames: tuple[int, ...]
    first_frame: int
    count: int
    subset: str
    seed: int
    dropped: tuple[int, ...] = ()

    @property
    def number(self) -> str:
        return DrivePaths(Path(self.name)).drive


def _closest_run(frames: list[int], n: int, window: int) -> list[int]:
    """The ``n`` consecutive entries of sorted ``frames`` spanning the fewest indices (earliest on ties),
    preferring frames that can have an annotated map (index >= ``window``)."""
    usable = [f for f in frames if f >= window] or frames
    if len(usable) <= n:
        return usable
    start = min(range(len(usable) - n + 1), key=lambda i: (usable[i + n - 1] - usable[i], i))
    return usable[start : start + n]


def _seed(seed: int, name: str) -> int:
    return int.from_bytes(hashlib.blake2b(f"{seed}:{name}".encode(), digest_size=4).digest(), "little")


def plan_mirror(cfg: MirrorConfig) -> list[MirrorDrive]:
    """The drives to generate, by day then name; KittiFormatError for a missing or malformed split
    file, ValueError for a day not one of KITTI's five."""
    named: dict[tuple[str, str], dict[int, FrameRef]] = {}
    for path in cfg.splits:
        for ref in read_split(path).frames:
            named.setdefault((ref.date, ref.drive), {}).setdefault(ref.frame, ref)
    drives, per_date = [], {}
    for (date, name), refs in sorted(named.items()):
        check_date(date)
        per_date[date] = per_date.get(date, 0) + 1
        if cfg.drives_per_date is not None and per_date[date] > cfg.drives_per_date:
            continue
        chosen = _closest_run(sorted(refs), cfg.frames_per_drive, cfg.map_window)
        first = max(0, chosen[0] - cfg.map_window)
        subset = next((refs[f].subset for f in chosen if refs[f].subset), None) or depth_subset(name)
        count = chosen[-1] + cfg.map_window - first + 1
        drives.append(MirrorDrive(date, name, tuple(chosen), first, count, subset, _seed(cfg.seed, name)))
    return _with_gaps(drives, cfg.drop_scans)


def _with_gaps(drives: list[MirrorDrive], count: int) -> list[MirrorDrive]:
    """Assign ``count`` scans to remove: one per drive in turn, the middle one of a drive's
    frames that no split names and that are neither its first nor its last."""
    candidates = [
        [f for f in range(d.first_frame + 1, d.first_frame + d.count - 1) if f not in d.frames] for d in drives
    ]
    for c in candidates:
        middle = (c[0] + c[-1]) / 2 if c else 0
        c.sort(key=lambda f, m=middle: (abs(f - m), f))
    dropped: list[list[int]] = [[] for _ in drives]
    while count > 0 and any(candidates):
        for i, c in enumerate(candidates):
            if count and c:
                dropped[i].append(c.pop(0))
                count -= 1
    return [replace(d, dropped=tuple(sorted(g))) for d, g in zip(drives, dropped)]


def _generate_drive(cfg: MirrorConfig, jobs: int, chunk: list[MirrorDrive]) -> list[dict]:
    """Generate a chunk's one drive, then remove its dropped scans and convert its images as ``cfg`` says."""
    from kittiprep.synth.config import SynthConfig
    from kittiprep.synth.drive import generate

    [drive] = chunk
    where = {"out": cfg.out, "drive": drive.number, "date": drive.date, "subset": drive.subset, "seed": drive.seed}
    frames = {"frames": drive.count, "first_frame": drive.first_frame, "map_window": cfg.map_window}
    synth = SynthConfig(**where, **frames, jobs=jobs, overwrite=cfg.overwrite, moving_vehicles=cfg.moving_vehicles)
    summary = generate(synth, progress=False)
    paths = cfg.root.drive(drive.date, drive.name)
    maps = cfg.root.annotated_maps(drive.name, drive.subset)
    for frame in drive.dropped:
        # The depth release is made from the scans: a frame without one has no map either.
        paths.scan(frame).unlink()
        for cam in (2, 3):
            maps.path(cam, frame).unlink(missing_ok=True)
    if cfg.jpg:
        for cam in range(4):
            for frame in range(drive.first_frame, drive.first_frame + drive.count):
                png_to_jpeg(paths.image(cam, frame))
    return [summary]


def _write_splits(cfg: MirrorConfig, drives: list[MirrorDrive]) -> list[dict]:
    """Each split file again under ``ROOT/splits/``, keeping the lines (both sides, comments
    dropped) that name a frame the mirror holds."""
    held = {(d.name, f) for d in drives for f in d.frames}
    out = []
    for path in cfg.splits:
        read_split(path)  # the whole file is valid
        lines = [ln for ln in read_text(path).splitlines() if ln.split() and not ln.lstrip().startswith("#")]
        refs = [parse_split_text(ln, path).frames[0] for ln in lines]
        kept = [ln for ln, ref in zip(lines, refs) if (ref.drive, ref.frame) in held]
        target = cfg.root.split_file(path)
        target.parent.mkdir(parents=True, exist_ok=True)
        write_bytes_atomic(target, ("\n".join(kept) + "\n").encode())
        out.append({"source": str(path.resolve()), "written": str(target), "lines": len(lines), "kept": len(kept)})
    return out


def generate_mirror(cfg: MirrorConfig, progress: bool = True) -> dict:
    """Generate the mirror; returns what ``mirror.json`` records (plus the seconds taken).
    FileExistsError: a drive exists and ``overwrite`` is off (checked before anything is written)."""
    from kittiprep.synth.config import SynthConfig
    from kittiprep.synth.drive import ensure_calibration, existing_drive

    t0 = time.perf_counter()
    drives = plan_mirror(cfg)
    if not cfg.overwrite:
        for d in drives:
            found = existing_drive(SynthConfig(out=cfg.out, drive=d.number, date=d.date))
            if found:
                raise FileExistsError(f"{found[0]}: drive already exists (use --overwrite to replace it)")
    for date in sorted({d.date for d in drives}):
        ensure_calibration(cfg.root.date_dir(date), date)
    n_jobs = max(1, min(cfg.jobs or os.cpu_count() or 1, len(drives)))
    work = partial(_generate_drive, cfg, 1 if n_jobs > 1 else 0)
    opts = {"desc": "synth-mirror", "unit": "drive", "progress": progress, "ordered": True}
    with run_chunks(work, drives, chunk=1, jobs=n_jobs, **opts) as results:
        summaries = [s for part in results for s in part]
    splits, ext = _write_splits(cfg, drives), "jpg" if cfg.jpg else "png"
    records = [
        asdict(d) | {"frames": list(d.frames), "dropped": list(d.dropped), "annotated_frames": s["annotated_frames"]}
        for d, s in zip(drives, summaries)
    ]
    records = [r | {"map_window": cfg.map_window, "image_ext": ext} for r in records]
    earlier = json.loads(cfg.root.manifest.read_text()) if cfg.root.manifest.is_file() else {}
    # A mirror extended by a second run keeps the record of the drives and splits of the first.
    names, written = {r["name"] for r in records}, {s["written"] for s in splits}
    records += [r for r in earlier.get("drives", []) if r["name"] not in names]
    records.sort(key=lambda r: (r["date"], r["name"]))
    splits = [s for s in earlier.get("splits", []) if s["written"] not in written] + splits
    dates = sorted({r["date"] for r in records})
    manifest = {"generator": "kittiprep synth-mirror", "version": __version__, "seed": cfg.seed}
    manifest |= {"frames_per_drive": cfg.frames_per_drive, "drives_per_date": cfg.drives_per_date}
    manifest |= {"map_window": cfg.map_window, "image_ext": ext, "splits": splits}
    days = {
        d: {"image_size": list(DAYS[d].size), "fx": DAYS[d].fx, "stand_ins": list(DAYS[d].stand_ins)} for d in dates
    }
    dropped = [f"{r['date']}/{r['name']} {f}" for r in records for f in r["dropped"]]
    manifest |= {"dates": days, "drives": records, "dropped_scans": dropped}
    write_bytes_atomic(cfg.root.manifest, (json.dumps(manifest, indent=1) + "\n").encode())
    return {**manifest, "seconds": round(time.perf_counter() - t0, 1), "frames": sum(d.count for d in drives)}
