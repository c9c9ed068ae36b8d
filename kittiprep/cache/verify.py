"""``kittiprep verify-cache``: check a cache file against its schema and its checksums.

The structure first (:func:`~kittiprep.cache.file.structure_problems`), then each sample:
readable, its checksum, no NaN/inf, values in range. Each problem names the sample and its frame.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from kittiprep.cache.file import describe_sample, open_cache, require_finished, require_samples, structure_problems
from kittiprep.cache.schema import VIEWS, sparse_names
from kittiprep.geometry.projection import MIN_DEPTH  # not from cache.config: open3d is behind it

RHO_MAX = 1.0 / MIN_DEPTH * (1 + 1e-6)
MAX_LISTED = 50


@dataclass
class VerifyReport:
    """Outcome of :func:`verify_cache`."""

    path: Path
    samples: int = 0
    problems: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.problems

    def render(self) -> str:
        head = f"verify-cache: {self.path}: {self.samples} samples, "
        if self.ok:
            return head + "OK (schema, counts, shapes, values, checksums)"
        lines = [head + f"{len(self.problems)} problem(s)"] + [f"  {p}" for p in self.problems[:MAX_LISTED]]
        if len(self.problems) > MAX_LISTED:
            lines.append(f"  ... and {len(self.problems) - MAX_LISTED} more")
        return "\n".join(lines)


def _values(sample: dict, height: int, width: int) -> list[str]:
    problems = []
    for view in VIEWS:
        index_name, rho_name, _ = sparse_names(view)
        index, rho = np.asarray(sample[index_name]), np.asarray(sample[rho_name])
        if not np.all(np.isfinite(rho)):
            problems.append(f"{view} targets hold NaN or inf")
        elif rho.size and (rho.min() <= 0 or rho.max() > RHO_MAX):
            problems.append(f"{view} inverse depth outside (0, {1 / MIN_DEPTH:g}] 1/m: [{rho.min():g}, {rho.max():g}]")
        if index.size and (index.max() >= height * width or np.any(np.diff(index.astype(np.int64)) <= 0)):
            problems.append(f"{view} target pixels not ascending inside {height}x{width}")
    for name in ("bf", "K_left", "K_right"):
        if not np.all(np.isfinite(sample[name])):
            problems.append(f"{name} holds NaN or inf")
    if not sample["bf"] > 0:
        problems.append(f"bf = {sample['bf']}, expected > 0")
    for name in ("K_left", "K_right"):
        K = np.asarray(sample[name])
        if not (K[0, 0] > 0 and K[1, 1] > 0):
            problems.append(f"{name}: focal lengths must be positive")
    if np.any(np.asarray(sample["original_size"]) <= 0):
        problems.append(f"original size {sample['original_size']} is not positive")
    return problems


def verify_cache(path: str | Path) -> VerifyReport:
    """Every problem of a cache file (KittiFormatError: unreadable, other schema, unfinished, empty)."""
    path = Path(path)
    report = VerifyReport(path)
    with open_cache(path, structure=False) as cache:
        require_finished(cache)
        height, width = cache.attrs.resolution
        report.problems = structure_problems(cache.h5, height, width)
        if report.problems:
            return report
        n = report.samples = require_samples(cache)
        stored = cache.checksums()
        for i in range(n):
            try:
                sample = cache.read(i)
            except (OSError, ValueError, RuntimeError) as exc:
                report.problems.append(f"sample {i}: unreadable ({exc})")
                continue
            where = describe_sample(i, sample)
            bad = cache.checksum_problem(sample, stored[i])
            if bad:
                report.problems.append(f"{where}: {bad}")
            report.problems += [f"{where}: {p}" for p in _values(sample, height, width)]
    return report
