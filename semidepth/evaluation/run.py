"""``semidepth evaluate``: a network on a split's frames or a cache's frames, against the
full-resolution truth. :func:`evaluate_checkpoint` is the one call the command and the
pipelines make."""

from __future__ import annotations

import json
from dataclasses import dataclass, field, replace
from pathlib import Path

from tqdm import tqdm

from kitbase.atomic import write_text_atomic
from kitbase.errors import KittiFormatError
from kittiprep.io.images import read_depth_png, read_rgb
from kittiprep.io.layout import AUTO, DrivePaths, annotated_maps, truth_depth_path
from kitbase.metrics import DepthMetrics
from semidepth.evaluation.evaluate import EvalSettings, beyond_lidar_region, evaluate_image, format_table
from semidepth.evaluation.inference import InferenceModel, depth_from_inverse, load_inference_model, predict_with

CAM = 2  # the left colour camera is evaluated


@dataclass(frozen=True)
class EvalItem:
    """One test image: its left image, sparse truth and (synthetic world only) dense truth."""

    name: str
    image: Path
    gt: Path
    dense: Path | None = None


@dataclass
class EvalReport:
    """Per-image metrics and their means (over ``sparse`` truth; ``dense`` and
    ``beyond_lidar`` where dense truth exists), and how the predictions were made
    (:meth:`InferenceModel.describe`: input size, post-processing)."""

    settings: EvalSettings
    inference: dict = field(default_factory=dict)
    per_image: list[dict] = field(default_factory=list)
    missing: list[str] = field(default_factory=list)
    means: dict[str, DepthMetrics] = field(default_factory=dict)

    def table(self) -> str:
        return format_table({f"{k} ({self.count(k)})": v for k, v in self.means.items()})

    def count(self, key: str) -> int:
        return sum(1 for r in self.per_image if key in r)

    def to_json(self) -> dict:
        return {"settings": vars(self.settings), "inference": self.inference, "images": len(self.per_image), "missing_ground_truth": self.missing,
                "mean": {k: v.as_dict() for k, v in self.means.items()}, "per_image": self.per_image}


class DriveLayouts:
    """The :class:`DrivePaths` of a raw root's drives, the image extension found once per drive."""

    def __init__(self, raw: Path, image_ext: str = AUTO) -> None:
        self.raw, self.image_ext, self._known = raw, image_ext, {}

    def __call__(self, date: str, drive: str) -> DrivePaths:
        if drive not in self._known:
            self._known[drive] = DrivePaths.in_raw(self.raw, date, drive, self.image_ext, (CAM,))
        return self._known[drive]


def frame_item(paths: DrivePaths, annotated: Path, truth: Path | None, frame: int, name: str, missing_image: str,
               subset: str | None = None) -> EvalItem | None:
    """One frame's left image (``.png`` or ``.jpg``, as ``paths`` says), annotated map (in
    ``train/`` or ``val/``, or ``subset``) and dense truth; None where it has no annotated map.

    Raises:
        KittiFormatError: the image does not exist (``missing_image`` says who named it).
    """
    image = paths.image(CAM, frame)
    if not image.is_file():
        raise KittiFormatError(image, missing_image)
    drive = paths.name
    gt = annotated_maps(annotated, drive, frame, (CAM,), subset)
    if gt is None:
        return None
    dense = truth_depth_path(truth, drive, CAM, frame) if truth else None
    return EvalItem(name, image, gt[0], dense if dense is not None and dense.is_file() else None)


def _collect(frames) -> tuple[list[EvalItem], list[str]]:
    items, missing = [], []
    for name, item in frames:
        (missing.append(name) if item is None else items.append(item))
    return items, missing


def items_from_split(raw: Path, annotated: Path, split_file: Path, truth: Path | None = None,
                     image_ext: str = AUTO) -> tuple[list[EvalItem], list[str]]:
    """Test images of a split file with an annotated map; the others are returned by name."""
    from kittiprep.io.splits import read_split

    split = read_split(split_file)
    layouts = DriveLayouts(raw, image_ext)
    return _collect((ref.key, frame_item(layouts(ref.date, ref.drive), annotated, truth, ref.frame, ref.key,
                                         f"image named by {split_file} line {ref.line} does not exist", ref.subset))
                    for ref in split.frames)


