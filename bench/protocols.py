"""How much the protocol moves the number: one set of predictions scored on each named protocol.

    python bench/protocols.py --raw RAW --annotated ANNOT --split SPLIT
        (--checkpoint MODEL | --predictions FILE.npy --prediction-kind depth|disparity) [--out FILE.json]

Scores the same predictions with ``semidepth evaluate``'s code on ``semidepth`` (the paper's
Table 1: annotated maps, Garg crop, truth within 1e-3..80 m), ``eigen_benchmark``
(monodepth2's: the same maps, every pixel with truth, no crop) and ``eigen`` (monodepth2's
raw-scan truth as its ``export_gt_depth.py`` makes it), and on the raw scan at pixel centres
(``--ground-truth lidar`` alone), each without and with the KB crop (``semidepth`` with it is
``garg_kb``, ``eigen_benchmark`` with it ``kitti_benchmark``), and on ``garg_kb_window`` (the
Garg fractions of the KB window, AdaBins' convention), on the split's images that have
an annotated map (so every row scores the same images). A predictions file of full-frame maps
is cut to the KB window for the rows with the crop. Prints, per metric set
(:data:`kitbase.metrics.METRIC_SETS`), one table: per row, the images, the truth pixels scored
per image and the set's metrics; and, of the annotated maps, the share of their pixels past
80 m and outside the Garg crop, above, below and beside it (what ``eigen_benchmark`` adds).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np

from kitbase.metrics import ALL_FIELDS, METRIC_SETS, DepthMetrics
from kitbase.protocol import MAX_DEPTH_M, crop_mask, kb_cut
from semidepth.evaluation.files import PREDICTION_KINDS, PredictionFile, read_predictions
from semidepth.evaluation.frames import Frames, TruthReader, line_items
from semidepth.evaluation.protocol import choose, protocol_name, scored_mask
from semidepth.evaluation.report import Evaluation, Running
from semidepth.evaluation.run import evaluate_checkpoint, evaluate_prediction_file

BASES = (("semidepth", {}), ("eigen_benchmark", {}), ("eigen", {}), (None, {"kind": "lidar"}))
ROWS = tuple((name, given, kb) for name, given in BASES for kb in (False, True)) + (("garg_kb_window", {}, True),)


def _annotated_names(raw: Path, annotated: Path, split: Path) -> set[str]:
    items, _ = line_items(raw, annotated, split)
    return {it.name for it in items}


def _window_file(predictions: Path, folder: Path) -> Path:
    """The predictions file's full-frame maps cut to the KB window, as a file in ``folder``."""
    cut = folder / "kb_window.npy"
    np.save(cut, np.stack([np.ascontiguousarray(kb_cut(m)) for m in read_predictions(predictions)]))
    return cut


def score_rows(
    raw: Path, annotated: Path, split: Path, checkpoint: Path | None, predictions: Path | None, kind: str
) -> list[dict]:
    """One dict per row of :data:`ROWS`: protocol, KB crop, images, truth pixels per image, every metric (natural units)."""
    keep = _annotated_names(raw, annotated, split)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        window = _window_file(predictions, Path(tmp)) if predictions is not None else None
        for name, given, kb in ROWS:
            truth, settings = choose(name, **given)
            settings = replace(settings, kb_crop=kb)
            items, _ = line_items(raw, annotated, split, gt=truth)
            items = [it for it in items if it.name in keep]
            lines = sum(1 for line in split.read_text().splitlines() if line.strip())
            evaluation = Evaluation(truth, settings, running=Running(device="cpu", progress=False))
            if checkpoint is not None:
                report = evaluate_checkpoint(checkpoint, Frames(items, {}, lines), evaluation)
            else:
                file = PredictionFile(window if kb else predictions, kind)
                report = evaluate_prediction_file(file, Frames(items, {}, lines), evaluation)
            read = TruthReader(truth, lines)
            pixels = [int(scored_mask(read(it)[0], settings).sum()) for it in items]
            rows.append(
                {
                    "protocol": protocol_name(truth, settings),
                    "kb_crop": kb,
                    "truth": report.truth.line(),
                    "images": len(report.per_image),
                    "pixels_per_image": float(np.mean(pixels)),
                    **asdict(report.means["sparse"]),
                }
            )
    return rows


