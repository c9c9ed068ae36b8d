"""Which images an evaluation scores (:class:`EvalItem`: a split's frames or lines, a cache's,
a ``val_selection_cropped`` folder's), the roots they are read from (:class:`Roots`), the truth
of one image (:class:`TruthReader`), and ``semidepth export-gt`` (:func:`export_gt_depths`).

An exported map is :class:`TruthReader`'s, so a file scores exactly as the truth it was made
from; each is its line's camera's (``l``: 2, ``r``: 3; monodepth2 always takes 2, the same on
its Eigen splits). Like monodepth2's export it reads no image and holds the maps in memory
(697 full-size maps: about 1.3 GB).
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field, replace
from functools import lru_cache
from pathlib import Path

import numpy as np

from kitbase.console import progress_bar
from kitbase.errors import check_choice, require_roots
from kitbase.options import option
from kittiprep.calibration import Calibration, load_calibration
from kittiprep.geometry.lidar_truth import lidar_truth_map
from kittiprep.io.frame_selection import ANNOTATED_MISSING, SCAN_MISSING, find_frames, selected_refs
from kittiprep.io.images import read_depth_png
from kittiprep.io.layout import AUTO, IMAGE_EXTS, annotated_maps, truth_depth_path
from kittiprep.io.splits import FrameRef, read_split, split_line
from kittiprep.io.velodyne import read_scan
from semidepth.evaluation.files import GtRecord, read_gt_depths, write_gt_depths
from semidepth.evaluation.protocol import FROM_FILE, PROTOCOL_NAMES, PROTOCOLS, TRUTH_GROUP, TruthSpec

FRAMES_GROUP = "which frames"  # the evaluate command's help group of the frames' options


@dataclass(frozen=True)
class EvalItem:
    """One test image ``<date>/<drive> <frame> <l|r>`` of camera ``cam``: its image (None when
    predictions are scored), annotated map, dense truth (synthetic world), scan and calibration
    folder (``lidar`` truth), and ``index``: its line in the split file (per-line files)."""

    name: str
    image: Path | None
    gt: Path | None
    dense: Path | None = None
    cam: int = 2
    scan: Path | None = None
    date_dir: Path | None = None
    index: int | None = None


@dataclass(frozen=True)
class Frames:
    """The images to score, those not (name -> reason), and ``lines``: the line count of the
    split a per-line file follows, or None."""

    items: list[EvalItem]
    missing: dict[str, str] = field(default_factory=dict)
    lines: int | None = None


Selection = tuple[list[EvalItem], dict[str, str]]  # the items to score, and the others' reasons


@lru_cache(maxsize=16)
def _calibration(date_dir: str) -> Calibration:
    return load_calibration(date_dir)


def lidar_truth(scan: Path, date_dir: Path, cam: int, depth: str, pixels: str = "centres") -> np.ndarray:
    """The ``lidar`` truth of one image: its frame's scan in camera ``cam``."""
    return lidar_truth_map(read_scan(scan), _calibration(str(date_dir)), cam, depth, pixels)


@dataclass(frozen=True)
class Roots:
    """Where a selection's frames are read from (``image_ext`` ``auto``: found per drive)."""

    raw: Path | None = option(None, help="KITTI raw root", group=FRAMES_GROUP)
    annotated: Path | None = option(
        None, help="annotated depth root ({train,val}/<drive>/proj_depth/groundtruth)", group=TRUTH_GROUP
    )
    dense: Path | None = option(
        None,
        help="synthetic world only: truth root with <drive>/depth/image_02 (dense truth)",
        group=TRUTH_GROUP,
        name="--truth",
        metavar="TRUTH",
    )
    image_ext: str = option(
        AUTO,
        help="images are .png (raw release) or .jpg (converted, as monodepth2 does); default: found per drive",
        group=FRAMES_GROUP,
        choices=(*IMAGE_EXTS, AUTO),
    )