def items_from_cache(cache: Path, raw: Path | None = None, annotated: Path | None = None, truth: Path | None = None,
                     image_ext: str = AUTO, verify: bool = False) -> tuple[list[EvalItem], list[str]]:
    """The cache's frames as evaluation items (left image, annotated map at full size).

    Evaluation uses the ground truth at its own resolution, as the protocol asks, so
    the cache only says *which* frames: ``raw`` and ``annotated`` default to the roots
    recorded in the cache's configuration. The cache is checked at open as the trainer's
    reader checks it (:func:`kittiprep.cache.verify.check_at_open`); with ``verify``, every
    sample's build-time checksum too (its frame id is part of it).

    Raises:
        KittiFormatError: the cache is missing, unfinished, malformed or empty, or (with
            ``verify``) a sample does not match its checksum.
    """
    from kittiprep.cache.schema import CHECKSUM, SampleReader, open_cache
    from kittiprep.cache.verify import check_at_open, read_checked

    with open_cache(cache) as f:
        check_at_open(f, cache)
        config = json.loads(f.attrs.get("config", "{}"))
        ids = list(zip((d.decode() for d in f["frame_id/date"][()]), (d.decode() for d in f["frame_id/drive"][()]),
                       (int(x) for x in f["frame_id/frame"][()])))
        if verify:
            reader, stored = SampleReader(f), f[CHECKSUM][:]
            for i in range(reader.n):
                read_checked(reader, stored, i, cache)
    raw = raw or (Path(config["raw"]) if config.get("raw") else None)
    annotated = annotated or (Path(config["annotated"]) if config.get("annotated") else None)
    if raw is None or annotated is None:
        raise ValueError(f"{cache}: give --raw and --annotated (the cache does not record them)")
    layouts = DriveLayouts(raw, image_ext)
    return _collect((f"{date}/{drive} {frame}", frame_item(layouts(date, drive), annotated, truth, frame, f"{date}/{drive} {frame}",
                                                            "image of a cached frame does not exist"))
                    for date, drive, frame in ids)


def evaluate_items(net: InferenceModel, items: list[EvalItem], settings: EvalSettings, progress: bool = True) -> EvalReport:
    """Predict each image at the network's size, resize to that image's own size (KITTI's five
    recording days differ), score; each row records the (width, height) it was scored at."""
    report = EvalReport(settings, net.describe())
    groups: dict[str, list[DepthMetrics]] = {}
    for item in tqdm(items, desc="evaluate", unit="image", disable=not progress):
        rgb = read_rgb(item.image)
        gt = read_depth_png(item.gt)
        rho = predict_with(net, rgb)
        if rho.shape != gt.shape:
            raise KittiFormatError(item.gt, f"ground truth {gt.shape[1]}x{gt.shape[0]} does not match its image {rgb.shape[1]}x{rgb.shape[0]}")
        pred = depth_from_inverse(rho, settings.min_depth, settings.max_depth)
        row: dict = {"name": item.name, "size": [int(gt.shape[1]), int(gt.shape[0])]}  # (width, height) it was scored at
        results = {"sparse": evaluate_image(pred, gt, settings)}
        if item.dense is not None:
            # "The whole image": no crop, only the depth range (sky has no truth).
            whole = replace(settings, crop="none")
            dense = read_depth_png(item.dense, (gt.shape[1], gt.shape[0]))
            results["dense"] = evaluate_image(pred, dense, whole)
            results["beyond_lidar"] = evaluate_image(pred, dense, whole, beyond_lidar_region(gt))
        for key, m in results.items():
            row[key] = m.as_dict()
            groups.setdefault(key, []).append(m)
        report.per_image.append(row)
    report.means = {k: DepthMetrics.mean(v) for k, v in groups.items()}
    return report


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


def evaluate_checkpoint(checkpoint: Path, items: list[EvalItem], missing: list[str], settings: EvalSettings = EvalSettings(),
                        height: int | None = None, width: int | None = None, out: Path | None = None, progress: bool = True,
                        device: str = "auto", post_process: bool = False) -> EvalReport:
    """Load a checkpoint, score it on ``items`` and write the metrics JSON to ``out`` (if given).

    Args:
        missing: names of the selected frames without ground truth (recorded in the report).
        height, width: network input size (default: the checkpoint's training resolution).
        device: where the network runs (``"auto"``: CUDA when available).
        post_process: Monodepth's post-processing with the mirrored image
            (:func:`semidepth.evaluation.inference.post_process_inverse_depth`).
    """
    net = load_inference_model(checkpoint, height, width, device, post_process)
    report = evaluate_items(net, items, settings, progress=progress)
    report.missing = missing
    if out is not None:
        write_report(report, out)
    return report
