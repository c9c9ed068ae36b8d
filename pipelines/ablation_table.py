"""The ablation's tables, pure functions of the per-seed metrics: metrics per row and the claims tested
on them (Welch's t: ``holds`` or ``reversed`` where p < :data:`ALPHA`, else ``undecided``; BH q over the
table's tests). :func:`paired` (seed-matched) is a second reading; the verdicts stay Welch's."""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
from scipy import stats

from kitbase.metrics import METRIC_NAMES
from pipelines.ablation_rows import Claim

REGIONS = (
    ("sparse", "against the annotated maps (Garg crop)"),
    ("dense", "against the dense truth (whole image)"),
    ("beyond_lidar", "against the dense truth above the LiDAR's reach"),
)
HIGHER_IS_BETTER = {"a1", "a2", "a3"}
ALPHA = 0.05


# rows: {row name: [{region: {metric: value or None}} per seed]}
Rows = dict[str, list[dict]]


@dataclass(frozen=True)
class ClaimTest:
    """A test of one claim in one region: ``improvement`` (positive in the claim's direction) with its
    95% interval ``low``, ``high``; the statistic ``t``, its ``df`` and the two-sided ``p``."""

    claim: Claim
    region: str
    metric: str
    improvement: float
    low: float
    high: float
    t: float
    df: float
    p: float

    @property
    def verdict(self) -> str:
        if not math.isfinite(self.p) or self.p >= ALPHA:
            return "undecided"
        return "holds" if self.improvement > 0 else "reversed"


@dataclass(frozen=True)
class WelchResult(ClaimTest):
    """Welch's test: the rows' means and seed counts, and Cohen's ``d``, the improvement over
    ``sqrt((s_better^2 + s_worse^2) / 2)`` (nan when both rows agree exactly across seeds)."""

    better_mean: float
    worse_mean: float
    n_better: int
    n_worse: int
    d: float


def values(rows: Rows, name: str, region: str, metric: str) -> np.ndarray:
    """The per-seed values of one metric (the seeds where it exists)."""
    found = [r[region][metric] for r in rows.get(name, []) if region in r and r[region].get(metric) is not None]
    return np.array(found, dtype=np.float64)


def spread(v: np.ndarray) -> float:
    """Sample standard deviation (ddof 1); nan for a single seed."""
    return float(v.std(ddof=1)) if v.size > 1 else float("nan")


def direction(metric: str) -> float:
    """+1 where a higher ``metric`` is better (the delta thresholds), -1 where lower is (the errors)."""
    return 1.0 if metric in HIGHER_IS_BETTER else -1.0


def welch(rows: Rows, claim: Claim, region: str, metric: str = "abs_rel") -> WelchResult | None:
    """Welch's t-test of ``claim`` (None when a row has fewer than 2 seeds with the metric)."""
    a, b = values(rows, claim.better, region, metric), values(rows, claim.worse, region, metric)
    if a.size < 2 or b.size < 2:
        return None
    sign = direction(metric)
    # ttest_ind tests mean(a) - mean(b); the claim's direction is sign * that.
    result = stats.ttest_ind(a, b, equal_var=False)
    ci = result.confidence_interval(0.95)
    low, high = sorted((sign * float(ci.low), sign * float(ci.high)))
    improvement = sign * float(a.mean() - b.mean())
    pooled = math.sqrt((a.var(ddof=1) + b.var(ddof=1)) / 2)
    d = improvement / pooled if pooled > 0 else float("nan")
    stat = (sign * float(result.statistic), float(result.df), float(result.pvalue))
    means = (float(a.mean()), float(b.mean()))
    return WelchResult(claim, region, metric, improvement, low, high, *stat, *means, int(a.size), int(b.size), d)


@dataclass(frozen=True)
class PairedResult(ClaimTest):
    """The seed-matched test: the mean per-seed improvement, the paired ``t`` with ``pairs - 1`` df, and
    ``r``, the rows' correlation across seeds. A difference the same at every seed has p nan."""

    pairs: int
    r: float


def paired(rows: Rows, claim: Claim, region: str, metric: str = "abs_rel") -> PairedResult | None:
    """The seed-matched test of ``claim`` (``rows[name][i]`` is seed ``i``'s run in every row): the per-seed
    differences against zero. None with fewer than 2 seeds that both rows have the metric for."""

    def at(name: str) -> list[float | None]:
        return [r.get(region, {}).get(metric) for r in rows.get(name, [])]

    pairs = [(a, b) for a, b in zip(at(claim.better), at(claim.worse)) if a is not None and b is not None]
    if len(pairs) < 2:
        return None
    a, b = (np.array(v, dtype=np.float64) for v in zip(*pairs))
    diff = direction(metric) * (a - b)
    mean, nan = float(diff.mean()), float("nan")
    if np.allclose(diff, diff[0], rtol=1e-9, atol=1e-12):  # the same difference at every seed: no spread
        return PairedResult(claim, region, metric, mean, mean, mean, nan, float(len(pairs) - 1), nan, len(pairs), nan)
    result = stats.ttest_rel(diff, np.zeros_like(diff))
    ci = result.confidence_interval(0.95)
    r = float(np.corrcoef(a, b)[0, 1]) if a.std() > 0 and b.std() > 0 else nan
    stat = (float(result.statistic), float(result.df), float(result.pvalue))
    return PairedResult(claim, region, metric, mean, float(ci.low), float(ci.high), *stat, len(pairs), r)


