"""``semidepth evaluate``: a network (or another method's predictions) on a split's frames or a
cache's frames, against the full-resolution truth of its choice (:mod:`semidepth.evaluation.protocol`).
:func:`evaluate_checkpoint` and :func:`evaluate_prediction_file` are the calls the command and
the pipelines make."""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from functools import lru_cache
from pathlib import Path

import numpy as np
from tqdm import tqdm

from kitbase.atomic import atomic_path, write_text_atomic
from kitbase.errors import KittiFormatError, require_roots
from kitbase.metrics import DEFAULT_METRIC_SET, DepthMetrics, MetricSet, metric_set
from kitbase.protocol import KB_HEIGHT, KB_WIDTH, check_kb_size, kb_cut, kb_paste
from kittiprep.calibration import Calibration, load_calibration
from kittiprep.geometry.lidar_truth import lidar_truth_map
from kittiprep.io.frame_selection import ANNOTATED_MISSING, SCAN_MISSING, find_frames, selected_refs
from kittiprep.io.images import read_depth_png, read_rgb
from kittiprep.io.layout import AUTO, annotated_maps, truth_depth_path
from kittiprep.io.splits import FrameRef, Split, read_split, split_line
from kittiprep.io.velodyne import read_scan
from semidepth.evaluation.files import (
    PREDICTION_KINDS,
    prediction_at,
    prediction_rows,
    read_gt_depths,
    read_predictions,
)
from semidepth.evaluation.inference import InferenceModel, depth_unclamped, load_inference_model, predict_both
from semidepth.evaluation.protocol import (
    AFFINE_INVERSE,
    FROM_FILE,
    PAPER_IMAGES,
    PAPER_TABLE1,
    EvalSettings,
    Fit,
    Scaling,
    TruthSpec,
    beyond_lidar_region,
    evaluate_image,
    protocol_name,
    score,
    scored_mask,
    whose,
)

NO_SCORED_PIXEL = "no truth among the protocol's pixels"
NO_SCALE_FITS = (
    "no scale fits its prediction (fewer than two scored pixels with a finite, positive predicted depth, "
    "or all of them equal)"
)
METRIC_GROUPS = (
    "sparse",
    "dense",
    "beyond_lidar",
)  # a row's metrics: against the truth, the dense truth, beyond the LiDAR
KIND_FACTOR = 10.0  # a prediction this many times off the truth is of the wrong kind (kind_warning)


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


