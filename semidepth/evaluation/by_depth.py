"""The error of a depth prediction split by true depth: which distances make the pooled Abs Rel
(``bench/studies/demo_error_by_depth.py`` prints it for a demo network)."""

from __future__ import annotations

import numpy as np

from kitbase.protocol import MAX_DEPTH_M

BINS_M = (0.0, 5.0, 10.0, 20.0, 40.0, MAX_DEPTH_M)  # bin edges (m), up to the evaluation's cap


def error_by_depth(
    pred: np.ndarray, truth: np.ndarray, select: np.ndarray | None = None, bins: tuple[float, ...] = BINS_M
) -> list[dict]:
    """Per non-empty bin [lo, hi) of true depth: ``lo``, ``hi``, ``share`` of the pixels, ``abs_rel``,
    ``contrib`` (its sum of |pred - truth| / truth over N) and ``median_ratio`` of (N,) clamped
    ``pred`` and ``truth`` > 0 (m). ``select``: the (N,) pixels binned (shares and contributions
    stay of all N, so a split's rows add up to the whole's)."""
    if pred.shape != truth.shape or pred.ndim != 1 or (select is not None and select.shape != pred.shape):
        raise ValueError(
            f"pred, truth (and select): expected (N,) arrays, got {pred.shape}, {truth.shape}"
            f"{'' if select is None else f' and {select.shape}'}"
        )
    if len(bins) < 2 or any(b >= a for a, b in zip(bins[1:], bins[:-1])):
        raise ValueError(f"bins: expected at least two increasing edges, got {bins}")
    if truth.size and not (truth > 0).all():
        raise ValueError(f"truth: expected depths > 0 m, got a minimum of {truth.min():g}")
    rel = np.abs(pred - truth) / truth
    rows = []
    for lo, hi in zip(bins[:-1], bins[1:]):
        sel = (truth >= lo) & (truth < hi)
        if select is not None:
            sel &= select
        if sel.any():
            share, abs_rel, contrib = float(sel.mean()), float(rel[sel].mean()), float(rel[sel].sum() / rel.size)
            ratio = float(np.median(pred[sel] / truth[sel]))
            rows.append(dict(lo=lo, hi=hi, share=share, abs_rel=abs_rel, contrib=contrib, median_ratio=ratio))
    return rows
