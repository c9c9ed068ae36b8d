"""``semidepth evaluate``: a network on a split (full-resolution truth) or on a cache."""

from __future__ import annotations

import json
from dataclasses import dataclass, field, replace
from pathlib import Path

from tqdm import tqdm

from kittiprep.errors import KittiFormatError
from kittiprep.io.images import read_depth_png, read_rgb
from kittiprep.metrics import DepthMetrics
from semidepth.evaluation.checkpoints import InferenceModel
from semidepth.evaluation.evaluate import EvalSettings, beyond_lidar_region, evaluate_image, format_table
from semidepth.evaluation.inference import depth_from_inverse, predict_inverse_depth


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
    ``beyond_lidar`` where dense truth exists)."""

    settings: EvalSettings
    per_image: list[dict] = field(default_factory=list)
    missing: list[str] = field(default_factory=list)
    means: dict[str, DepthMetrics] = field(default_factory=dict)

    def table(self) -> str:
        return format_table({f"{k} ({self.count(k)})": v for k, v in self.means.items()})

    def count(self, key: str) -> int:
        return sum(1 for r in self.per_image if key in r)

    def to_json(self) -> dict:
        return {"settings": vars(self.settings), "images": len(self.per_image), "missing_ground_truth": self.missing,
                "mean": {k: v.as_dict() for k, v in self.means.items()}, "per_image": self.per_image}


def items_from_split(raw: Path, annotated: Path, split_file: Path, truth: Path | None = None) -> tuple[list[EvalItem], list[str]]:
    """Test images of a split file with an annotated map; the others are returned by name."""
    from kittiprep.cache.splits import read_split

    split = read_split(split_file)
    items, missing = [], []
    for ref in split.frames:
        image = raw / ref.date / ref.drive / "image_02" / "data" / f"{ref.frame:010d}.png"
        if not image.is_file():
            raise KittiFormatError(image, f"image named by {split_file} line {ref.line} does not exist")
        subsets = [ref.subset] if ref.subset else ["train", "val"]
        gts = [annotated / s / ref.drive / "proj_depth" / "groundtruth" / "image_02" / f"{ref.frame:010d}.png" for s in subsets]
        gt = next((g for g in gts if g.is_file()), None)
        if gt is None:
            missing.append(ref.key)
            continue
        dense = truth / ref.drive / "depth" / "image_02" / f"{ref.frame:010d}.png" if truth else None
        items.append(EvalItem(ref.key, image, gt, dense if dense is not None and dense.is_file() else None))
    return items, missing


def evaluate_items(net: InferenceModel, items: list[EvalItem], settings: EvalSettings, progress: bool = True) -> EvalReport:
    """Predict each image at the network's size, resize to the truth's, score."""
    report = EvalReport(settings)
    groups: dict[str, list[DepthMetrics]] = {}
    for item in tqdm(items, desc="evaluate", unit="image", disable=not progress):
        rgb = read_rgb(item.image)
        gt = read_depth_png(item.gt)
        rho = predict_inverse_depth(net.model, rgb, net.height, net.width)
        if rho.shape != gt.shape:
            raise KittiFormatError(item.gt, f"ground truth {gt.shape[1]}x{gt.shape[0]} does not match its image {rgb.shape[1]}x{rgb.shape[0]}")
        pred = depth_from_inverse(rho, settings.min_depth, settings.max_depth)
        row: dict = {"name": item.name}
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

    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(clean(report.to_json()), indent=1) + "\n")
    tmp.replace(path)
