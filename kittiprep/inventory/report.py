"""What an :class:`~kittiprep.inventory.scan.Inventory` means for the stages: the frames each
can use (with the reasons the others cannot, in the words the stages record), the disk a
cache will take, and the one-screen text and JSON of ``kittiprep inspect``."""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

from kittiprep.cache.schema import MEASURED_TARGET_FRACTION, cache_bytes, sample_bytes
from kittiprep.cache.source import TargetSource
from kittiprep.inventory.scan import DriveFacts, Inventory
from kittiprep.io.frame_selection import ANNOTATED_MISSING, DRIVE_MISSING, projected_missing
from kittiprep.io.layout import COLOR_CAMS
from kittiprep.io.splits import FrameRef, Split
from kittiprep.raw_drive import NO_PACKET, NO_PACKET_HINT, frame_gaps

STAGES = ("project", "audit-occlusions", "cache annotated", "cache raw", "evaluate")
MAX_GAP_LINES = 12


def _lacks(facts: DriveFacts | None, ref: FrameRef, stage: str, inv: Inventory) -> str:
    """What ``stage`` lacks for frame ``ref`` ("" where it can use it); ``evaluate`` needs the cameras
    the frame's split lines name (``ref.cams``), the other stages both colour cameras."""
    if facts is None:
        return DRIVE_MISSING
    frame = ref.frame
    cams = ref.cams if stage == "evaluate" else COLOR_CAMS
    images = {c: facts.images[c] for c in cams}
    lidar = stage in ("project", "audit-occlusions") or (stage == "cache raw" and inv.projected_root is None)
    if lidar:
        why = frame_gaps(frame, facts.scans, images, None if facts.oxts_unusable else facts.oxts)
    else:
        why = frame_gaps(frame, facts.scans | {frame}, images, None)  # the scan is not needed
    lacking = why.split(", ") if why else []
    if stage == "cache raw" and inv.projected_root is not None:
        maps = facts.projected
        lacking += [projected_missing(c) for c in COLOR_CAMS if maps is None or frame not in maps[c]]
    if stage in ("audit-occlusions", "cache annotated", "evaluate"):
        if facts.annotated is None or any(frame not in facts.annotated[c] for c in cams):
            lacking.append(ANNOTATED_MISSING)
    return ", ".join(lacking)


@dataclass(frozen=True)
class StageUse:
    """How many of the selected frames a stage can use, and why the others not."""

    stage: str
    usable: int
    reasons: dict[str, int]


def stage_use(inv: Inventory, frames: list[FrameRef]) -> list[StageUse]:
    """Per stage (those whose inputs were given: annotated maps for audit, cache annotated, evaluate)."""
    needs_maps = ("audit-occlusions", "cache annotated", "evaluate")
    stages = [s for s in STAGES if inv.annotated_root is not None or s not in needs_maps]
    out = []
    for stage in stages:
        whys = [_lacks(inv.drives.get(ref.drive), ref, stage, inv) for ref in frames]
        reasons = Counter(r for why in whys if why for r in why.split(", "))
        out.append(StageUse(stage, whys.count(""), dict(sorted(reasons.items()))))
    return out


def cache_stages(source: str) -> tuple[str, ...]:
    """The stages of :data:`STAGES` whose inputs a cache of ``source`` reads: ``cache annotated``
    (the annotated maps) and ``cache raw`` (the LiDAR)."""
    src = TargetSource(source)
    return (*(("cache annotated",) if src.needs_annotated else ()), *(("cache raw",) if src.uses_lidar else ()))


def cached_refs(inv: Inventory, frames: list[FrameRef], source: str) -> list[FrameRef]:
    """The ``frames`` a cache of ``source`` can hold: those every one of its :func:`cache_stages` can use."""
    stages = cache_stages(source)
    if "cache annotated" in stages and inv.annotated_root is None:
        raise ValueError(f"source {source!r} reads the annotated maps: give their root (--annotated)")
    return [ref for ref in frames if not any(_lacks(inv.drives.get(ref.drive), ref, s, inv) for s in stages)]


def cache_frames(inv: Inventory, frames: list[FrameRef], source: str) -> int:
    """How many of ``frames`` a cache of ``source`` can hold (:func:`cached_refs`)."""
    return len(cached_refs(inv, frames, source))


def all_frames(inv: Inventory) -> list[FrameRef]:
    """Every frame of every drive, as a split would name them."""
    return [FrameRef(f.date, f.name, k) for f in inv.drives.values() for k in sorted(f.frames)]


