"""The target density a cache will have, measured before it is built (``kittiprep inspect``).

Under the ``zbuffer`` rule density rises as the resolution falls, by an amount that depends on
how the points cluster; so a few frames are made into samples by the cache's own code and counted.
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
    """``(density, frames measured)``: the mean share of target pixels per view of ``count`` of
    ``frames`` (evenly spaced), made as ``cfg`` would make them; (0.0, 0) without frames."""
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
        payloads = make_samples(list(plan.samples), plan.drives, cfg)
    targets = sum(p[sparse_names(v)[0]].size for p in payloads for v in VIEWS)
    return targets / (len(payloads) * len(VIEWS) * cfg.height * cfg.width), len(payloads)
