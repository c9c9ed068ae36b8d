"""``kittiprep cache``: plan, compute samples in parallel, write them in order.

The parent writes the workers' chunks in sample order (:class:`~kittiprep.cache.writer.CacheWriter`),
so the same inputs give the same bytes whatever the job count, and a killed build resumes.
"""

from __future__ import annotations

import contextlib
import json
import time
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path

from kitbase.errors import DiskFullError, KittiFormatError, is_disk_full
from kitbase.resize import IMAGE_RULE, INTRINSICS_RULE, RESIZE_RULES, TARGET_RULE
from kitbase.run_lock import lock_path_for, run_lock
from kittiprep import __version__
from kittiprep.cache.config import CacheConfig
from kittiprep.cache.plan import BuildPlan, make_plan
from kittiprep.cache.sample import make_samples
from kittiprep.cache.schema import SCHEMA_VERSION
from kittiprep.cache.writer import CacheWriter
from kittiprep.raw_drive import render_missing
from kittiprep.stage_runner import after_prefix, run_chunks

CHUNK = 4  # samples per worker task: ~4 MB of payload


@dataclass
class CacheSummary:
    """What a build did."""

    out: Path
    samples: int
    resumed_from: int
    missing: dict[str, str] = field(default_factory=dict)  # frame key -> the input it lacks
    selection: dict = field(default_factory=dict)
    seconds: float = 0.0
    bytes: int = 0
    notices: list[str] = field(default_factory=list)  # "<drive>: <notice>" (no usable OXTS)

    def render(self) -> str:
        built = self.samples - self.resumed_from
        fps = built / self.seconds if self.seconds > 0 else 0.0
        lines = [
            f"cache: {self.out}: {self.samples} frames cached, {len(self.missing)} selected frames skipped"
            + (" (listed below; --strict refuses any skip)" if self.missing else ""),
            f"  samples {self.samples}"
            + (f" ({self.resumed_from} kept from an interrupted build)" if self.resumed_from else ""),
            f"  selection: {json.dumps(self.selection)}",
            f"  frames without targets: {len(self.missing)}"
            + (f" ({render_missing(self.missing.items())})" if self.missing else ""),
            *(f"    {k}: {r}" for k, r in list(self.missing.items())[:10]),
        ]
        if len(self.missing) > 10:
            lines.append(f"    ... and {len(self.missing) - 10} more (all listed in the file's 'missing' attribute)")
        per = self.bytes / self.samples if self.samples else 0
        lines.append(f"  size: {self.bytes / 2**20:.1f} MiB ({per / 2**20:.3f} MiB per sample)")
        lines.append(f"  time: {self.seconds:.1f} s ({fps:.1f} samples/s)")
        lines += [f"  notice: {n}" for n in self.notices]
        return "\n".join(lines)


def root_attributes(cfg: CacheConfig, plan: BuildPlan) -> dict:
    split = plan.selection.get("split") or f"drives: {plan.selection.get('drives')}"
    deskew = {d: c.lidar.spec.deskew for d, c in sorted(plan.drives.items()) if c.lidar is not None}
    upstream = {d: c.upstream for d, c in sorted(plan.drives.items()) if c.upstream}
    return {
        "schema_version": SCHEMA_VERSION,
        "package_version": __version__,
        "created_by": "kittiprep cache",
        "source": cfg.source.name,
        "height": cfg.height,
        "width": cfg.width,
        "split": split,
        "config": json.dumps(cfg.resolved(), sort_keys=True),
        "selection": json.dumps(plan.selection, sort_keys=True),
        "missing": json.dumps(plan.missing),
        "image_ext": json.dumps(plan.image_ext, sort_keys=True),
        "n_missing": len(plan.missing),
        "deskew": json.dumps(deskew, sort_keys=True),
        "upstream": json.dumps(upstream, sort_keys=True),
        "target_resize": cfg.target_resize,
        "resize_rule": RESIZE_RULES[cfg.target_resize],
        "image_rule": IMAGE_RULE,
        "intrinsics_rule": INTRINSICS_RULE,
        "target_rule": TARGET_RULE,
    }


