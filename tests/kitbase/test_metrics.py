"""The metrics of every set, computed by hand on two pixels; the sets' columns and units."""

from __future__ import annotations

import math

import numpy as np
import pytest

from kitbase.metrics import METRIC_SETS, DepthMetrics, depth_metrics, metric_set


def test_each_new_metric_by_hand():
    pred, gt = np.array([2.0, 10.0]), np.array([1.0, 20.0])
    m = depth_metrics(pred, gt)
    d = [math.log(2.0), math.log(0.5)]  # log(pred) - log(gt)
    assert m.silog == pytest.approx(100 * math.sqrt((d[0] ** 2 + d[1] ** 2) / 2 - ((d[0] + d[1]) / 2) ** 2))
    assert m.silog == pytest.approx(100 * math.log(2.0))  # d = +-log 2: mean 0, variance log(2)^2
    assert m.log10 == pytest.approx(math.log10(2.0))  # |log10 2| and |log10 0.5|
    assert m.sq_err_rel == pytest.approx(((1 / 1) ** 2 + (10 / 20) ** 2) / 2)  # 0.625: divided by gt^2
    assert m.sq_rel == pytest.approx((1 / 1 + 100 / 20) / 2)  # Eigen's: divided by gt
    assert m.mae == pytest.approx((1 + 10) / 2)
    inv = [1 / 2 - 1 / 1, 1 / 10 - 1 / 20]
    assert m.irmse == pytest.approx(math.sqrt((inv[0] ** 2 + inv[1] ** 2) / 2))
    assert m.imae == pytest.approx((abs(inv[0]) + abs(inv[1])) / 2)
    # A pure scale error: SILog is blind to it, the others are not.
    assert depth_metrics(np.array([2.0, 6.0]), np.array([1.0, 3.0])).silog == pytest.approx(0.0, abs=1e-6)


def test_sets_show_their_units():
    m = depth_metrics(np.array([2.0, 10.0]), np.array([1.0, 20.0]))
    kitti = metric_set("kitti_prediction").values(m)
    assert kitti == pytest.approx(
        {"silog": m.silog, "sq_err_rel_pct": 62.5, "abs_err_rel_pct": 75.0, "irmse_per_km": 1000 * m.irmse}
    )
    completion = metric_set("kitti_completion").values(m)
    assert completion["rmse_mm"] == pytest.approx(1000 * m.rmse) and completion["mae_mm"] == pytest.approx(5500.0)
    assert completion["imae_per_km"] == pytest.approx(1000 * m.imae)
    assert metric_set("paper").keys() == ("abs_rel", "sq_rel", "rmse", "rmse_log", "a1", "a2", "a3")
    assert metric_set("field").keys()[:3] == ("silog", "abs_rel", "log10")
    assert metric_set("kitti_prediction").describe()["units"]["irmse_per_km"] == "1/km"
    assert set(METRIC_SETS) == {"paper", "field", "kitti_prediction", "kitti_completion"}
    with pytest.raises(ValueError, match="metric set: expected one of"):
        metric_set("nyu")


def test_mean_over_images_and_records_keep_the_paper_set():
    a, b = depth_metrics(np.array([2.0]), np.array([1.0])), depth_metrics(np.array([1.0]), np.array([1.0]))
    mean = DepthMetrics.mean([a, b])
    assert mean.mae == pytest.approx(0.5) and mean.abs_rel == pytest.approx(0.5)
    assert list(a.as_dict()) == ["abs_rel", "sq_rel", "rmse", "rmse_log", "a1", "a2", "a3"]
    assert np.isnan(DepthMetrics.mean([]).silog)
