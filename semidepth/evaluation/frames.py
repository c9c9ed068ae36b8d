"""Which images an evaluation scores and their truth: a split's frames (or its lines), a
cache's, a KITTI ``val_selection_cropped`` folder's (:class:`EvalItem`), the roots they are read
from (:class:`Roots`), the truth of one image (:class:`TruthReader`), and a protocol's truth
written as monodepth2's ``gt_depths.npz`` (``semidepth export-gt``, :func:`export_gt_depths`).

An exported file is monodepth2's (``data``: one (H, W) map per split line, read by its
``evaluate_depth.py`` as its own) with the protocol, its truth and the split lines beside
(:func:`semidepth.evaluation.files.write_gt_depths`); every map is computed by
:class:`TruthReader`, so a file scores exactly as the truth it was made from. Each map is the
truth of its line's camera (``l``: 2, ``r``: 3; monodepth2's export always takes camera 2, the
same on its Eigen splits). Like monodepth2's export it reads no image, and holds the maps in
memory until the file is written (697 full-size maps are about 1.3 GB of float32).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from functools import lru_cache
from pathlib import Path

import numpy as np

from kitbase.console import progress_bar
from kitbase.errors import require_roots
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
    """One test image: its camera's image, where its truth comes from and (synthetic world
    only) its dense truth.

    Attributes:
        name: ``<date>/<drive> <frame> <l|r>``.
        image: the image (None when another method's predictions are scored).
        gt: the annotated map (``annotated`` truth).
        cam: 2 (left) or 3 (right): the image and its truths are that camera's.
        scan, date_dir: the frame's scan and its calibration folder (``lidar`` truth).
        index: its line's place in the split file (per-line files: ``gt_depths.npz``, predictions).
    """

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
    """The images to score, those of the selection that are not (name -> reason), and ``lines``:
    the line count of the split a per-line file follows (a ``gt_depths`` file, predictions), or None."""

    items: list[EvalItem]
    missing: dict[str, str] = field(default_factory=dict)
    lines: int | None = None


@lru_cache(maxsize=16)
def _calibration(date_dir: str) -> Calibration:
    return load_calibration(date_dir)


def lidar_truth(scan: Path, date_dir: Path, cam: int, depth: str, pixels: str = "centres") -> np.ndarray:
    """The ``lidar`` truth of one image: its frame's scan in camera ``cam`` (:data:`GROUND_TRUTHS`)."""
    return lidar_truth_map(read_scan(scan), _calibration(str(date_dir)), cam, depth, pixels)


def annotated_truth(path: Path) -> np.ndarray:
    """The ``annotated`` truth of one image: its map, in metres (0 = none)."""
    return read_depth_png(path)


@dataclass(frozen=True)
class Roots:
    """Where a selection's frames are read from: the KITTI raw root (images, scans,
    calibration), the annotated maps' root, the synthetic world's dense truth root (None: no
    dense truth), and the images' extension (``auto``: found per drive)."""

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


def _eval_items(
    roots: Roots, refs: list[FrameRef], gt: TruthSpec, per_line: bool, images: bool
) -> tuple[list[EvalItem], dict[str, str]]:
    """The images of ``refs`` (each frame's cameras, ``FrameRef.cams``) that have an image (where
    ``images``) and the truth ``gt`` needs, and the others by :func:`kittiprep.io.splits.split_line`
    with the reason.

    The frames' images are found by :func:`kittiprep.io.frame_selection.find_frames` (the rule
    the cache's plan uses too). ``annotated``: the map of camera ``c`` in ``train/`` or ``val/``
    (or the split's subset); ``lidar``: the frame's scan; ``gt_depths``: the file's entry of
    the item's line (``per_line``: ``refs`` are a split's lines and item ``i`` is line ``i``).
    The dense truth (synthetic world) is looked for beside. Without ``images`` the raw root is
    read only for what the truth needs (the ``lidar`` truth's scans and calibration).
    """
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
        scan = paths.scan(ref.frame) if paths is not None else None
        if gt.kind == "lidar" and not scan.is_file():
            missing[name] = SCAN_MISSING
            continue
        dense = truth_depth_path(roots.dense, ref.drive, cam, ref.frame) if roots.dense else None
        items.append(
            EvalItem(
                name,
                image,
                where,
                dense if dense is not None and dense.is_file() else None,
                cam,
                scan,
                paths.date_dir if paths is not None else None,
                index.get(ref.line),
            )
        )
    order = {split_line(ref, ref.cams[0]): i for i, ref in enumerate(per_image)}
    return items, dict(sorted(missing.items(), key=lambda kv: order[kv[0]]))


def require_items(items: list[EvalItem], missing: dict[str, str], source: Path) -> None:
    """Refuse a selection with no image to score, in one line naming ``source`` and an example.

    Raises:
        ValueError: ``items`` is empty.
    """
    if not items:
        first = next(iter(missing.items()), None)
        raise ValueError(
            f"{source}: none of its {len(missing)} images has an image and ground truth to score"
            + (f" (e.g. {first[0]}: {first[1]})" if first else "")
        )


def _from_split(
    roots: Roots, split_file: Path, gt: TruthSpec, per_line: bool, images: bool
) -> tuple[list[EvalItem], dict[str, str]]:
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
) -> tuple[list[EvalItem], dict[str, str]]:
    """The images a split file names (``l``: camera 2, ``r``: camera 3; a frame named twice is
    scored on both) that exist with the truth ``gt`` needs; the others by name with the reason.
    ``truth``: the synthetic world's dense truth root.

    Raises:
        KittiFormatError: the raw root or the split file does not exist, or a malformed split.
        ValueError: no image of the split can be scored, or a root the truth needs is not given.
    """
    return _from_split(Roots(raw, annotated, truth, image_ext), split_file, gt, per_line=False, images=True)