def write_plan(cfg: CacheConfig, plan: BuildPlan, out: Path, jobs: int, progress: bool = True) -> CacheSummary:
    """Write the samples of ``plan`` to ``out`` under ``<out>.lock``, resuming a matching ``out.partial``.
    Bad input (KittiFormatError, ValueError) removes the temporary file; any other interruption,
    a full disk (DiskFullError) included, keeps it for a rerun."""
    with run_lock(lock_path_for(out), out):
        try:
            return _write_locked(cfg, plan, out, jobs, progress)
        except OSError as exc:
            if is_disk_full(exc):
                raise DiskFullError(out) from None
            raise


def _write_locked(cfg: CacheConfig, plan: BuildPlan, out: Path, jobs: int, progress: bool) -> CacheSummary:
    t0 = time.perf_counter()
    writer = CacheWriter(out, cfg.height, cfg.width, plan.key, root_attributes(cfg, plan))
    todo = [(s, plan.drives[s.ref.drive]) for s in after_prefix(plan.samples, writer.done)]  # its drives only
    work = partial(_make_chunk, cfg)
    try:
        with run_chunks(
            work, todo, chunk=CHUNK, jobs=jobs, desc="cache", progress=progress, ordered=True, done=writer.done
        ) as results:
            for payloads in results:
                writer.append(payloads)
        writer.commit({"n_samples": writer.done})
    except (KittiFormatError, ValueError):
        writer.abort()
        raise
    finally:
        # closing a file on a full disk fails too: the first error is the one to report
        with contextlib.suppress(OSError):
            writer.close()
    return summarise(plan, out, writer.done, writer.resumed_from, t0, out.stat().st_size)


def summarise(plan: BuildPlan, out: Path, samples: int, resumed_from: int, t0: float, size: int) -> CacheSummary:
    """A finished build's summary (``t0``: its ``time.perf_counter()`` at the start)."""
    seconds = time.perf_counter() - t0
    drives = sorted(plan.drives.items())
    notices = [
        f"{d}: {c.lidar.inputs.notice}" for d, c in drives if c.lidar and c.lidar.inputs and c.lidar.inputs.notice
    ]
    return CacheSummary(out, samples, resumed_from, dict(plan.missing), plan.selection, seconds, size, notices)


def _make_chunk(cfg: CacheConfig, chunk: list[tuple]) -> list:
    return make_samples([s for s, _ in chunk], {s.ref.drive: c for s, c in chunk}, cfg)


def build_cache(cfg: CacheConfig, progress: bool = True, strict: bool = False) -> CacheSummary:
    """Build the cache ``cfg`` describes; a frame without its inputs is skipped and listed (with
    ``strict``, refused before anything is written). FileExistsError: exists, no ``overwrite``."""
    plan = prepare(cfg, strict)
    return write_plan(cfg, plan, cfg.out, cfg.n_jobs, progress)


def prepare(cfg: CacheConfig, strict: bool) -> BuildPlan:
    """The plan, the output checked and its folder created; with ``strict`` a skipped frame is an error."""
    out = cfg.out
    if out.is_dir():
        raise KittiFormatError(out, "output path is a folder; expected a file name such as data.h5")
    if out.exists() and not cfg.overwrite:
        raise FileExistsError(f"{out}: cache already exists (use --overwrite to replace it)")
    plan = make_plan(cfg)
    if strict and plan.missing:
        key, reason = next(iter(plan.missing.items()))
        raise KittiFormatError(
            cfg.split or cfg.raw,
            f"{len(plan.missing)} of its {len(plan.missing) + len(plan.samples)} "
            f"selected frames would be skipped (the first: {key}, {reason}); "
            "--strict refuses any skip",
        )
    cfg.out.parent.mkdir(parents=True, exist_ok=True)
    return plan