def _eval_items(roots: Roots, refs: list[FrameRef], gt: TruthSpec, per_line: bool, images: bool) -> Selection:
    """:func:`split_items` of ``refs`` (each camera of each), images found as the cache's plan finds them."""
    per_image = list(refs) if per_line else [replace(ref, cams=(cam,)) for ref in refs for cam in ref.cams]
    index = {ref.line: i for i, ref in enumerate(per_image)} if per_line else {}
    if images or gt.kind == "lidar":
        # Without images the extension is not looked for (a half-converted drive is no error then).
        found, lacking = find_frames(roots.raw, per_image, None if images else (), roots.image_ext if images else "png")
        frames = [(f.ref, f.paths, f.image(f.ref.cams[0]) if images else None) for f in found]
    else:
        frames, lacking = [(ref, None, None) for ref in per_image], []
    missing = {split_line(ref, ref.cams[0]): reason for ref, reason in lacking}
    items = []
    for ref, paths, image in frames:
        cam = ref.cams[0]
        name, where = split_line(ref, cam), None
        if gt.kind == "annotated":
            maps = annotated_maps(roots.annotated, ref.drive, ref.frame, (cam,), ref.subset)
            if maps is None:
                missing[name] = ANNOTATED_MISSING
                continue
            where = maps[0]
        scan, date_dir = (paths.scan(ref.frame), paths.date_dir) if paths is not None else (None, None)
        if gt.kind == "lidar" and not scan.is_file():
            missing[name] = SCAN_MISSING
            continue
        dense = truth_depth_path(roots.dense, ref.drive, cam, ref.frame) if roots.dense else None
        dense = dense if dense is not None and dense.is_file() else None
        items.append(EvalItem(name, image, where, dense, cam, scan, date_dir, index.get(ref.line)))
    order = {split_line(ref, ref.cams[0]): i for i, ref in enumerate(per_image)}
    return items, dict(sorted(missing.items(), key=lambda kv: order[kv[0]]))


def require_items(items: list[EvalItem], missing: dict[str, str], source: Path) -> None:
    """Refuse (ValueError) a selection with no image to score, naming ``source`` and an example."""
    if not items:
        first = next(iter(missing.items()), None)
        raise ValueError(
            f"{source}: none of its {len(missing)} images has an image and ground truth to score"
            + (f" (e.g. {first[0]}: {first[1]})" if first else "")
        )


def split_items(roots: Roots, split_file: Path, gt: TruthSpec, per_line: bool, images: bool = True) -> Selection:
    """The images a split file names (a frame named twice is scored on both; ``per_line``: one item
    per line, item ``i`` line ``i``) that exist with the truth ``gt`` needs (and, where ``images``,
    their image), and the others by name with the reason. KittiFormatError: no raw root or split
    file, or a malformed split; ValueError: no image can be scored, or a root the truth needs not given."""
    _require_roots(split_file, roots, gt, images)
    refs = list(read_split(split_file).line_refs) if per_line else selected_refs(roots.raw, split_file)[0]
    items, missing = _eval_items(roots, refs, gt, per_line, images)
    require_items(items, missing, split_file)
    return items, missing


def items_from_split(
    raw: Path | None,
    annotated: Path | None,
    split_file: Path,
    truth: Path | None = None,
    image_ext: str = AUTO,
    gt: TruthSpec = TruthSpec(),
) -> Selection:
    """:func:`split_items` of a split file's frames and their images; ``truth``: the dense truth root."""
    return split_items(Roots(raw, annotated, truth, image_ext), split_file, gt, per_line=False)


def line_items(
    raw: Path | None,
    annotated: Path | None,
    split_file: Path,
    truth: Path | None = None,
    image_ext: str = AUTO,
    gt: TruthSpec = TruthSpec(),
) -> Selection:
    """:func:`items_from_split`, one item per line in order (``index``: its line)."""
    return split_items(Roots(raw, annotated, truth, image_ext), split_file, gt, per_line=True)


def _require_roots(source: Path, roots: Roots, gt: TruthSpec, images: bool = True) -> None:
    """Refuse, in one line, a selection without the roots its images and truth need."""
    lidar, annotated = gt.kind == "lidar", gt.kind == "annotated"
    if roots.raw is None and (images or lidar):
        needs = [w for w, need in (("images", images), ("scans and calibration", lidar)) if need]
        raise ValueError(f"{source}: give --raw (the {' and '.join(needs)} of the frames to score)")
    if annotated and roots.annotated is None:
        raise ValueError(f"{source}: give --annotated (the annotated maps), or score against --ground-truth lidar")
    require_roots(
        (roots.raw if images or lidar else None, "raw data root"),
        (roots.annotated if annotated else None, "annotated maps' root"),
    )