@dataclass
class EvalReport:
    """Per-image metrics and their means (over ``sparse`` truth; ``dense`` and
    ``beyond_lidar`` where dense truth exists), and how the predictions were made
    (:meth:`InferenceModel.describe`: input size, post-processing). ``per_image`` rows hold
    every metric in natural units; ``metrics`` is the set shown and written
    (:data:`kitbase.metrics.METRIC_SETS`)."""

    settings: EvalSettings
    inference: dict = field(default_factory=dict)
    per_image: list[dict] = field(default_factory=list)
    missing: dict[str, str] = field(default_factory=dict)
    means: dict[str, DepthMetrics] = field(default_factory=dict)
    truth: TruthSpec = TruthSpec()
    scaling: Scaling = Scaling()
    metrics: MetricSet = field(default_factory=lambda: metric_set(DEFAULT_METRIC_SET))

    def protocol_name(self) -> str:
        """The named protocol the numbers follow (:mod:`semidepth.evaluation.protocol`), or ``custom``."""
        return protocol_name(self.truth, self.settings)

    def protocol(self) -> dict:
        """Which protocol the numbers follow: its name, truth, crop, the truth scored, the range
        predictions are clamped to, resolution, scaling."""
        name = self.protocol_name()
        return {
            "name": name,
            "whose": whose(name),
            **self.truth.describe(),
            "crop": self.settings.crop,
            "kb_crop": self.settings.kb_crop,
            "truth_range": self.settings.truth_range,
            "depth_range_m": [self.settings.min_depth, self.settings.max_depth],
            "resolution": "each image's own (full) size",
            **self.scaling.describe(),
        }

    @property
    def from_network(self) -> bool:
        """Whether a network made the predictions here (not another method's file)."""
        return "height" in self.inference

    def protocol_line(self) -> str:
        """The protocol in one printed line, so that no one compares these numbers with others'."""
        s, name = self.settings, self.protocol_name()
        kb = ", KB crop (352 x 1216 window)" if s.kb_crop else ""
        training = " (training's validation scores at the training size: not comparable)" if self.from_network else ""
        return (
            f"protocol: {name} ({whose(name)}): {self.truth.line()}, {s.crop} crop{kb}, {s.truth_words()}, predictions clamped to "
            f"{s.min_depth:g}-{s.max_depth:g} m, full resolution, {self.scaling.words()}{training}"
        )

    def counts_line(self) -> str:
        """How many images were scored and skipped: the first printed line."""
        skipped = len(self.missing)
        return f"scored {self.count('sparse')} images, skipped {skipped}" + (
            " (listed at the end; --strict refuses any skip)" if skipped else ""
        )

    def paper_comparable(self) -> bool:
        """Whether the paper's Table 1 row stands beside these numbers (the one rule): its
        protocol (``semidepth``), no scaling, its metric set (:data:`kitbase.metrics.DEFAULT_METRIC_SET`),
        and its test set: :data:`PAPER_IMAGES` images scored, every other line of the split
        skipped only for having no annotated map (:data:`ANNOTATED_MISSING`: the Eigen split's
        697 lines less those 45 are the benchmark's 652)."""
        return (
            self.protocol_name() == "semidepth"
            and self.scaling.kind == "none"
            and self.metrics.name == DEFAULT_METRIC_SET
            and self.count("sparse") == PAPER_IMAGES
            and all(reason == ANNOTATED_MISSING for reason in self.missing.values())
        )

    def table(self) -> str:
        return format_table(
            {f"{k} ({self.count(k)})": v for k, v in self.means.items()},
            with_paper=self.paper_comparable(),
            metrics=self.metrics,
        )

    def worst_table(self, rows: int = 20) -> str:
        """The scored images, worst Abs Rel first, at most ``rows``: frame, pixels, Abs Rel, RMSE, delta1."""
        scored = sorted((r for r in self.per_image if "sparse" in r), key=lambda r: -r["sparse"]["abs_rel"])
        lines = [
            f"per image, worst Abs Rel first ({min(rows, len(scored))} of {len(scored)}; all in the JSON):",
            f"  {'frame':<48}{'pixels':>9}{'abs_rel':>10}{'rmse':>10}{'a1':>8}",
        ]
        for r in scored[:rows]:
            m = r["sparse"]
            lines.append(f"  {r['name']:<48}{r['pixels']:>9,}{m['abs_rel']:>10.4f}{m['rmse']:>10.3f}{m['a1']:>8.3f}")
        return "\n".join(lines)

    def kind_warning(self, factor: float = KIND_FACTOR) -> str | None:
        """One warning line when another method's predictions, as scaled, sit more than
        ``factor`` times off the truth (median over images of each image's median): depths
        read as disparities, or the reverse, land there. None otherwise, and for a scale
        taken from the truth (it hides the kind)."""
        rows = [r["median_depth_m"] for r in self.per_image if "median_depth_m" in r]
        if "kind" not in self.inference or self.scaling.needs_truth or not rows:
            return None
        pred = float(np.median([r["predicted"] for r in rows]))
        truth = float(np.median([r["truth"] for r in rows]))
        off = max(pred / truth, truth / pred)
        if off <= factor:
            return None
        kind = self.inference["kind"]
        other = next(k for k in PREDICTION_KINDS if k != kind)
        return (
            f"warning: the median predicted depth, {pred:.3g} m, is {off:.0f}x {'below' if pred < truth else 'above'} the "
            f"truth's, {truth:.3g} m: are these {other} values? they were read with --prediction-kind {kind}"
        )

    def count(self, key: str) -> int:
        return sum(1 for r in self.per_image if key in r)

    def scale_ratios(self) -> dict | None:
        """With a scale taken from the truth (median, affine-inverse): the median of the images'
        scales and their spread over it (monodepth2's "Scaling ratios | med | std" line: how
        consistent the method's scale is from image to image); affine-inverse adds the shifts'
        median and standard deviation (1/m) and the pixels whose aligned inverse depth was not
        positive. None otherwise."""
        rows = [r for r in self.per_image if "scale" in r and np.isfinite(r["scale"])]
        if not self.scaling.needs_truth or not rows:
            return None
        ratios = np.array([r["scale"] for r in rows], dtype=np.float64)
        med = float(np.median(ratios))
        out = {"median": med, "std_over_median": float(np.std(ratios / med)), "images": int(ratios.size)}
        if "shift" in rows[0]:
            shifts = np.array([r["shift"] for r in rows], dtype=np.float64)
            out.update(
                shift_median=float(np.median(shifts)),
                shift_std=float(np.std(shifts)),
                nonpositive_pixels=int(sum(r["nonpositive"] for r in rows)),
            )
        return out

    def scale_line(self) -> str | None:
        """:meth:`scale_ratios` in one printed line, or None."""
        r = self.scale_ratios()
        if r is None:
            return None
        line = (
            f"scaling ratios ({r['images']} images): median {r['median']:.3f}, std / median {r['std_over_median']:.3f}"
        )
        if "shift_median" in r:
            line += (
                f"; shifts (1/m): median {r['shift_median']:.4g}, std {r['shift_std']:.4g}; {r['nonpositive_pixels']} pixels "
                "with an aligned inverse depth not positive, set to 1 / max depth"
            )
        return line

    def to_json(self) -> dict:
        def shown(row: dict) -> dict:
            return {
                k: (self.metrics.values(DepthMetrics(**v)) if k in self.means or k in METRIC_GROUPS else v)
                for k, v in row.items()
            }

        return {
            "protocol": self.protocol(),
            "metric_set": self.metrics.describe(),
            "settings": vars(self.settings),
            "inference": self.inference,
            "images": len(self.per_image),
            "counts": {"scored": self.count("sparse"), "skipped": len(self.missing)},
            "missing": self.missing,
            "missing_ground_truth": [k for k, v in self.missing.items() if v == ANNOTATED_MISSING],
            "mean": {k: self.metrics.values(v) for k, v in self.means.items()},
            "scale_ratios": self.scale_ratios(),
            "per_image": [shown(r) for r in self.per_image],
        }

    def missing_lines(self) -> list[str]:
        """What a user reads of the images not scored: a count per reason, and a few names."""
        by_reason: dict[str, list[str]] = {}
        for name, reason in self.missing.items():
            by_reason.setdefault(reason, []).append(name)
        return [
            f"{len(names)} images not scored, {reason}: " + ", ".join(names[:3]) + (" ..." if len(names) > 3 else "")
            for reason, names in by_reason.items()
        ]


