"""``semidepth evaluate``'s scoring of a network (:func:`evaluate_checkpoint`) or of another
method's predictions (:func:`evaluate_prediction_file`) on a selection's frames, each image at
its own size against its full-resolution truth."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np

from kitbase.atomic import atomic_path
from kitbase.console import progress_bar
from kitbase.errors import KittiFormatError
from kitbase.metrics import DepthMetrics
from kitbase.protocol import KB_HEIGHT, KB_WIDTH, check_kb_size, kb_cut, kb_paste
from kittiprep.io.images import read_depth_png, read_rgb
from semidepth.evaluation.files import PredictionFile, prediction_at
from semidepth.evaluation.frames import EvalItem, Frames, TruthReader
from semidepth.evaluation.inference import depth_unclamped, predict_both
from semidepth.evaluation.protocol import AFFINE_INVERSE, Fit, beyond_lidar_region, evaluate_image, score, scored_mask
from semidepth.evaluation.report import EvalReport, Evaluation, write_report

NO_SCORED_PIXEL = "no truth among the protocol's pixels"
NO_SCALE_FITS = (
    "no scale fits its prediction (fewer than two scored pixels with a finite, positive predicted depth, "
    "or all of them equal)"
)


def _score(
    report: EvalReport, groups: dict[str, list[DepthMetrics]], item: EvalItem, pred: np.ndarray, gt: np.ndarray
) -> None:
    """Score one image's prediction (m, its truth's size, not clamped) into ``report``. An image
    without truth among the scored pixels is not scored, unless it has dense truth and a scale
    that needs no truth (its row: the dense metrics alone); nor is one whose scale cannot be fitted."""
    settings = report.settings
    lo, hi = settings.min_depth, settings.max_depth
    mask = scored_mask(gt, settings)
    pixels = int(mask.sum())
    if not pixels and (report.scaling.needs_truth or item.dense is None):
        report.missing[item.name] = NO_SCORED_PIXEL
        return
    size = [int(gt.shape[1]), int(gt.shape[0])]  # (width, height) scored at
    row: dict = {"name": item.name, "cam": item.cam, "size": size, "pixels": pixels}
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
        scaled = np.clip(fit.depth(pred[mask].astype(np.float64), hi), lo, hi)
        row["median_depth_m"] = {"predicted": float(np.median(scaled)), "truth": float(np.median(gt[mask]))}
    if item.dense is not None:
        # "The whole image": no crop, only the depth range (sky has no truth).
        whole = replace(settings, crop="none")
        dense = read_depth_png(item.dense, (gt.shape[1], gt.shape[0]))
        clamped = np.clip(fit.depth(pred, hi), lo, hi)
        results["dense"] = evaluate_image(clamped, dense, whole)
        results["beyond_lidar"] = evaluate_image(clamped, dense, whole, beyond_lidar_region(gt))
    for key, m in results.items():
        row[key] = asdict(m)
        groups.setdefault(key, []).append(m)
    report.per_image.append(row)


def _finish(report: EvalReport, groups: dict[str, list[DepthMetrics]], frames: Frames) -> EvalReport:
    """The means of ``groups``; the selection's images not scored ahead of those found here."""
    report.means = {k: DepthMetrics.mean(v) for k, v in groups.items()}
    report.missing = {**frames.missing, **report.missing}
    return report


def evaluate_prediction_file(
    predictions: PredictionFile, frames: Frames, evaluation: Evaluation = Evaluation(), out: Path | None = None
) -> EvalReport:
    """Score another method's predictions as a network's (each brought to its truth's size,
    scaled by ``evaluation.scaling``) on per-line ``frames``; the report is written to ``out``."""
    items = frames.items
    preds, rows = predictions.rows([item.name for item in items], [item.index for item in items], frames.lines)
    report = evaluation.report(predictions.describe())
    read_truth = TruthReader(evaluation.truth, frames.lines)
    kb_crop = evaluation.pixels.kb_crop
    groups: dict[str, list[DepthMetrics]] = {}
    bar = progress_bar(items, desc="evaluate", unit="image", disable=not evaluation.running.progress)
    for item, row in zip(bar, rows):
        truth, where = read_truth(item)
        if kb_crop:
            check_kb_size(where, *truth.shape)
        pred = _prediction_map(preds[row], predictions.kind, truth.shape, kb_crop, predictions.path)
        _score(report, groups, item, pred, truth)
    _finish(report, groups, frames)
    if out is not None:
        write_report(report, out)
    return report


def _prediction_map(
    pred: np.ndarray, kind: str, shape: tuple[int, int], kb_crop: bool, source: Path | str = "predictions"
) -> np.ndarray:
    """A predictions file's map as depth at the truth's ``shape``. With ``kb_crop`` it covers the
    KB window only (inf elsewhere): a map of the truth's size is cut to it, one of the window's
    aspect is it, any other is refused (KittiFormatError naming ``source``)."""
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


def evaluate_checkpoint(
    checkpoint: Path,
    frames: Frames,
    evaluation: Evaluation = Evaluation(),
    out: Path | None = None,
    save_predictions: Path | None = None,
    before_writing: Callable[[dict[str, str]], None] | None = None,
) -> EvalReport:
    """Score a checkpoint on ``frames``: each image predicted at the network's size, resized to its
    own. Writes the metrics JSON to ``out`` and the (N, h, w) network-size inverse depths (1/m,
    monodepth2's ``--save_pred_disps`` layout) to ``save_predictions`` (``.npy``), if given.
    ``before_writing`` is called with the images not scored first: an exception it raises leaves
    nothing written."""
    net = evaluation.running.load(checkpoint)
    kb_crop = evaluation.pixels.kb_crop
    report = evaluation.report(net.describe())
    read_truth = TruthReader(evaluation.truth, frames.lines)
    groups: dict[str, list[DepthMetrics]] = {}
    kept = []
    for item in progress_bar(frames.items, desc="evaluate", unit="image", disable=not evaluation.running.progress):
        rgb = read_rgb(item.image)
        if kb_crop:
            check_kb_size(item.image, *rgb.shape[:2])
        truth, where = read_truth(item)
        small, rho = predict_both(net, rgb, kb_crop)
        if rho.shape != truth.shape:
            raise KittiFormatError(
                where,
                f"ground truth {truth.shape[1]}x{truth.shape[0]} does "
                f"not match its image {rgb.shape[1]}x{rgb.shape[0]}",
            )
        if save_predictions is not None:
            kept.append(small)
        _score(report, groups, item, depth_unclamped(rho), truth)
    _finish(report, groups, frames)
    if before_writing is not None:
        before_writing(report.missing)
    if save_predictions is not None and kept:
        with atomic_path(save_predictions) as tmp, open(tmp, "wb") as f:
            np.save(f, np.stack(kept).astype(np.float32))
    if out is not None:
        write_report(report, out)
    return report