def paired_table(results: list[PairedResult]) -> str:
    """Markdown: each claim in each region with its seed-matched test."""
    columns = "claim|region|seeds|improvement [95% CI]|r across seeds|paired t (df)|p|BH q|seed-matched reading"

    def cells(t: PairedResult, q: float) -> tuple[str, ...]:
        stat = f"{t.t:.2f} ({t.df:.0f})"
        return t.claim.text, t.region, str(t.pairs), _interval(t), _r(t.r), stat, _p(t.p), _p(q), t.verdict

    return _table(columns.split("|"), (cells(t, q) for t, q in zip(results, q_values(results))))


def claim_tests(rows: Rows, claims: tuple[Claim, ...], metric: str = "abs_rel", test=welch) -> list[ClaimTest]:
    """Every claim in every region that ``test`` (:func:`welch` or :func:`paired`) can test."""
    out = (test(rows, c, region, metric) for c in claims for region, _ in REGIONS)
    return [t for t in out if t is not None]


def q_values(results: list[ClaimTest]) -> list[float]:
    """Benjamini-Hochberg adjusted p-values over ``results``."""
    p = np.array([t.p for t in results], dtype=np.float64)
    ok = np.isfinite(p)
    q = np.full(p.shape, np.nan)
    if ok.any():
        q[ok] = stats.false_discovery_control(p[ok])
    return q.tolist()


def claims_table(results: list[WelchResult]) -> str:
    """Markdown: each claim in each region with its test and verdict."""
    columns = "claim|region|better row (mean)|worse row (mean)|improvement [95% CI]|d|Welch t (df)|p|BH q|verdict"

    def cells(t: WelchResult, q: float) -> tuple[str, ...]:
        better, worse = f"{t.claim.better} {t.better_mean:.4f}", f"{t.claim.worse} {t.worse_mean:.4f}"
        stat, verdict = f"{t.t:.2f} ({t.df:.1f})", f"**{t.verdict}**"
        return t.claim.text, t.region, better, worse, _interval(t), f"{t.d:+.2f}", stat, _p(t.p), _p(q), verdict

    return _table(columns.split("|"), (cells(t, q) for t, q in zip(results, q_values(results))))


def _table(columns: list[str], lines: Iterable[Iterable[str]]) -> str:
    """Markdown: the ``columns``' heading, then a line of each of ``lines``' cells."""
    head = "| " + " | ".join(columns) + " |\n|" + "---|" * len(columns) + "\n"
    return head + "".join("| " + " | ".join(cells) + " |\n" for cells in lines)


def _interval(t: ClaimTest) -> str:
    return f"{t.improvement:+.4f} [{t.low:+.4f}, {t.high:+.4f}]"


def _r(r: float) -> str:
    return f"{r:+.2f}" if math.isfinite(r) else "n/a"


def _p(p: float) -> str:
    if not math.isfinite(p):
        return "n/a"
    return f"{p:.2g}" if p >= 1e-4 else "<1e-4"


def metrics_table(rows: Rows, region: str) -> str:
    """Markdown: one row per ablation row, ``mean ± sample std`` over seeds per metric."""
    found = {name: [values(rows, name, region, k) for k in METRIC_NAMES] for name in rows}
    cells = {name: [f"{v.mean():.4f} ± {spread(v):.4f}" if v.size else "n/a" for v in vs] for name, vs in found.items()}
    return _table(["row", "seeds", *METRIC_NAMES], ([name, str(len(rows[name])), *c] for name, c in cells.items()))


def per_seed_column(region: str, seed: int) -> str:
    """The heading of one column of :func:`per_seed_table`: ``<region> s<seed>``."""
    return f"{region} s{seed}"


def per_seed_table(rows: Rows, seeds: list[int], metric: str = "abs_rel") -> str:
    """Markdown: the metric of every run, per region and seed (columns :func:`per_seed_column`)."""
    cols = [(region, seed) for region, _ in REGIONS for seed in seeds]
    head = "| row | " + " | ".join(per_seed_column(*c) for c in cols) + " |\n|---|" + "---|" * len(cols) + "\n"
    body = ""
    for name, runs in rows.items():
        found = [runs[i].get(r, {}).get(metric) if (i := seeds.index(s)) < len(runs) else None for r, s in cols]
        body += f"| {name} | " + " | ".join("n/a" if v is None else f"{v:.4f}" for v in found) + " |\n"
    return head + body
