"""A named protocol's truth written as monodepth2's ``gt_depths.npz`` (``semidepth export-gt``).

monodepth2 scores against one file of truths made once (``export_gt_depth.py``): its ``data``
array holds one (H, W) depth map (metres, 0 = none) per line of the split file, in the file's
order, an object array since KITTI's five days have four image sizes. The file written here
is that file, read by monodepth2's ``evaluate_depth.py`` as its own, with three members
beside ``data`` that make it self-describing (monodepth2 reads ``data`` only; the layout is
:func:`semidepth.evaluation.files.write_gt_depths`'s):

- ``protocol``: the protocol it was exported for (:data:`~semidepth.evaluation.protocol.PROTOCOLS`);
- ``truth``: that protocol's truth (JSON of its :class:`~semidepth.evaluation.protocol.TruthSpec`
  choices: the annotated maps, or the scan with monodepth2's depth and pixels);
- ``lines``: the split lines, ``<date>/<drive> <frame> <l|r>``, one per map.

``semidepth evaluate --gt-depths`` reads them (:func:`semidepth.evaluation.files.read_gt_record`):
the protocol need not be said again, a protocol of another truth is refused, and so is a
split whose lines are not the file's.

Each map is the truth of its line's camera (``l``: 2, ``r``: 3); monodepth2's export always
takes camera 2, which is the same on its Eigen splits (every line is ``l``). Every map is
computed by the truth readers evaluation uses (:class:`semidepth.evaluation.run.TruthReader`),
so a file scores exactly as the truth it was made from. As monodepth2's export, it reads no
image: the annotated maps alone make the annotated protocols' files, the raw scans and
calibration ``eigen``'s. The maps are held in memory until the file is written, as
monodepth2's export holds them: 697 full-size maps are about 1.3 GB of float32.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from kittiprep.io.splits import read_split
from semidepth.evaluation.files import GtRecord, write_gt_depths
from semidepth.evaluation.protocol import PROTOCOL_NAMES, PROTOCOLS
from semidepth.evaluation.run import TruthReader, items_from_split


@dataclass(frozen=True)
class GtExport:
    """What :func:`export_gt_depths` wrote: the file, its protocol, the number of maps, their
    sizes (H, W) with the count of each, and ``points``: the pixels with truth over all maps."""

    path: Path
    protocol: str
    maps: int
    sizes: dict[tuple[int, int], int]
    points: int

    def summary(self) -> str:
        sizes = ", ".join(f"{h}x{w} ({n})" for (h, w), n in sorted(self.sizes.items()))
        return (
            f"{self.path}: {self.maps} maps of {PROTOCOLS[self.protocol].truth.line()} for --protocol {self.protocol}, "
            f"{self.points:,} pixels with truth; sizes {sizes}"
        )


def export_gt_depths(
    split_file: Path, raw: Path | None, annotated: Path | None, protocol: str, out: Path, progress: bool = True
) -> GtExport:
    """Write ``protocol``'s truth of every line of ``split_file`` to ``out`` (whole or not at all).

    Args:
        split_file: a monodepth2 or SemiDepth split; one map per line, in its order.
        raw: KITTI raw root (the scans and calibration of ``eigen``'s truth; not read for the others).
        annotated: the annotated maps' root (``semidepth`` and ``eigen_benchmark``).
        protocol: a name of :data:`~semidepth.evaluation.protocol.PROTOCOLS`.

    Raises:
        ValueError: an unknown protocol, a root the truth needs not given, or a line without
            its truth (the file must hold one map per line: the count and the first
            such line with its reason are named; monodepth2's ``eigen_benchmark`` split is
            the 652 Eigen lines that have annotated maps).
        KittiFormatError: a malformed split or input file, naming it.
    """
    if protocol not in PROTOCOLS:
        raise ValueError(f"protocol: expected one of {PROTOCOL_NAMES}, got {protocol!r}")
    truth = PROTOCOLS[protocol].truth
    split = read_split(split_file)
    items, missing = items_from_split(raw, annotated, Path(split_file), gt=truth, per_line=True, images=False)
    if missing:
        name, reason = next(iter(missing.items()))
        raise ValueError(
            f"{split_file}: {len(missing)} of its {split.lines} lines have no {truth.line()} to export "
            f"(the first: {name}, {reason}); a gt_depths file holds one map per line: give a split of the lines that have it"
        )
    items = sorted(items, key=lambda item: item.index)
    read_truth = TruthReader(truth)
    maps = [read_truth(item)[0] for item in tqdm(items, desc="export-gt", unit="map", disable=not progress)]
    sizes: dict[tuple[int, int], int] = {}
    for depth in maps:
        sizes[depth.shape] = sizes.get(depth.shape, 0) + 1
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    write_gt_depths(out, maps, GtRecord(protocol, truth.record(), tuple(item.name for item in items)))
    return GtExport(out, protocol, len(maps), sizes, sum(int(np.count_nonzero(m > 0)) for m in maps))
