"""The target density a cache will have, measured before it is built (``kittiprep inspect``).

A sparse map shrunk by the ``zbuffer`` rule keeps a target pixel wherever one source point
lands, so its density rises as the resolution falls (KITTI's annotated map of
2011_09_26_drive_0001 frame 5: 19.5% at full size, 33% at 256 x 512, 45% at 128 x 256), by
how much depends on how the points cluster, which no single figure captures; ``nearest``
keeps the source's density. So the density is measured, not modelled: a few of the frames
the cache would hold, evenly spaced, are made into samples by the cache's own code
(:func:`kittiprep.cache.plan.make_plan`, :func:`kittiprep.cache.sample.make_samples`) at
the asked resolution and rule, and their targets counted.
"""

from __future__ import annotations

import tempfile
from dataclasses import replace
from pathlib import Path

from kittiprep.cache.config import CacheConfig
from kittiprep.cache.schema import VIEWS, sparse_names
from kittiprep.io.splits import FrameRef, split_line

DENSITY_FRAMES = 3  # frames measured: a frame's density varies by a few percent along a drive


def measured_density(cfg: CacheConfig, frames: list[FrameRef], count: int = DENSITY_FRAMES) -> tuple[float, int]:
    """The mean share of target pixels per view of ``count`` of ``frames`` (evenly spaced), made
    as ``cfg`` would make them (its ``split`` and ``drives`` are replaced by those frames).

    Returns:
        (density, frames measured); (0.0, 0) without frames.

    Raises:
        KittiFormatError: a frame's inputs are unreadable (naming the file).
    """
    from kittiprep.cache.plan import make_plan
    from kittiprep.cache.sample import make_samples

    if not frames or count < 1:
        return 0.0, 0
    step = max(1, len(frames) // count)
    chosen = frames[step // 2 :: step][:count]
    with tempfile.TemporaryDirectory() as tmp:
        split = Path(tmp) / "frames.txt"
        split.write_text("".join(split_line(f) + "\n" for f in chosen))
        plan = make_plan(replace(cfg, split=split, drives=()))
        payloads = make_samples(
            list(plan.samples), plan.drives, cfg.height, cfg.width, (cfg.raw, cfg.annotated), cfg.target_resize
        )
    targets = sum(p[sparse_names(v)[0]].size for p in payloads for v in VIEWS)
    return targets / (len(payloads) * len(VIEWS) * cfg.height * cfg.width), len(payloads)
