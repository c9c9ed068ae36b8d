"""monodepth2's evaluation files: reading its truth safely, other methods' predictions, its scalings."""

import numpy as np
import pytest

from kitbase.errors import KittiFormatError
from semidepth.evaluation.field_files import Scaling, prediction_at, read_gt_depths, read_predictions, scale_pixels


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


def test_scalings():
    gt = np.array([2.0, 4.0, 6.0])
    pred = gt / 3.0
    scaled, ratio = scale_pixels(pred, gt, Scaling("median"))
    assert ratio == pytest.approx(3.0) and np.allclose(scaled, gt)
    scaled, ratio = scale_pixels(pred, gt, Scaling("fixed", 5.4))
    assert ratio == 5.4 and np.allclose(scaled, pred * 5.4)
    assert scale_pixels(pred, gt, Scaling())[1] == 1.0
    with pytest.raises(ValueError, match="applies to 'fixed' only"):
        Scaling("median", 5.4)
    with pytest.raises(ValueError, match="expected one of"):
        Scaling("mean")