@lru_cache(maxsize=16)
def _calibration(date_dir: str) -> Calibration:
    return load_calibration(date_dir)


def lidar_truth(scan: Path, date_dir: Path, cam: int, depth: str, pixels: str = "centres") -> np.ndarray:
    """The ``lidar`` truth of one image: its frame's scan in camera ``cam`` (:data:`GROUND_TRUTHS`)."""
    return lidar_truth_map(read_scan(scan), _calibration(str(date_dir)), cam, depth, pixels)


def annotated_truth(path: Path) -> np.ndarray:
    """The ``annotated`` truth of one image: its map, in metres (0 = none)."""
    return read_depth_png(path)


def eval_items(
    raw: Path | None,
    annotated: Path | None,
    refs: list[FrameRef],
    truth: Path | None = None,
    image_ext: str = AUTO,
    gt: TruthSpec = TruthSpec(),
    per_line: bool = False,
    images: bool = True,
) -> tuple[list[EvalItem], dict[str, str]]:
    """The images of ``refs`` (each frame's cameras, ``FrameRef.cams``) that have an image and
    the truth ``gt`` needs, and the others by :func:`kittiprep.io.splits.split_line` with the reason.

    The frames' images are found by :func:`kittiprep.io.frame_selection.find_frames` (the rule
    the cache's plan uses too). ``annotated``: the map of camera ``c`` in ``train/`` or ``val/``
    (or the split's subset); ``lidar``: the frame's scan; ``gt_depths``: the file's entry of
    the item's line (``per_line``: ``refs`` are a split's lines, :attr:`Split.line_refs`, and
    item ``i`` is line ``i``). The dense truth (synthetic world) is looked for beside.

    ``images`` off (another method's predictions, an export of the truth): no image is needed
    or named; the raw root is read only for what the truth needs (the ``lidar`` truth's scans
    and calibration), so the annotated maps alone suffice for theirs.
    """
    per_image = list(refs) if per_line else [replace(ref, cams=(cam,)) for ref in refs for cam in ref.cams]
    index = {ref.line: i for i, ref in enumerate(per_image)} if per_line else {}
    if images or gt.kind == "lidar":
        # Without images the extension is not looked for (a half-converted drive is no error then).
        found, lacking = find_frames(raw, per_image, None if images else (), image_ext if images else "png")
        frames = [(f.ref, f.paths, f.image(f.ref.cams[0]) if images else None) for f in found]
    else:
        frames, lacking = [(ref, None, None) for ref in per_image], []
    missing = {split_line(ref, ref.cams[0]): reason for ref, reason in lacking}
    items = []
    for ref, paths, image in frames:
        cam = ref.cams[0]
        name, where = split_line(ref, cam), None
        if gt.kind == "annotated":
            maps = annotated_maps(annotated, ref.drive, ref.frame, (cam,), ref.subset)
            if maps is None:
                missing[name] = ANNOTATED_MISSING
                continue
            where = maps[0]
        scan = paths.scan(ref.frame) if paths is not None else None
        if gt.kind == "lidar" and not scan.is_file():
            missing[name] = SCAN_MISSING
            continue
        dense = truth_depth_path(truth, ref.drive, cam, ref.frame) if truth else None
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


