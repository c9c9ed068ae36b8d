"""Affine-inverse scaling (relative models): the fit by hand, the cap, and a relative prediction
scoring as the metric one it was made from."""

from __future__ import annotations

import numpy as np
import pytest

from semidepth.evaluation.protocol import EvalSettings, Scaling, fit_scaling, score


def test_affine_fit_by_hand_and_the_cap():
    gt = np.array([1.0, 2.0, 4.0])
    # Inverse depth x with 1/gt = 2 x - 0.5 exactly: x = (1/gt + 0.5) / 2.
    x = (1.0 / gt + 0.5) / 2.0
    fit = fit_scaling(1.0 / x, gt, Scaling("affine-inverse"), 80.0)
    assert (fit.scale, fit.shift, fit.nonpositive) == (pytest.approx(2.0), pytest.approx(-0.5), 0)
    np.testing.assert_allclose(fit.depth(1.0 / x, 80.0), gt, rtol=1e-12)
    # A pixel whose aligned inverse depth is not positive (2 * 0.1 - 0.5 < 0) takes the cap, 1 / 80 m: 80 m.
    assert fit.depth(np.array([10.0]), 80.0) == pytest.approx([80.0])


def test_relative_prediction_scores_as_the_metric_one():
    rng = np.random.default_rng(0)
    gt = np.where(rng.random((20, 30)) < 0.3, rng.uniform(3.0, 60.0, (20, 30)), 0.0).astype(np.float32)
    metric = (gt + rng.normal(0.0, 2.0, gt.shape)).clip(1.0, None).astype(np.float32)
    metric[gt == 0] = 7.0
    relative_inverse = 3.7 / metric + 0.02  # what a relative model gives: an affine map of inverse depth
    settings = EvalSettings(crop="none")
    m_metric, fit_metric = score(metric, gt, settings, Scaling("affine-inverse"))
    m_relative, fit_relative = score(
        (1.0 / relative_inverse).astype(np.float32), gt, settings, Scaling("affine-inverse")
    )
    for key, value in m_metric.as_dict(("abs_rel", "sq_rel", "rmse", "rmse_log", "a1", "silog")).items():
        assert getattr(m_relative, key) == pytest.approx(value, rel=1e-6, abs=1e-9)
    assert fit_relative.scale == pytest.approx(fit_metric.scale / 3.7, rel=1e-5)


def test_affine_fit_ignores_a_zero_or_infinite_depth():
    gt = np.array([1.0, 2.0, 4.0, 5.0, 8.0])
    x = (1.0 / gt + 0.5) / 2.0
    pred = 1.0 / x
    pred[3], pred[4] = 0.0, np.inf  # no inverse depth to fit: 1/0 and 1/inf
    fit = fit_scaling(pred, gt, Scaling("affine-inverse"), 80.0)
    assert (fit.scale, fit.shift) == (pytest.approx(2.0), pytest.approx(-0.5)) and not fit.degenerate


@pytest.mark.parametrize("case", ["constant", "one pixel", "one usable pixel"])
def test_an_image_no_affine_fit_can_scale_is_listed_not_scored(case):
    from semidepth.evaluation.frames import EvalItem
    from semidepth.evaluation.report import EvalReport
    from semidepth.evaluation.run import NO_SCALE_FITS, _score

    gt = np.zeros((10, 10), np.float32)
    pred = np.full((10, 10), 10.0)
    if case == "constant":
        gt[5, 2:8] = [3.0, 4.0, 5.0, 6.0, 7.0, 8.0]
    else:
        gt[5, 4] = 3.0
        if case == "one usable pixel":
            gt[5, 5], pred[5, 5] = 4.0, 0.0  # a depth of 0 in a depth file
    report, groups = EvalReport(EvalSettings(crop="none"), scaling=Scaling("affine-inverse")), {}
    _score(report, groups, EvalItem("d 0 l", None, None), pred, gt)
    assert report.per_image == [] and groups == {} and report.missing == {"d 0 l": NO_SCALE_FITS}
    m, fit = score(pred, gt, EvalSettings(crop="none"), Scaling("affine-inverse"))
    assert m is None and fit.degenerate
