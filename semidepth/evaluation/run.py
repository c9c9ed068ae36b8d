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
from kittiprep.io.frame_selection import find_frames, selected_refs
from kittiprep.io.images import read_depth_png, read_rgb
from kittiprep.io.layout import AUTO, annotated_maps, truth_depth_path
from kittiprep.io.splits import FrameRef
from kitbase.metrics import DepthMetrics
from semidepth.evaluation.evaluate import EvalSettings, beyond_lidar_region, evaluate_image, format_table
from semidepth.evaluation.inference import InferenceModel, depth_from_inverse, load_inference_model, predict_with

SIDES = {2: "l", 3: "r"}  # monodepth2's names of the left (camera 2) and right (camera 3) image
NO_GROUND_TRUTH = "no annotated map"


@dataclass(frozen=True)
class EvalItem:
    """One test image: its camera's image, sparse truth and (synthetic world only) dense truth.

    Attributes:
        name: ``<date>/<drive> <frame> <l|r>``.
        cam: 2 (left) or 3 (right): the image and both truths are that camera's.
    """

    name: str
    image: Path
    gt: Path
    dense: Path | None = None
    cam: int = 2


@dataclass
class EvalReport:
    """Per-image metrics and their means (over ``sparse`` truth; ``dense`` and
    ``beyond_lidar`` where dense truth exists), and how the predictions were made
    (:meth:`InferenceModel.describe`: input size, post-processing)."""

    settings: EvalSettings
    inference: dict = field(default_factory=dict)
    per_image: list[dict] = field(default_factory=list)
    missing: dict[str, str] = field(default_factory=dict)
    means: dict[str, DepthMetrics] = field(default_factory=dict)

    def table(self) -> str:
        return format_table({f"{k} ({self.count(k)})": v for k, v in self.means.items()})

    def count(self, key: str) -> int:
        return sum(1 for r in self.per_image if key in r)

    def to_json(self) -> dict:
        return {"settings": vars(self.settings), "inference": self.inference, "images": len(self.per_image),
                "missing": self.missing, "missing_ground_truth": [k for k, v in self.missing.items() if v == NO_GROUND_TRUTH],
                "mean": {k: v.as_dict() for k, v in self.means.items()}, "per_image": self.per_image}

    def missing_lines(self) -> list[str]:
        """What a user reads of the images not scored: a count per reason, and a few names."""
        by_reason: dict[str, list[str]] = {}
        for name, reason in self.missing.items():
            by_reason.setdefault(reason, []).append(name)
        return [f"{len(names)} images not scored, {reason}: " + ", ".join(names[:3]) + (" ..." if len(names) > 3 else "")
                for reason, names in by_reason.items()]


def image_name(ref: FrameRef, cam: int) -> str:
    """``<date>/<drive> <frame> <l|r>``: a frame's image of ``cam``, as a monodepth2 split line names it."""
    return f"{ref.key} {SIDES[cam]}"


def eval_items(raw: Path, annotated: Path, refs: list[FrameRef], truth: Path | None = None,
               image_ext: str = AUTO) -> tuple[list[EvalItem], dict[str, str]]:
    """The images of ``refs`` (each frame's cameras, ``FrameRef.cams``) that have an image and
    an annotated map, and the others by :func:`image_name` with the reason.

    The frames' images are found by :func:`kittiprep.io.frame_selection.find_frames` (the rule
    the cache's plan uses too); the annotated map of camera ``c`` is looked for in ``train/``
    or ``val/`` (or the split's subset), the dense truth (synthetic world) beside it.
    """
    per_image = [replace(ref, cams=(cam,)) for ref in refs for cam in ref.cams]
    found, lacking = find_frames(raw, per_image, None, image_ext)
    missing = {image_name(ref, ref.cams[0]): reason for ref, reason in lacking}
    items = []
    for frame in found:
        ref, cam = frame.ref, frame.cams[0]
        gt = annotated_maps(annotated, ref.drive, ref.frame, (cam,), ref.subset)
        if gt is None:
            missing[image_name(ref, cam)] = NO_GROUND_TRUTH
            continue
        dense = truth_depth_path(truth, ref.drive, cam, ref.frame) if truth else None
        items.append(EvalItem(image_name(ref, cam), frame.image(cam), gt[0], dense if dense is not None and dense.is_file() else None, cam))
    order = {image_name(ref, ref.cams[0]): i for i, ref in enumerate(per_image)}
    return items, dict(sorted(missing.items(), key=lambda kv: order[kv[0]]))


