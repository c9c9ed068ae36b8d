"""Depth metrics over matched predicted and true depths (m): the paper's Table 1 (Eigen et
al.), the field's additions and the KITTI benchmarks', and the named sets they are shown in.

Averaging over images (per image, then the mean) is the caller's. With d = log(pred) - log(gt):
``silog`` = 100 sqrt(mean(d^2) - mean(d)^2); ``log10`` = mean |log10(pred) - log10(gt)|;
``sq_err_rel`` = mean(((pred - gt) / gt)^2) (KITTI's, unlike Eigen's ``sq_rel`` =
mean((pred - gt)^2 / gt)); ``mae`` (m); ``irmse``, ``imae`` of 1/pred - 1/gt (1/m).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, fields

import numpy as np

# The paper's Table 1 columns, in its order.
METRIC_NAMES = ("abs_rel", "sq_rel", "rmse", "rmse_log", "a1", "a2", "a3")


@dataclass(frozen=True)
class DepthMetrics:
    """Every metric of one image (or a mean over images), in natural units: ``abs_rel``,
    ``sq_rel`` (m), ``rmse`` (m), ``rmse_log``, the fractions ``a1..a3`` with max(p/g, g/p) <
    1.25^k, ``silog`` (x100), ``log10``, ``sq_err_rel``, ``mae`` (m), ``irmse`` and ``imae`` (1/m)."""

    abs_rel: float
    sq_rel: float
    rmse: float
    rmse_log: float
    a1: float
    a2: float
    a3: float
    silog: float = float("nan")
    log10: float = float("nan")
    sq_err_rel: float = float("nan")
    mae: float = float("nan")
    irmse: float = float("nan")
    imae: float = float("nan")

    def as_dict(self, names: tuple[str, ...] = METRIC_NAMES) -> dict[str, float]:
        """``names`` (default the paper's seven) by value, natural units."""
        return {k: getattr(self, k) for k in names}

    @classmethod
    def mean(cls, items: list[DepthMetrics]) -> DepthMetrics:
        """Mean over images (NaN entries, from images with no pixel, are ignored)."""
        names = [f.name for f in fields(cls)]
        values = np.array([[getattr(m, k) for k in names] for m in items], dtype=np.float64)
        if values.size == 0:
            return cls(*([float("nan")] * len(names)))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # a column all NaN stays NaN
            return cls(*(float(v) for v in np.nanmean(values, axis=0)))


ALL_FIELDS = tuple(f.name for f in fields(DepthMetrics))


def depth_metrics(pred: np.ndarray, gt: np.ndarray) -> DepthMetrics:
    """Metrics of (N,) positive depths ``pred`` against ``gt`` (m); all NaN when N = 0."""
    pred = np.asarray(pred, dtype=np.float64).ravel()
    gt = np.asarray(gt, dtype=np.float64).ravel()
    if pred.shape != gt.shape:
        raise ValueError(f"pred and gt: expected the same shape, got {pred.shape} and {gt.shape}")
    if pred.size == 0:
        return DepthMetrics(*([float("nan")] * len(ALL_FIELDS)))
    if not (np.all(pred > 0) and np.all(gt > 0)):
        raise ValueError("pred and gt: expected positive depths")
    ratio = np.maximum(pred / gt, gt / pred)
    diff = pred - gt
    d = np.log(pred) - np.log(gt)
    inverse = 1.0 / pred - 1.0 / gt
    return DepthMetrics(
        abs_rel=float(np.mean(np.abs(diff) / gt)),
        sq_rel=float(np.mean(diff**2 / gt)),
        rmse=float(np.sqrt(np.mean(diff**2))),
        rmse_log=float(np.sqrt(np.mean(d**2))),
        a1=float(np.mean(ratio < 1.25)),
        a2=float(np.mean(ratio < 1.25**2)),
        a3=float(np.mean(ratio < 1.25**3)),
        # max(0, .): mean(d^2) - mean(d)^2 is a variance, negative only by rounding.
        silog=float(100.0 * np.sqrt(max(0.0, np.mean(d**2) - np.mean(d) ** 2))),
        log10=float(np.mean(np.abs(np.log10(pred) - np.log10(gt)))),
        sq_err_rel=float(np.mean((diff / gt) ** 2)),
        mae=float(np.mean(np.abs(diff))),
        irmse=float(np.sqrt(np.mean(inverse**2))),
        imae=float(np.mean(np.abs(inverse))),
    )


@dataclass(frozen=True)
class Column:
    """One shown metric: its key (in tables and JSON), the :class:`DepthMetrics` field, the
    factor from the field's unit to the shown one, and the shown unit ("" for none)."""

    key: str
    field: str
    factor: float = 1.0
    unit: str = ""

    def __post_init__(self) -> None:
        if self.field not in ALL_FIELDS:
            raise ValueError(f"metric column {self.key}: expected a field of {ALL_FIELDS}, got {self.field!r}")

    def value(self, m: DepthMetrics) -> float:
        return getattr(m, self.field) * self.factor


@dataclass(frozen=True)
class MetricSet:
    """A named set of columns and whose it is."""

    name: str
    columns: tuple[Column, ...]
    whose: str

    def keys(self) -> tuple[str, ...]:
        return tuple(c.key for c in self.columns)

    def values(self, m: DepthMetrics) -> dict[str, float]:
        return {c.key: c.value(m) for c in self.columns}

    def line(self) -> str:
        units = ", ".join(f"{c.key} in {c.unit}" for c in self.columns if c.unit)
        return f"metrics: {self.name} ({self.whose})" + (f"; {units}" if units else "")

    def describe(self) -> dict:
        return {"name": self.name, "whose": self.whose, "units": {c.key: c.unit for c in self.columns}}


def _natural(*keys: str) -> tuple[Column, ...]:
    return tuple(Column(k, k, 1.0, "m" if k in ("sq_rel", "rmse") else "") for k in keys)


METRIC_SETS = {
    s.name: s
    for s in (
        MetricSet("paper", _natural(*METRIC_NAMES), "the SemiDepth paper's Table 1 (Eigen et al.'s seven)"),
        MetricSet(
            "field",
            _natural("silog", "abs_rel", "log10", "rmse", "sq_rel", "rmse_log", "a1", "a2", "a3"),
            "BTS, AdaBins, NeWCRFs, ZoeDepth, Metric3D, Depth Anything (their compute_errors)",
        ),
        MetricSet(
            "kitti_prediction",
            (
                Column("silog", "silog"),
                Column("sq_err_rel_pct", "sq_err_rel", 100.0, "%"),
                Column("abs_err_rel_pct", "abs_rel", 100.0, "%"),
                Column("irmse_per_km", "irmse", 1000.0, "1/km"),
            ),
            "the KITTI depth-prediction benchmark (ranked by SILog)",
        ),
        MetricSet(
            "kitti_completion",
            (
                Column("irmse_per_km", "irmse", 1000.0, "1/km"),
                Column("imae_per_km", "imae", 1000.0, "1/km"),
                Column("rmse_mm", "rmse", 1000.0, "mm"),
                Column("mae_mm", "mae", 1000.0, "mm"),
            ),
            "the KITTI depth-completion benchmark (ranked by RMSE)",
        ),
    )
}
DEFAULT_METRIC_SET = "paper"


def metric_set(name: str) -> MetricSet:
    """The set named ``name`` (ValueError listing the known ones)."""
    if name not in METRIC_SETS:
        raise ValueError(f"metric set: expected one of {tuple(METRIC_SETS)}, got {name!r}")
    return METRIC_SETS[name]
