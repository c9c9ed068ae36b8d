"""monodepth2's evaluation files: reading its truth safely, other methods' predictions, its scalings."""

import numpy as np
import pytest

from kitbase.errors import KittiFormatError
from semidepth.evaluation.evaluate import EvalSettings, Scaling, evaluate_scaled
from semidepth.evaluation.field_files import prediction_at, read_gt_depths, read_predictions


def _maps(*shapes):
    out = np.empty(len(shapes), dtype=object)
    for i, s in enumerate(shapes):
        out[i] = np.full(s, float(i + 1), dtype=np.float32)
    return out


def test_gt_depths_of_two_sizes_in_file_order(tmp_path):
    path = tmp_path / "gt_depths.npz"
    np.savez_compressed(path, data=_maps((375, 1242), (370, 1226)))
    maps = read_gt_depths(path, expected=2)
    assert [m.shape for m in maps] == [(375, 1242), (370, 1226)]
    assert maps[0][0, 0] == 1.0 and maps[1][0, 0] == 2.0 and maps[0].dtype == np.float32


def test_gt_depths_as_one_numeric_array(tmp_path):
    path = tmp_path / "gt.npz"
    np.savez(path, data=np.stack([np.zeros((4, 6)), np.ones((4, 6))]))
    maps = read_gt_depths(path)
    assert len(maps) == 2 and maps[1].sum() == 24


class _Exploit:
    def __init__(self, target):
        self.target = target

    def __reduce__(self):
        import os
        return (os.system, (f"touch {self.target}",))


def test_gt_depths_runs_no_pickled_code(tmp_path):
    target = tmp_path / "ran"
    data = np.empty(1, dtype=object)
    data[0] = _Exploit(target)
    path = tmp_path / "evil.npz"
    np.savez(path, data=data)
    with pytest.raises(KittiFormatError, match="not a plain array of depth maps"):
        read_gt_depths(path)
    assert not target.exists()


def test_gt_depths_wrong_count_names_both_numbers(tmp_path):
    path = tmp_path / "gt.npz"
    np.savez_compressed(path, data=_maps((4, 6), (4, 6), (4, 6)))
    with pytest.raises(KittiFormatError, match=r"gt\.npz: holds 3 maps, the split file has 697 lines"):
        read_gt_depths(path, expected=697)
    np.savez(tmp_path / "other.npz", depth=np.zeros((1, 2, 2)))
    with pytest.raises(KittiFormatError, match="expected monodepth2's 'data' array, found \\['depth'\\]"):
        read_gt_depths(tmp_path / "other.npz")
    with pytest.raises(KittiFormatError, match="no such file"):
        read_gt_depths(tmp_path / "absent.npz")


def test_predictions_checked(tmp_path):
    good = tmp_path / "disps.npy"
    np.save(good, np.full((3, 1, 8, 16), 0.1, dtype=np.float32))
    assert read_predictions(good, expected=3).shape == (3, 8, 16)  # (N, 1, H, W) accepted
    with pytest.raises(KittiFormatError, match="holds 3 predictions, the split file has 652 lines"):
        read_predictions(good, expected=652)
    one = tmp_path / "one.npy"
    np.save(one, np.ones((1, 8, 16), dtype=np.float32))
    assert read_predictions(one, expected=652).shape == (1, 8, 16)  # one map for every line
    flat = tmp_path / "flat.npy"
    np.save(flat, np.zeros((3, 8)))
    with pytest.raises(KittiFormatError, match=r"expected an \(N, H, W\) numeric array, got float64 \(3, 8\)"):
        read_predictions(flat)
    bad = tmp_path / "nan.npy"
    np.save(bad, np.array([[[np.nan, 1.0]]]))
    with pytest.raises(KittiFormatError, match="1 values are not finite"):
        read_predictions(bad)


def test_prediction_at_resizes_the_inverse_depth():
    disp = np.full((4, 8), 0.25, dtype=np.float32)
    assert np.allclose(prediction_at(disp, "disparity", 10, 20), 4.0)
    # Two columns of depth 1 m and 4 m: the mid-point of the bilinear resize of 1/depth is 1/((1 + 0.25) / 2).
    depth = np.array([[1.0, 4.0]], dtype=np.float32)
    out = prediction_at(depth, "depth", 1, 4)
    assert out[0, 0] == pytest.approx(1.0) and out[0, 3] == pytest.approx(4.0)
    assert out[0, 1] == pytest.approx(1 / (0.75 * 1.0 + 0.25 * 0.25))
    with pytest.raises(ValueError, match="prediction kind"):
        prediction_at(disp, "inverse", 4, 8)


def test_scalings_before_the_clamp():
    settings = EvalSettings(crop="none", min_depth=1e-3, max_depth=80.0)
    gt = np.array([[2.0, 4.0, 6.0, 0.0]], dtype=np.float32)
    pred = np.array([[2.0, 4.0, 6.0, 500.0]], dtype=np.float32) / 3.0  # the last pixel has no truth
    m, ratio = evaluate_scaled(pred, gt, settings, Scaling("median"))
    assert ratio == pytest.approx(3.0) and m.abs_rel == pytest.approx(0.0, abs=1e-6) and m.a1 == 1.0
    m, ratio = evaluate_scaled(pred * 3 / 5.4, gt, settings, Scaling("fixed", 5.4))
    assert ratio == 5.4 and m.abs_rel == pytest.approx(0.0, abs=1e-6)
    # Scaled first, clamped after: 100 m predicted for 60 m of truth scores as 80 m.
    far = np.array([[60.0]], dtype=np.float32)
    m, _ = evaluate_scaled(np.array([[50.0]], dtype=np.float32), far, settings, Scaling("fixed", 2.0))
    assert m.abs_rel == pytest.approx(20 / 60)
    m, ratio = evaluate_scaled(pred, gt, settings, Scaling())
    assert ratio == 1.0 and m.abs_rel == pytest.approx(2 / 3)
    with pytest.raises(ValueError, match="applies to 'fixed' only"):
        Scaling("median", 5.4)
    with pytest.raises(ValueError, match="expected one of"):
        Scaling("mean")
