"""Test images named by a cache: its frame ids, with the full-resolution truth."""

from __future__ import annotations

import json
from pathlib import Path

import h5py

from kittiprep.errors import KittiFormatError
from semidepth.evaluation.run import EvalItem


def items_from_cache(cache: Path, raw: Path | None = None, annotated: Path | None = None, truth: Path | None = None) -> tuple[list[EvalItem], list[str]]:
    """The cache's frames as evaluation items (left image, annotated map at full size).

    Evaluation uses the ground truth at its own resolution, as the protocol asks, so
    the cache only says *which* frames: ``raw`` and ``annotated`` default to the roots
    recorded in the cache's configuration.
    """
    if not cache.is_file():
        raise FileNotFoundError(f"{cache}: cache not found")
    with h5py.File(cache, "r") as f:
        config = json.loads(f.attrs.get("config", "{}"))
        dates = [d.decode() for d in f["frame_id/date"][()]]
        drives = [d.decode() for d in f["frame_id/drive"][()]]
        frames = [int(x) for x in f["frame_id/frame"][()]]
    raw = raw or (Path(config["raw"]) if config.get("raw") else None)
    annotated = annotated or (Path(config["annotated"]) if config.get("annotated") else None)
    if raw is None or annotated is None:
        raise ValueError(f"{cache}: give --raw and --annotated (the cache does not record them)")
    items, missing = [], []
    for date, drive, frame in zip(dates, drives, frames):
        image = raw / date / drive / "image_02" / "data" / f"{frame:010d}.png"
        if not image.is_file():
            raise KittiFormatError(image, "image of a cached frame does not exist")
        gt = next((g for s in ("train", "val") if (g := annotated / s / drive / "proj_depth" / "groundtruth" / "image_02" / f"{frame:010d}.png").is_file()), None)
        name = f"{date}/{drive} {frame}"
        if gt is None:
            missing.append(name)
            continue
        dense = truth / drive / "depth" / "image_02" / f"{frame:010d}.png" if truth else None
        items.append(EvalItem(name, image, gt, dense if dense is not None and dense.is_file() else None))
    return items, missing