def cache_disk(n_samples: int, height: int, width: int, source: str, density: tuple[float, int] | None = None) -> dict:
    """Bytes of a cache of ``n_samples`` at ``height x width``: estimated at ``density`` (``(share, frames)``
    of :func:`kittiprep.cache.plan.measured_density`), else at the share measured on the real frame
    at 256 x 512 (of the annotated maps, or raw LiDAR for the LiDAR sources); and the bound with every
    pixel a target."""
    if density is None or density[1] == 0:
        fraction, measured = MEASURED_TARGET_FRACTION["raw" if TargetSource(source).uses_lidar else "annotated"], 0
    else:
        fraction, measured = density
    total = cache_bytes(n_samples, height, width, fraction * height * width)
    per = total / n_samples if n_samples else sample_bytes(height, width, fraction * height * width)
    return {
        **{"samples": n_samples, "height": height, "width": width, "source": source},
        "bytes_per_sample": round(per),
        "estimate_bytes": round(total),
        "upper_bound_bytes": round(cache_bytes(n_samples, height, width, height * width)),
        "target_fraction": round(fraction, 4),
        "density_frames": measured,
    }


def _gap_line(f: DriveFacts, annotated_asked: bool) -> str | None:
    parts = []
    if f.ext_error:
        parts.append(f.ext_error)
    gaps = f.gaps()
    if gaps:
        counts = Counter(r for reason in gaps.values() for r in reason.split(", "))
        some = sorted(gaps)
        frames = f" (frames {', '.join(map(str, some[:4]))}{' ...' if len(some) > 4 else ''})"
        parts.append(", ".join(f"{k} {v}" for k, v in sorted(counts.items())) + frames)
    if f.oxts_unusable:
        parts.append(f"{f.oxts_unusable}: projected without motion compensation")
    if f.header_problems:
        parts.append(f"{len(f.header_problems)} bad image headers (first: {f.header_problems[0]})")
    if annotated_asked and (f.annotated is None or not any(f.annotated.values())):
        parts.append("no annotated maps")
    return f"{f.name}: " + "; ".join(parts) if parts else None


def _gib(n: float) -> str:
    return f"{n / 2**30:,.1f} GiB" if n >= 2**30 else f"{n / 2**20:,.1f} MiB"


def _per_cam(frames: dict[int, set[int]] | None) -> dict[str, int] | None:
    return None if frames is None else {str(c): len(frames[c]) for c in COLOR_CAMS}


def to_json(inv: Inventory, split: Split | None, uses: list[StageUse], disk: dict) -> dict:
    """Everything :func:`render` shows, in full (every gap of every drive)."""
    drives = [
        {
            **{"date": f.date, "drive": f.name, "frames": len(f.frames), "scans": len(f.scans)},
            "images": _per_cam(f.images),
            "image_ext": None if f.ext_error else f.image_ext,
            "image_ext_error": f.ext_error or None,
            "image_sizes": {str(c): [list(s) for s in f.sizes.get(c, [])] for c in COLOR_CAMS},
            "oxts": None if f.oxts is None else len(f.oxts),
            "oxts_unusable": f.oxts_unusable or None,
            "missing": {str(k): v for k, v in f.gaps().items()},
            "header_problems": f.header_problems,
            "annotated": _per_cam(f.annotated),
            "annotated_subset": f.annotated_subset,
            "projected": _per_cam(f.projected),
        }
        for f in inv.drives.values()
    ]
    s = split
    split_facts = s and {"path": str(s.path), "format": s.format, "lines": s.lines, "frames": len(s.frames)}
    return {
        "root": str(inv.root),
        "annotated": str(inv.annotated_root) if inv.annotated_root else None,
        "projected": str(inv.projected_root) if inv.projected_root else None,
        "headers_read": "every image" if inv.all_headers else "first and last image per camera and drive",
        "dates": {
            d.date: {
                "drives": sum(1 for f in inv.drives.values() if f.date == d.date),
                "calib_missing": d.calib_missing,
                "calib_error": d.calib_error or None,
                "image_size": list(d.image_size) if d.image_size else None,
                "fx": d.fx,
            }
            for d in inv.dates.values()
        },
        "drives": drives,
        "split": split_facts,
        "stages": {u.stage: {"usable": u.usable, "not_usable": u.reasons} for u in uses},
        "cache_disk": disk,
    }


