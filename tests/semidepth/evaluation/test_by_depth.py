"""error_by_depth: the per-depth-bin split of the dense Abs Rel, on hand values."""

import numpy as np
import pytest

from semidepth.evaluation.by_depth import error_by_depth


def test_bins_shares_contributions_and_ratios_by_hand():
    truth = np.array([4.0, 8.0, 8.0, 30.0])
    pred = np.array([5.0, 8.0, 4.0, 15.0])  # relative errors 0.25, 0, 0.5, 0.5
    rows = error_by_depth(pred, truth)
    assert [(r["lo"], r["hi"]) for r in rows] == [
        (0.0, 5.0),
        (5.0, 10.0),
        (20.0, 40.0),
    ]  # the empty 10-20 bin is left out
    assert [r["share"] for r in rows] == [0.25, 0.5, 0.25]
    assert [r["abs_rel"] for r in rows] == pytest.approx([0.25, 0.25, 0.5])
    assert [r["contrib"] for r in rows] == pytest.approx([0.0625, 0.125, 0.125])
    assert sum(r["contrib"] for r in rows) == pytest.approx(np.mean(np.abs(pred - truth) / truth))
    assert [r["median_ratio"] for r in rows] == pytest.approx([1.25, 0.75, 0.5])


def test_a_selection_keeps_fractions_of_all_pixels():
    truth = np.array([4.0, 8.0, 8.0, 30.0])
    pred = np.array([5.0, 8.0, 4.0, 15.0])
    select = np.array([False, True, False, True])
    rows = error_by_depth(pred, truth, select)
    assert [(r["lo"], r["share"], r["contrib"]) for r in rows] == [(5.0, 0.25, 0.0), (20.0, 0.25, 0.125)]
    inside, outside = error_by_depth(pred, truth, select), error_by_depth(pred, truth, ~select)
    assert sum(r["contrib"] for r in inside + outside) == pytest.approx(
        sum(r["contrib"] for r in error_by_depth(pred, truth))
    )


def test_bad_input_is_refused():
    with pytest.raises(ValueError, match="expected"):
        error_by_depth(np.ones(3), np.ones(4))
    with pytest.raises(ValueError, match="increasing"):
        error_by_depth(np.ones(3), np.ones(3), bins=(0.0, 10.0, 5.0))
    with pytest.raises(ValueError, match="> 0 m"):
        error_by_depth(np.ones(2), np.array([1.0, 0.0]))
