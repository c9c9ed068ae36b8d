"""The ablation's tables: metrics per configuration (mean and spread over seeds) and the
paper's claims read off them, each one either held, reversed or within the seeds' noise.

Pure functions of the per-seed metrics; :mod:`pipelines.ablation` reads the files.
"""

from __future__ import annotations

import math

import numpy as np

from kittiprep.metrics import METRIC_NAMES

REGIONS = (
    ("sparse", "against the annotated maps (Garg crop)"),
    ("dense", "against the dense truth (whole image)"),
    ("beyond_lidar", "against the dense truth above the LiDAR's reach"),
)
# (claim, the configuration the paper found better, the one it found worse)
CLAIMS = (
    ("annotated targets beat raw LiDAR (Table 2)", "annotated+lr", "raw+lr"),
    ("the LR term helps (Table 2)", "annotated+lr", "annotated"),
    ("semi-supervised beats unsupervised (Table 1)", "annotated+lr", "unsupervised"),
    ("semi-supervised beats supervised (Table 1)", "annotated+lr", "supervised"),
    ("not a claim: the released code's LiDAR weight 15 against the paper's 150", "annotated+lr-w15", "annotated+lr"),
)
HIGHER_IS_BETTER = {"a1", "a2", "a3"}

# rows: {configuration: [{region: {metric: value or None}} per seed]}
Rows = dict[str, list[dict]]


def values(rows: Rows, name: str, region: str, metric: str) -> np.ndarray:
    """The per-seed values of one metric (the seeds where it exists)."""
    return np.array([r[region][metric] for r in rows.get(name, []) if region in r and r[region].get(metric) is not None], dtype=np.float64)


def spread(v: np.ndarray) -> float:
    """Sample standard deviation (ddof 1); nan for a single seed."""
    return float(v.std(ddof=1)) if v.size > 1 else float("nan")


def metrics_table(rows: Rows, region: str) -> str:
    """Markdown: one row per configuration, ``mean ± sample std`` over seeds per metric."""
    head = "| configuration | seeds | " + " | ".join(METRIC_NAMES) + " |\n|---|---|" + "---|" * len(METRIC_NAMES) + "\n"
    body = ""
    for name in rows:
        cells = []
        for k in METRIC_NAMES:
            v = values(rows, name, region, k)
            cells.append(f"{v.mean():.4f} ± {spread(v):.4f}" if v.size else "n/a")
        body += f"| {name} | {len(rows[name])} | " + " | ".join(cells) + " |\n"
    return head + body


def per_seed_table(rows: Rows, seeds: list[int], metric: str = "abs_rel") -> str:
    """Markdown: the metric of every run, per region and seed."""
    cols = [(region, seed) for region, _ in REGIONS for seed in seeds]
    head = "| configuration | " + " | ".join(f"{region} s{seed}" for region, seed in cols) + " |\n|---|" + "---|" * len(cols) + "\n"
    body = ""
    for name, runs in rows.items():
        cells = []
        for region, seed in cols:
            i = seeds.index(seed)
            value = runs[i].get(region, {}).get(metric) if i < len(runs) else None
            cells.append("n/a" if value is None else f"{value:.4f}")
        body += f"| {name} | " + " | ".join(cells) + " |\n"
    return head + body


def verdict(rows: Rows, better: str, worse: str, region: str, metric: str = "abs_rel") -> tuple[str, float, float]:
    """Whether ``better`` beats ``worse`` on ``metric``, told apart from the seeds' noise.

    Returns:
        ``(word, improvement, t)``: ``improvement`` is how much better ``better``'s mean is
        (positive = as the paper found), ``t`` the Welch statistic of that difference; the
        word is ``holds`` when every seed of ``better`` beats every seed of ``worse``,
        ``reversed`` when every seed of ``worse`` beats every seed of ``better``, else
        ``within noise`` (``n/a`` without values).
    """
    a, b = values(rows, better, region, metric), values(rows, worse, region, metric)
    if not a.size or not b.size:
        return "n/a", float("nan"), float("nan")
    sign = 1.0 if metric in HIGHER_IS_BETTER else -1.0
    improvement = sign * (a.mean() - b.mean())
    se = math.sqrt((a.var(ddof=1) / a.size if a.size > 1 else 0.0) + (b.var(ddof=1) / b.size if b.size > 1 else 0.0))
    t = improvement / se if se > 0 else math.copysign(math.inf, improvement) if improvement else 0.0
    a_worst, a_best = (a.min(), a.max()) if sign > 0 else (a.max(), a.min())
    b_worst, b_best = (b.min(), b.max()) if sign > 0 else (b.max(), b.min())
    if sign * (a_worst - b_best) > 0:
        return "holds", improvement, t
    if sign * (b_worst - a_best) > 0:
        return "reversed", improvement, t
    return "within noise", improvement, t


def claims_table(rows: Rows, metric: str = "abs_rel") -> str:
    """Markdown: each of the paper's claims in each region, with its verdict."""
    head = f"| claim | region | better ({metric}) | worse | improvement | Welch t | verdict |\n|---|---|---|---|---|---|---|\n"
    body = ""
    for claim, better, worse in CLAIMS:
        for region, _ in REGIONS:
            word, improvement, t = verdict(rows, better, worse, region, metric)
            a, b = values(rows, better, region, metric), values(rows, worse, region, metric)
            if word == "n/a":
                if better in rows and worse in rows:
                    body += f"| {claim} | {region} | {better} | {worse} | n/a | n/a | n/a |\n"
                continue
            body += (f"| {claim} | {region} | {better} {a.mean():.4f} | {worse} {b.mean():.4f} | {improvement:+.4f} | "
                     f"{t:.1f} | {word} |\n")
    return head + body