def line_items(
    raw: Path | None,
    annotated: Path | None,
    split_file: Path,
    truth: Path | None = None,
    image_ext: str = AUTO,
    gt: TruthSpec = TruthSpec(),
) -> tuple[list[EvalItem], dict[str, str]]:
    """:func:`items_from_split`, one item per line in the file's order (``index``: its line), for
    files made per line: a network scored against a ``gt_depths.npz``."""
    return _from_split(Roots(raw, annotated, truth, image_ext), split_file, gt, per_line=True, images=True)


def line_truths(
    raw: Path | None, annotated: Path | None, split_file: Path, truth: Path | None = None, gt: TruthSpec = TruthSpec()
) -> tuple[list[EvalItem], dict[str, str]]:
    """:func:`line_items` without images (another method's predictions, an export of the truth):
    no image is needed or named, so the annotated maps alone suffice for their truth (the raw
    root is read for the ``lidar`` truth's scans and calibration alone)."""
    return _from_split(Roots(raw, annotated, truth), split_file, gt, per_line=True, images=False)


def _require_roots(source: Path, roots: Roots, gt: TruthSpec, images: bool = True) -> None:
    """Refuse, in one line, a selection without the roots its truth needs (the images, and the
    ``lidar`` truth's scans, need ``raw``)."""
    raw, annotated = roots.raw, roots.annotated
    if raw is None and (images or gt.kind == "lidar"):
        needs = [w for w, need in (("images", images), ("scans and calibration", gt.kind == "lidar")) if need]
        raise ValueError(f"{source}: give --raw (the {' and '.join(needs)} of the frames to score)")
    if gt.kind == "annotated" and annotated is None:
        raise ValueError(f"{source}: give --annotated (the annotated maps), or score against --ground-truth lidar")
    require_roots(
        (raw if images or gt.kind == "lidar" else None, "raw data root"),
        (annotated if gt.kind == "annotated" else None, "annotated maps' root"),
    )


def items_from_cache(
    cache: Path, roots: Roots = Roots(), gt: TruthSpec = TruthSpec(), verify: bool = False
) -> tuple[list[EvalItem], dict[str, str]]:
    """The cache's frames as evaluation items (left image, its truth at full size).

    Evaluation uses the ground truth at its own resolution, as the protocol asks, so
    the cache only says *which* frames: ``roots.raw`` and ``roots.annotated`` default to the roots
    recorded in the cache's configuration (a cache of raw LiDAR records no annotated root:
    score it against ``lidar``). The cache is checked at open as the trainer's reader checks
    it (:func:`kittiprep.cache.file.open_cache`); with ``verify``, every sample's build-time
    checksum too (its frame id is part of it).

    Raises:
        KittiFormatError: the cache is missing, unfinished, malformed or empty, or (with
            ``verify``) a sample does not match its checksum.
        ValueError: no root to read the frames from, or none of its frames can be scored.
    """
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


def items_from_selection(root: Path) -> tuple[list[EvalItem], dict[str, str]]:
    """The frames of a KITTI ``val_selection_cropped`` folder (:mod:`kittiprep.io.selection`) as
    evaluation items, named as a split line names them (``<date>/<drive> <frame> <l|r>``), in
    file-name order (``index``: the place of its ``groundtruth_depth`` file among all of them,
    frames without an image counted: the rows of a predictions file); their truth is the
    folder's ``groundtruth_depth`` (the annotated map's KB window).

    Raises:
        KittiFormatError: not such a folder (:func:`kittiprep.io.selection.selection_frames`).
        ValueError: none of its frames can be scored.
    """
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
    """The truth of an item, as :class:`TruthSpec` says (``gt_depths``: the file, read once)."""

    def __init__(self, spec: TruthSpec, lines: int | None = None) -> None:
        self.spec = spec
        self.maps = read_gt_depths(spec.file, lines) if spec.kind == FROM_FILE else None

    def __call__(self, item: EvalItem) -> tuple[np.ndarray, Path | str]:
        """``(depth, where)``: the (H, W) truth in metres (0 = none) and what it was read from."""
        if self.spec.kind == "annotated":
            return annotated_truth(item.gt), item.gt
        if self.spec.kind == "lidar":
            return lidar_truth(
                item.scan, item.date_dir, item.cam, self.spec.lidar_depth, self.spec.lidar_pixels
            ), item.scan
        return self.maps[item.index], f"{self.spec.file} entry {item.index}"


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
    items, missing = line_truths(raw, annotated, Path(split_file), gt=truth)
    if missing:
        name, reason = next(iter(missing.items()))
        raise ValueError(
            f"{split_file}: {len(missing)} of its {split.lines} lines have no {truth.line()} to export "
            f"(the first: {name}, {reason}); a gt_depths file holds "
            "one map per line: give a split of the lines that have it"
        )
    items = sorted(items, key=lambda item: item.index)
    read_truth = TruthReader(truth)
    maps = [read_truth(item)[0] for item in progress_bar(items, desc="export-gt", unit="map", disable=not progress)]
    sizes: dict[tuple[int, int], int] = {}
    for depth in maps:
        sizes[depth.shape] = sizes.get(depth.shape, 0) + 1
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    write_gt_depths(out, maps, GtRecord(protocol, truth.record(), tuple(item.name for item in items)))
    return GtExport(out, protocol, len(maps), sizes, sum(int(np.count_nonzero(m > 0)) for m in maps))