def annotated_shares(raw: Path, annotated: Path, split: Path) -> dict:
    """Of the annotated maps' pixels with truth: the share at or past 80 m, and the shares outside
    the Garg crop above its top rows, below its bottom rows and beside it (the side columns)."""
    truth, _ = choose("eigen_benchmark")
    items, _ = line_items(raw, annotated, split, gt=truth)
    read = TruthReader(truth)
    counts = dict.fromkeys(("pixels", "far", "above", "below", "beside"), 0)
    for it in items:
        gt = read(it)[0]
        has = gt > 0
        inside = crop_mask(*gt.shape, "garg")
        rows = np.flatnonzero(inside.any(axis=1))
        top, bottom = rows[0], rows[-1]
        row = np.arange(gt.shape[0])[:, None]
        counts["pixels"] += int(has.sum())
        counts["far"] += int((has & (gt >= MAX_DEPTH_M)).sum())
        counts["above"] += int((has & (row < top)).sum())
        counts["below"] += int((has & (row > bottom)).sum())
        counts["beside"] += int((has & ~inside & (row >= top) & (row <= bottom)).sum())
    total = counts["pixels"]
    return {"pixels": total, **{k: counts[k] / total for k in ("far", "above", "below", "beside")}}


def table(rows: list[dict], metric_set: str = "paper") -> str:
    """The rows as a markdown table of ``metric_set``'s columns (their units in the heading)."""
    metrics = METRIC_SETS[metric_set]
    heads = [c.key + (f" ({c.unit})" if c.unit else "") for c in metrics.columns]
    lines = [
        f"Metric set `{metric_set}` ({metrics.whose}):",
        "",
        "| protocol | KB crop | truth | images | truth pixels per image | " + " | ".join(heads) + " |",
        "|" + "---|" * (5 + len(heads)),
    ]
    for r in rows:
        values = metrics.values(DepthMetrics(**{k: r[k] for k in ALL_FIELDS}))
        lines.append(
            f"| {r['protocol']} | {'yes' if r['kb_crop'] else 'no'} | {r['truth']} | {r['images']} | "
            f"{r['pixels_per_image']:,.0f} | " + " | ".join(f"{v:.4f}" for v in values.values()) + " |"
        )
    return "\n".join(lines)


def shares_line(shares: dict) -> str:
    return (
        f"Of the annotated maps' {shares['pixels']:,} pixels with truth, {100 * shares['far']:.2f}% are at or past "
        f"{MAX_DEPTH_M:g} m; outside the Garg crop lie {100 * shares['above']:.2f}% above its top row, "
        f"{100 * shares['below']:.2f}% below its bottom row and {100 * shares['beside']:.2f}% beside it: the pixels "
        "eigen_benchmark scores and semidepth does not."
    )


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--raw", required=True, type=Path)
    p.add_argument("--annotated", required=True, type=Path)
    p.add_argument("--split", required=True, type=Path)
    what = p.add_mutually_exclusive_group(required=True)
    what.add_argument("--checkpoint", type=Path)
    what.add_argument("--predictions", type=Path, help="(N, H, W) .npy, one per split line")
    p.add_argument("--prediction-kind", choices=PREDICTION_KINDS, default="depth")
    p.add_argument("--out", type=Path, help="also write the rows as JSON here")
    args = p.parse_args(argv)
    rows = score_rows(args.raw, args.annotated, args.split, args.checkpoint, args.predictions, args.prediction_kind)
    shares = annotated_shares(args.raw, args.annotated, args.split)
    print("\n\n".join(table(rows, name) for name in METRIC_SETS))
    print()
    print(shares_line(shares))
    if args.out:
        args.out.write_text(json.dumps({"rows": rows, "annotated": shares}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
