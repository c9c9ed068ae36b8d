"""``kittiprep cache``: plan, compute samples in parallel, write them in order.

Workers (joblib, ``--jobs``) compute chunks of consecutive samples and return them; the
parent writes them in sample order through :class:`kittiprep.cache.writer.CacheWriter`,
so the same inputs give the same bytes in every dataset whatever the job count, and a
killed build resumes where its last flush left it.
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


def check_output(out: Path, overwrite: bool) -> None:
    """Refuse an output that is a folder, or an existing one without ``overwrite``."""
    if out.is_dir():
        raise KittiFormatError(out, "output path is a folder; expected a file name such as data.h5")
    if out.exists() and not overwrite:
        raise FileExistsError(f"{out}: cache already exists (use --overwrite to replace it)")


def root_attributes(cfg: CacheConfig, plan: BuildPlan) -> dict:
    """The self-description written into every cache file."""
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
    """Write the samples of ``plan`` to ``out`` (resuming a matching ``out.partial``).

    One run at a time writes ``out``: it holds ``<out>.lock`` (:mod:`kitbase.run_lock`).

    Raises:
        KittiFormatError, ValueError: bad input found while decoding; the temporary file is
            removed, so nothing is left behind. Any other interruption keeps it for a rerun.
        OutputLockedError: another live run is writing ``out``.
        DiskFullError: the disk filled up (one line naming ``out``); ``out`` is not written,
            the temporary file keeps the samples written so far for the rerun.
    """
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
    todo = [
        (s, plan.drives[s.ref.drive]) for s in after_prefix(plan.samples, writer.done)
    ]  # each task carries its drives only
    work = partial(_make_chunk, cfg.height, cfg.width, (cfg.raw, cfg.annotated), cfg.target_resize)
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
        with contextlib.suppress(
            OSError
        ):  # closing a file on a full disk fails too: the first error is the one to report
            writer.close()
    return CacheSummary(
        out,
        writer.done,
        writer.resumed_from,
        dict(plan.missing),
        plan.selection,
        time.perf_counter() - t0,
        out.stat().st_size,
        plan_notices(plan),
    )


def _make_chunk(height: int, width: int, roots: tuple, target_resize: str, chunk: list[tuple]) -> list:
    """The payloads of one chunk of ``(sample, its drive's context)`` (in a worker)."""
    return make_samples([s for s, _ in chunk], {s.ref.drive: c for s, c in chunk}, height, width, roots, target_resize)


def plan_notices(plan: BuildPlan) -> list[str]:
    """``<drive>: <notice>`` of the drives projected differently (no usable OXTS)."""
    return [
        f"{d}: {c.lidar.inputs.notice}"
        for d, c in sorted(plan.drives.items())
        if c.lidar is not None and c.lidar.inputs is not None and c.lidar.inputs.notice
    ]


def refuse_skips(plan: BuildPlan, cfg: CacheConfig) -> None:
    """``--strict``: a selected frame left out for a missing input is an error naming the first.

    Raises:
        KittiFormatError: some frame is skipped (the split file, or the raw root, is named).
    """
    if plan.missing:
        key, reason = next(iter(plan.missing.items()))
        raise KittiFormatError(
            cfg.split or cfg.raw,
            f"{len(plan.missing)} of its {len(plan.missing) + len(plan.samples)} "
            f"selected frames would be skipped (the first: {key}, {reason}); "
            "--strict refuses any skip",
        )


def build_cache(cfg: CacheConfig, progress: bool = True, strict: bool = False) -> CacheSummary:
    """Build the cache described by ``cfg``; a selected frame without its inputs is skipped and
    listed (a partial download stays usable), or with ``strict`` refused before anything is written.

    Raises:
        KittiFormatError: bad input (see :func:`kittiprep.cache.plan.make_plan`); the
            output's folder is created where missing.
        FileExistsError: the output exists and ``overwrite`` is off.
        ValueError: no selected frame has targets.
    """
    check_output(cfg.out, cfg.overwrite)
    plan = make_plan(cfg)
    if strict:
        refuse_skips(plan, cfg)
    cfg.out.parent.mkdir(parents=True, exist_ok=True)
    return write_plan(cfg, plan, cfg.out, cfg.n_jobs, progress)