def items_from_split(
    raw: Path | None,
    annotated: Path | None,
    split_file: Path,
    truth: Path | None = None,
    image_ext: str = AUTO,
    gt: TruthSpec = TruthSpec(),
    per_line: bool = False,
    images: bool = True,
) -> tuple[list[EvalItem], dict[str, str]]:
    """The images a split file names (``l``: camera 2, ``r``: camera 3; a frame named twice is
    scored on both) that exist with the truth ``gt`` needs; the others by name with the reason.

    Args:
        per_line: one item per line in the file's order (files made per line: a
            ``gt_depths.npz``, another method's predictions); else one per frame and side.
        images: off: no image is needed (:func:`eval_items`); only with ``per_line``.

    Raises:
        KittiFormatError: the raw root or the split file does not exist, or a malformed split.
        ValueError: no image of the split can be scored, or a root the truth needs is not given.
    """
    if not (images or per_line):
        raise ValueError("items_from_split: images off goes with per_line (files made per split line)")
    _require_roots(split_file, raw, annotated, gt, images)
    if per_line:
        refs = list(read_split(split_file).line_refs)
    else:
        refs, _ = selected_refs(raw, split_file)
    items, missing = eval_items(raw, annotated, refs, truth, image_ext, gt, per_line, images)
    require_items(items, missing, split_file)
    return items, missing