def require_items(items: list[EvalItem], missing: dict[str, str], source: Path) -> None:
    """Refuse a selection with no image to score, in one line naming ``source`` and an example.

    Raises:
        ValueError: ``items`` is empty.
    """
    if not items:
        first = next(iter(missing.items()), None)
        raise ValueError(f"{source}: none of its {len(missing)} images has an image and ground truth to score"
                         + (f" (e.g. {first[0]}: {first[1]})" if first else ""))


def items_from_split(raw: Path, annotated: Path, split_file: Path, truth: Path | None = None,
                     image_ext: str = AUTO) -> tuple[list[EvalItem], dict[str, str]]:
    """The images a split file names (``l``: camera 2, ``r``: camera 3; a frame named twice is
    scored on both) that exist with an annotated map; the others by name with the reason.

    Raises:
        KittiFormatError: the raw root or the split file does not exist, or a malformed split.
        ValueError: no image of the split can be scored.
    """
    refs, _ = selected_refs(raw, split_file)
    items, missing = eval_items(raw, annotated, refs, truth, image_ext)
    require_items(items, missing, split_file)
    return items, missing


def items_from_cache(cache: Path, raw: Path | None = None, annotated: Path | None = None, truth: Path | None = None,
                     image_ext: str = AUTO, verify: bool = False) -> tuple[list[EvalItem], dict[str, str]]:
    """The cache's frames as evaluation items (left image, annotated map at full size).

    Evaluation uses the ground truth at its own resolution, as the protocol asks, so
    the cache only says *which* frames: ``raw`` and ``annotated`` default to the roots
    recorded in the cache's configuration. The cache is checked at open as the trainer's
    reader checks it (:func:`kittiprep.cache.file.open_cache`); with ``verify``, every
    sample's build-time checksum too (its frame id is part of it).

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
    if raw is None or annotated is None:
        raise ValueError(f"{cache}: give --raw and --annotated (the cache does not record them)")
    items, missing = eval_items(raw, annotated, [FrameRef(date, drive, frame) for date, drive, frame in ids], truth, image_ext)
    require_items(items, missing, cache)
    return items, missing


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
        row: dict = {"name": item.name, "cam": item.cam, "size": [int(gt.shape[1]), int(gt.shape[0])]}  # (width, height) it was scored at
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


def evaluate_checkpoint(checkpoint: Path, items: list[EvalItem], missing: dict[str, str], settings: EvalSettings = EvalSettings(),
                        height: int | None = None, width: int | None = None, out: Path | None = None, progress: bool = True,
                        device: str = "auto", post_process: bool = False) -> EvalReport:
    """Load a checkpoint, score it on ``items`` and write the metrics JSON to ``out`` (if given).

    Args:
        missing: the selected images not scored, name -> reason (recorded in the report).
        height, width: network input size (default: the checkpoint's training resolution).
        device: where the network runs (``"auto"``: CUDA when available).
        post_process: Monodepth's post-processing with the mirrored image
            (:func:`semidepth.evaluation.inference.post_process_inverse_depth`).
    """
    net = load_inference_model(checkpoint, height, width, device, post_process)
    report = evaluate_items(net, items, settings, progress=progress)
    report.missing = dict(missing)
    if out is not None:
        write_report(report, out)
    return report