def items_from_cache(
    cache: Path, roots: Roots = Roots(), gt: TruthSpec = TruthSpec(), verify: bool = False
) -> Selection:
    """The cache's frames as items (left image, full-size truth; the roots default to those its
    configuration records). KittiFormatError: a missing, unfinished, malformed or empty cache, or
    (``verify``: every sample's checksum) a bad checksum; ValueError: no root, or none scorable."""
    from kittiprep.cache.file import open_cache

    with open_cache(cache) as f:
        config = f.attrs.config
        ids = f.frame_ids()
        if verify:
            for i, stored in enumerate(f.checksums()):
                f.read_checked(i, stored)
    roots = replace(
        roots,
        raw=roots.raw or (Path(config["raw"]) if config.get("raw") else None),
        annotated=roots.annotated or (Path(config["annotated"]) if config.get("annotated") else None),
    )
    _require_roots(cache, roots, gt)
    items, missing = _eval_items(roots, [FrameRef(date, drive, frame) for date, drive, frame in ids], gt, False, True)
    require_items(items, missing, cache)
    return items, missing


def items_from_selection(root: Path) -> Selection:
    """The frames of a ``val_selection_cropped`` folder as items named as split lines, in file-name
    order (``index``: the place of its ``groundtruth_depth`` among all, the predictions' row);
    their truth is that file. KittiFormatError: not such a folder; ValueError: none scorable."""
    from kittiprep.io.selection import selection_frames

    frames, missing = selection_frames(root)
    items = [
        EvalItem(
            split_line(FrameRef(f.date, f.drive, f.frame), f.cam), f.image, f.groundtruth, cam=f.cam, index=f.index
        )
        for f in frames
    ]
    require_items(items, missing, Path(root))
    return items, missing


class TruthReader:
    """The truth of an item (``gt_depths``: the file, read once)."""

    def __init__(self, spec: TruthSpec, lines: int | None = None) -> None:
        self.spec = spec
        self.maps = read_gt_depths(spec.file, lines) if spec.kind == FROM_FILE else None

    def __call__(self, item: EvalItem) -> tuple[np.ndarray, Path | str]:
        """The (H, W) truth (m, 0 = none) and what it was read from."""
        if self.spec.kind == "annotated":
            return read_depth_png(item.gt), item.gt
        if self.spec.kind == "lidar":
            depth, pixels = self.spec.lidar_depth, self.spec.lidar_pixels
            return lidar_truth(item.scan, item.date_dir, item.cam, depth, pixels), item.scan
        return self.maps[item.index], f"{self.spec.file} entry {item.index}"


@dataclass(frozen=True)
class GtExport:
    """What :func:`export_gt_depths` wrote: the maps' count, their sizes (H, W) with the count of
    each, and ``points``: the pixels with truth."""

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
    ValueError: an unknown protocol, a root the truth needs not given, or a line without its truth
    (the count and the first are named); KittiFormatError: a malformed split or input file, naming it."""
    check_choice("protocol", protocol, PROTOCOL_NAMES)
    truth = PROTOCOLS[protocol].truth
    split = read_split(split_file)
    items, missing = split_items(Roots(raw, annotated), Path(split_file), truth, per_line=True, images=False)
    if missing:
        name, reason = next(iter(missing.items()))
        raise ValueError(
            f"{split_file}: {len(missing)} of its {split.lines} lines have no {truth.line()} to export (the first: "
            f"{name}, {reason}); a gt_depths file holds one map per line: give a split of the lines that have it"
        )
    items = sorted(items, key=lambda item: item.index)
    read_truth = TruthReader(truth)
    maps = [read_truth(item)[0] for item in progress_bar(items, desc="export-gt", unit="map", disable=not progress)]
    sizes = dict(Counter(depth.shape for depth in maps))
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    write_gt_depths(out, maps, GtRecord(protocol, truth.record(), tuple(item.name for item in items)))
    return GtExport(out, protocol, len(maps), sizes, sum(int(np.count_nonzero(m > 0)) for m in maps))