def _require_roots(source: Path, raw: Path | None, annotated: Path | None, gt: TruthSpec, images: bool = True) -> None:
    """Refuse, in one line, a selection without the roots its truth needs (the images, and the
    ``lidar`` truth's scans, need ``raw``)."""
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
    cache: Path,
    raw: Path | None = None,
    annotated: Path | None = None,
    truth: Path | None = None,
    image_ext: str = AUTO,
    verify: bool = False,
    gt: TruthSpec = TruthSpec(),
) -> tuple[list[EvalItem], dict[str, str]]:
    """The cache's frames as evaluation items (left image, its truth at full size).

    Evaluation uses the ground truth at its own resolution, as the protocol asks, so
    the cache only says *which* frames: ``raw`` and ``annotated`` default to the roots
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
    raw = raw or (Path(config["raw"]) if config.get("raw") else None)
    annotated = annotated or (Path(config["annotated"]) if config.get("annotated") else None)
    _require_roots(cache, raw, annotated, gt)
    items, missing = eval_items(
        raw, annotated, [FrameRef(date, drive, frame) for date, drive, frame in ids], truth, image_ext, gt
    )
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


def _score(
    report: EvalReport, groups: dict[str, list[DepthMetrics]], item: EvalItem, pred: np.ndarray, gt: np.ndarray
) -> None:
    """Score one image's prediction (metres, its truth's size, not clamped) into ``report``.

    An image without truth among the protocol's pixels has no ``sparse`` metrics; it is listed
    as not scored, unless it has dense truth and a scale that needs no truth (``none``,
    ``fixed``): then its row holds the dense metrics alone (a median has nothing to be taken
    over). An image whose scale cannot be fitted (:attr:`Fit.degenerate`) is listed as not
    scored too (:data:`NO_SCALE_FITS`)."""
    settings = report.settings
    mask = scored_mask(gt, settings)
    pixels = int(mask.sum())
    if not pixels and (report.scaling.needs_truth or item.dense is None):
        report.missing[item.name] = NO_SCORED_PIXEL
        return
    row: dict = {
        "name": item.name,
        "cam": item.cam,
        "size": [int(gt.shape[1]), int(gt.shape[0])],  # (width, height) scored at
        "pixels": pixels,
    }
    results: dict[str, DepthMetrics] = {}
    if pixels:
        sparse, fit = score(pred, gt, settings, report.scaling)
        if sparse is None:
            report.missing[item.name] = NO_SCALE_FITS
            return
        results["sparse"] = sparse
    else:
        fit = Fit(report.scaling.kind, report.scaling.factor)  # a scale that needs no truth
    if report.scaling.needs_truth:
        row["scale"] = fit.scale
    if report.scaling.kind == AFFINE_INVERSE:
        row.update(shift=fit.shift, nonpositive=fit.nonpositive)
    if pixels:
        scaled = np.clip(
            fit.depth(pred[mask].astype(np.float64), settings.max_depth), settings.min_depth, settings.max_depth
        )
        row["median_depth_m"] = {"predicted": float(np.median(scaled)), "truth": float(np.median(gt[mask]))}
    if item.dense is not None:
        # "The whole image": no crop, only the depth range (sky has no truth).
        whole = replace(settings, crop="none")
        dense = read_depth_png(item.dense, (gt.shape[1], gt.shape[0]))
        clamped = np.clip(fit.depth(pred, settings.max_depth), settings.min_depth, settings.max_depth)
        results["dense"] = evaluate_image(clamped, dense, whole)
        results["beyond_lidar"] = evaluate_image(clamped, dense, whole, beyond_lidar_region(gt))
    for key, m in results.items():
        row[key] = asdict(m)
        groups.setdefault(key, []).append(m)
    report.per_image.append(row)


def evaluate_items(
    net: InferenceModel,
    items: list[EvalItem],
    settings: EvalSettings,
    progress: bool = True,
    gt: TruthSpec = TruthSpec(),
    scaling: Scaling = Scaling(),
    lines: int | None = None,
    keep_predictions: bool = False,
) -> tuple[EvalReport, np.ndarray | None]:
    """Predict each image at the network's size, resize to that image's own size (KITTI's five
    recording days differ), score against ``gt``; each row records the (width, height) it was
    scored at.

    Args:
        lines: the split's line count (``gt_depths``: the file must hold as many maps).
        keep_predictions: also return the (N, h, w) inverse depths at the network's size, in
            ``items`` order (monodepth2's ``--save_pred_disps`` layout, in 1/m).
    """
    report = EvalReport(settings, net.describe(), truth=gt, scaling=scaling)
    read_truth = TruthReader(gt, lines)
    groups: dict[str, list[DepthMetrics]] = {}
    kept = []
    for item in tqdm(items, desc="evaluate", unit="image", disable=not progress):
        rgb = read_rgb(item.image)
        if settings.kb_crop:
            check_kb_size(item.image, *rgb.shape[:2])
        truth, where = read_truth(item)
        small, rho = predict_both(net, rgb, settings.kb_crop)
        if rho.shape != truth.shape:
            raise KittiFormatError(
                where,
                f"ground truth {truth.shape[1]}x{truth.shape[0]} does not match its image {rgb.shape[1]}x{rgb.shape[0]}",
            )
        if keep_predictions:
            kept.append(small)
        _score(report, groups, item, depth_unclamped(rho), truth)
    report.means = {k: DepthMetrics.mean(v) for k, v in groups.items()}
    return report, (np.stack(kept) if keep_predictions and kept else None)


def evaluate_prediction_file(
    predictions: Path,
    kind: str,
    items: list[EvalItem],
    missing: dict[str, str],
    settings: EvalSettings = EvalSettings(),
    gt: TruthSpec = TruthSpec(),
    scaling: Scaling = Scaling(),
    lines: int | None = None,
    out: Path | None = None,
    progress: bool = True,
    predicted: Split | None = None,
) -> EvalReport:
    """Score another method's predictions (an (N, H, W) ``.npy``, one per split line, or one map for
    every line) on the same protocol as a network: each resized to its truth's size by its
    inverse depth (:func:`semidepth.evaluation.files.prediction_at`), scaled by ``scaling``.

    Args:
        kind: ``disparity`` (monodepth2's ``--ext_disp_to_eval``: depth = 1 / value, then the
            scaling) or ``depth`` (metres).
        items: per-line items (their ``index`` is their line).
        lines: the split's line count: the file must hold as many predictions (or one), and a
            ``gt_depths`` file as many maps.
        predicted: the split whose lines the file's rows follow when it is not the split scored
            (monodepth2's 697 ``eigen`` predictions scored on the 652 ``eigen_benchmark`` lines):
            each image scored takes the row of the line that names it
            (:func:`semidepth.evaluation.files.prediction_rows`), and the file must hold
            ``predicted``'s line count (or one map for every line).
    """
    if predicted is None:
        preds = read_predictions(predictions, lines)
        rows = [item.index for item in items]
    else:
        preds = read_predictions(predictions, predicted.lines, f"--predictions-split {predicted.path}")
        rows = prediction_rows(predicted, [item.name for item in items]) if len(preds) > 1 else [0] * len(items)
    made = {
        "predictions": str(predictions),
        "kind": kind,
        **({"predictions_split": str(predicted.path)} if predicted is not None else {}),
    }
    report = EvalReport(settings, made, truth=gt, scaling=scaling)
    read_truth = TruthReader(gt, lines)
    groups: dict[str, list[DepthMetrics]] = {}
    for item, row in zip(tqdm(items, desc="evaluate", unit="image", disable=not progress), rows):
        truth, where = read_truth(item)
        if settings.kb_crop:
            check_kb_size(where, *truth.shape)
        pred = _prediction_map(
            preds[row if len(preds) > 1 else 0],
            kind,
            truth.shape,
            settings.kb_crop,  # one map: every image's
            predictions,
        )
        _score(report, groups, item, pred, truth)
    report.means = {k: DepthMetrics.mean(v) for k, v in groups.items()}
    report.missing = {**missing, **report.missing}
    if out is not None:
        write_report(report, out)
    return report


def _prediction_map(
    pred: np.ndarray, kind: str, shape: tuple[int, int], kb_crop: bool, source: Path | str = "predictions"
) -> np.ndarray:
    """A predictions file's map as depth at the truth's ``shape``; with ``kb_crop`` the map
    covers the KB window only (inf, no prediction, elsewhere): a map at the truth's own size is
    cut to the window (:func:`kitbase.protocol.kb_cut`), a map of the window's aspect is the
    window (at any scale), and any other map is refused.

    Raises:
        KittiFormatError: with ``kb_crop``, a map neither at the truth's size nor of the
            window's aspect (naming ``source``, the predictions file).
    """
    if not kb_crop:
        return prediction_at(pred, kind, *shape)
    if pred.shape == tuple(shape):
        pred = kb_cut(pred)
    elif pred.ndim != 2 or round(pred.shape[1] * KB_HEIGHT / KB_WIDTH) != pred.shape[0]:
        raise KittiFormatError(
            source,
            f"with the KB crop, expected a map at the truth's size {shape} or of the "
            f"{KB_HEIGHT} x {KB_WIDTH} window's aspect, got {pred.shape}",
        )
    return kb_paste(prediction_at(pred, kind, KB_HEIGHT, KB_WIDTH), *shape, fill=np.inf)


def format_table(rows: dict[str, DepthMetrics], with_paper: bool = False, metrics: MetricSet | None = None) -> str:
    """The metrics of ``metrics`` (default: the paper's set) in its column order, one row per
    label; ``with_paper``: the paper's Table 1 row below (the caller's rule,
    :meth:`semidepth.evaluation.run.EvalReport.paper_comparable`; the paper's set only).

    Raises:
        ValueError: ``with_paper`` with another metric set.
    """
    metrics = metrics or metric_set(DEFAULT_METRIC_SET)
    width = max(10, *(len(k) + 2 for k in metrics.keys()))
    lines = [f"{'':<24}" + "".join(f"{k:>{width}}" for k in metrics.keys())]
    for label, m in rows.items():
        lines.append(f"{label:<24}" + "".join(f"{v:>{width}.4f}" for v in metrics.values(m).values()))
    if with_paper and metrics.name != DEFAULT_METRIC_SET:
        raise ValueError(f"the paper's Table 1 row holds the {DEFAULT_METRIC_SET} set, not {metrics.name}")
    if with_paper:
        lines.append(
            f"{'paper (Table 1, semi)':<24}" + "".join(f"{PAPER_TABLE1[k]:>{width}.3f}" for k in metrics.keys())
        )
    return "\n".join(lines)


def write_report(report: EvalReport, path: Path) -> None:
    def clean(obj):
        if isinstance(obj, float) and obj != obj:
            return None
        if isinstance(obj, dict):
            return {k: clean(v) for k, v in obj.items()}
        if isinstance(obj, list):
            return [clean(v) for v in obj]
        return obj

    write_text_atomic(path, json.dumps(clean(report.to_json()), indent=1) + "\n")


def evaluate_checkpoint(
    checkpoint: Path,
    items: list[EvalItem],
    missing: dict[str, str],
    settings: EvalSettings = EvalSettings(),
    height: int | None = None,
    width: int | None = None,
    out: Path | None = None,
    progress: bool = True,
    device: str = "auto",
    post_process: bool = False,
    gt: TruthSpec = TruthSpec(),
    lines: int | None = None,
    save_predictions: Path | None = None,
    scaling: Scaling = Scaling(),
    before_writing: Callable[[dict[str, str]], None] | None = None,
) -> EvalReport:
    """Load a checkpoint, score it on ``items`` and write the metrics JSON to ``out`` (if given).

    Args:
        missing: the selected images not scored, name -> reason (recorded in the report).
        height, width: network input size (default: the checkpoint's training resolution).
        device: where the network runs (``"auto"``: CUDA when available).
        post_process: Monodepth's post-processing with the mirrored image
            (:func:`semidepth.evaluation.inference.post_process_inverse_depth`).
        gt: the truth scored against; ``lines``: the split's line count (``gt_depths``).
        scaling: none (the network is metric), or median / fixed, to compare with methods scored so.
        save_predictions: write the (N, h, w) inverse depths (1/m) at the network's size, in
            the order of ``items``, as a ``.npy`` (monodepth2's layout of saved predictions).
        before_writing: called with the images not scored (name -> reason) before anything is
            written; an exception it raises (``--strict``'s refusal) leaves nothing written.
    """
    net = load_inference_model(checkpoint, height, width, device, post_process)
    report, kept = evaluate_items(
        net,
        items,
        settings,
        progress=progress,
        gt=gt,
        scaling=scaling,
        lines=lines,
        keep_predictions=save_predictions is not None,
    )
    report.missing = {**missing, **report.missing}
    if before_writing is not None:
        before_writing(report.missing)
    if save_predictions is not None and kept is not None:
        with atomic_path(save_predictions) as tmp, open(tmp, "wb") as f:
            np.save(f, kept.astype(np.float32))
    if out is not None:
        write_report(report, out)
    return report