def render(inv: Inventory, split: Split | None, uses: list[StageUse], disk: dict) -> str:
    """One screen: per date, the drives with gaps, the stages' usable frames, the cache's disk."""
    facts = list(inv.drives.values())
    n_frames = sum(len(f.frames) for f in facts)
    lines = [
        f"inspect: {inv.root}",
        f"  {len(inv.dates)} dates, {len(facts)} drives, {n_frames:,} frames "
        f"(scans {sum(len(f.scans) for f in facts):,}, "
        + ", ".join(f"image_0{c} {sum(len(f.images[c]) for f in facts):,}" for c in COLOR_CAMS)
        + ")",
        f"  {'date':<11} {'drives':>6} {'frames':>8}  {'image size':<16} {'calibration':<24} images",
    ]
    for d in inv.dates.values():
        mine = [f for f in facts if f.date == d.date]
        sizes = sorted({s for f in mine for c in COLOR_CAMS for s in f.sizes.get(c, [])})
        exts = Counter("?" if f.ext_error else f.image_ext for f in mine)
        calib = f"fx {d.fx:.4f}, {d.image_size[0]}x{d.image_size[1]}" if d.image_size else "unreadable"
        if d.calib_missing:
            calib += f" (missing {', '.join(n.removeprefix('calib_').removesuffix('.txt') for n in d.calib_missing)})"
        lines.append(
            f"  {d.date:<11} {len(mine):>6} {sum(len(f.frames) for f in mine):>8,}  "
            f"{', '.join(f'{w}x{h}' for w, h in sizes) or '-':<16} {calib:<24} "
            + ", ".join(f"{k} {v}" for k, v in sorted(exts.items()))
        )
        if d.calib_error:
            lines.append(f"    calibration: {d.calib_error}")
    gap_lines = [g for f in facts if (g := _gap_line(f, inv.annotated_root is not None))]
    lines.append(f"  drives with gaps or problems: {len(gap_lines)}")
    lines += [f"    {g}" for g in gap_lines[:MAX_GAP_LINES]]
    if len(gap_lines) > MAX_GAP_LINES:
        lines.append(f"    ... and {len(gap_lines) - MAX_GAP_LINES} more (--json lists all)")
    for kind, root in (("annotated", inv.annotated_root), ("projected", inv.projected_root)):
        if root is not None:
            with_maps = [f for f in facts if getattr(f, kind) is not None]
            subsets = sorted(Counter(f.annotated_subset for f in with_maps).items())
            subsets = f" ({', '.join(f'{k} {v}' for k, v in subsets)})" if kind == "annotated" else ""
            lines.append(
                f"  {kind} maps ({root}): {len(with_maps)} of {len(facts)} drives{subsets}, "
                f"{sum(len(getattr(f, kind)[2]) for f in with_maps):,} frames (image_02)"
            )
    what = f"split {split.path} ({len(split.frames):,} frames, {split.lines:,} lines)" if split else ""
    what = what or f"all {n_frames:,} frames"
    lines.append(f"  frames each stage can use (evaluate: with every image their lines name), of {what}:")
    for u in uses:
        why = ", ".join(f"{k} {v:,}" for k, v in u.reasons.items())
        lines.append(f"    {u.stage:<17} {u.usable:>8,}" + (f"   not: {why}" if why else ""))
    if any(NO_PACKET in u.reasons for u in uses):
        lines.append(f"    ({NO_PACKET_HINT})")
    n = disk.get("density_frames", 0)
    origin = f"measured on {n} of its frame{'s' if n > 1 else ''} at {disk['height']}x{disk['width']}"
    origin = origin if n else "the real frame's at 256x512"
    lines.append(
        f"  cache ({disk['source']}, {disk['height']}x{disk['width']}): {disk['samples']:,} samples x "
        f"{disk['bytes_per_sample'] / 2**20:.2f} MiB = {_gib(disk['estimate_bytes'])} "
        f"(target density {100 * disk['target_fraction']:.1f}%, {origin}; "
        f"at most {_gib(disk['upper_bound_bytes'])})"
    )
    headers = "headers of each camera's first and last image (--all-headers: every image)"
    headers = "every image's header" if inv.all_headers else headers
    made = f", {disk['density_frames']} frames made as the cache makes them" if disk.get("density_frames") else ""
    lines.append(f"  read: folder listings, {headers}{made}")
    return "\n".join(lines)
