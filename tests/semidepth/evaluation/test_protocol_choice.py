"""The named protocols and the choices one by one: which truth and which pixels, and refusals."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from semidepth.evaluation.protocol import (
    CUSTOM,
    FROM_FILE,
    PROTOCOLS,
    EvalSettings,
    Scaling,
    TruthSpec,
    choose,
    evaluate_image,
    protocol_name,
    score,
    scored_mask,
)


def test_named_protocols_fix_truth_and_pixels():
    assert (
        choose(None)
        == (TruthSpec("annotated"), EvalSettings())
        == (PROTOCOLS["semidepth"].truth, PROTOCOLS["semidepth"].settings)
    )
    truth, settings = choose("eigen_benchmark")
    assert truth == TruthSpec("annotated") and (settings.crop, settings.truth_range) == ("none", "positive")
    assert (settings.min_depth, settings.max_depth) == (1e-3, 80.0)  # the prediction's clamp stays
    truth, settings = choose("eigen")
    assert (truth.kind, truth.lidar_depth, truth.lidar_pixels) == ("lidar", "velodyne_x", "monodepth2")
    assert (settings.crop, settings.truth_range) == ("garg", "depth_range")
    assert protocol_name(*choose("eigen")) == "eigen" and protocol_name(*choose(None)) == "semidepth"
    # The choices one by one: the LiDAR truth at pixel centres, or another crop, is no named protocol.
    assert protocol_name(*choose(None, kind="lidar")) == CUSTOM
    assert protocol_name(*choose(None, crop="eigen")) == CUSTOM
    # Choices that agree with the protocol named are allowed; a monodepth2 file is named by its pixels.
    assert choose("eigen", crop="garg", max_depth=80.0) == choose("eigen")
    truth, settings = choose("eigen_benchmark", gt_file=Path("gt.npz"))
    assert truth == TruthSpec(FROM_FILE, file=Path("gt.npz"), exported_for="eigen_benchmark")
    assert protocol_name(truth, settings) == "eigen_benchmark"
    # semidepth and eigen score the same pixels: a file is named by the protocol it was exported for, or none.
    assert protocol_name(*choose("eigen", gt_file=Path("gt.npz"))) == "eigen"
    assert protocol_name(*choose("semidepth", gt_file=Path("gt.npz"))) == "semidepth"
    assert protocol_name(*choose(None, gt_file=Path("gt.npz"))) == CUSTOM


@pytest.mark.parametrize(
    "protocol, given, message",
    [
        (
            "eigen_benchmark",
            {"crop": "garg"},
            "--protocol eigen_benchmark (monodepth2's eigen_benchmark) scores with --crop none; --crop garg",
        ),
        (
            "eigen",
            {"kind": "annotated"},
            "scores with --ground-truth lidar; --ground-truth annotated is another protocol",
        ),
        ("semidepth", {"max_depth": 50.0}, "scores with --max-depth 80; --max-depth 50.0 is another protocol"),
        ("eigen", {"lidar_pixels": "centres"}, "scores with --lidar-pixels monodepth2"),
        (None, {"lidar_depth": "camera_z"}, "--lidar-depth go with --ground-truth lidar"),
        (
            "monodepth",
            {},
            "protocol: expected one of ('semidepth', 'eigen_benchmark', 'eigen', 'garg_kb', 'garg_kb_window', 'kitti_benchmark'), got 'monodepth'",
        ),
        (
            "semidepth",
            {"kb_crop": True},
            "--protocol semidepth (the SemiDepth paper's Table 1 (Monodepth's --garg_crop on the annotated maps)) scores without --kb-crop",
        ),
    ],
)
def test_contradictions_are_refused(protocol, given, message):
    with pytest.raises(ValueError, match=None) as err:
        choose(protocol, **given)
    assert message in str(err.value)


def test_a_file_stands_for_the_truth():
    with pytest.raises(ValueError, match="--gt-depths is the ground truth; leave out --ground-truth"):
        choose(None, gt_file=Path("gt.npz"), kind="lidar")
    with pytest.raises(ValueError, match="leave out --lidar-pixels"):
        choose("eigen", gt_file=Path("gt.npz"), lidar_pixels="monodepth2")


def test_positive_truth_range_scores_truth_past_the_cap_and_outside_no_crop():
    gt = np.zeros((10, 10), np.float32)
    gt[0, 0], gt[9, 9], gt[5, 5] = 85.0, 10.0, 0.0005  # far, outside the Garg crop's rows, below 1 mm
    pred = np.full((10, 10), 100.0, np.float32)
    benchmark = EvalSettings(crop="none", truth_range="positive")
    assert scored_mask(gt, benchmark).sum() == 3 and scored_mask(gt, EvalSettings(crop="none")).sum() == 1
    # 100 m clamped to 80: |80 - 85| / 85, |80 - 10| / 10, |80 - 0.0005| / 0.0005, averaged.
    want = np.mean([5 / 85, 70 / 10, (80 - 0.0005) / 0.0005])
    assert evaluate_image(pred, gt, benchmark).abs_rel == pytest.approx(want, rel=1e-5)
    # Median scaling over the same pixels, then the clamp.
    m, fit = score(pred, gt, benchmark, Scaling("median"))
    assert fit.scale == pytest.approx(10.0 / 100.0) and m.abs_rel == pytest.approx(
        np.mean([75 / 85, 0.0, (10 - 0.0005) / 0.0005]), rel=1e-5
    )
    with pytest.raises(ValueError, match="truth range: expected one of"):
        EvalSettings(truth_range="any")


def test_an_image_without_truth_among_the_pixels_is_listed_not_scored(tmp_path):
    from kittiprep.io.images import write_depth_png
    from semidepth.evaluation.frames import EvalItem
    from semidepth.evaluation.report import EvalReport
    from semidepth.evaluation.run import NO_SCORED_PIXEL, _score

    dense = np.full((10, 10), 20.0, np.float32)
    write_depth_png(tmp_path / "dense.png", dense)
    sparse = np.zeros((10, 10), np.float32)
    sparse[9, 5] = 20.0  # below the Garg crop's last row (9 of 10 rows: rows 4-8)
    report, groups = EvalReport(EvalSettings(), scaling=Scaling("median")), {}
    item = EvalItem("d 0 l", None, None, dense=tmp_path / "dense.png")
    _score(report, groups, item, np.full((10, 10), 10.0), sparse)  # no median to scale the dense truth's pixels by
    assert report.per_image == [] and groups == {} and report.missing == {"d 0 l": NO_SCORED_PIXEL}
    # Unscaled, the same image still has its dense truth scored, and no sparse row.
    unscaled, by_kind = EvalReport(EvalSettings()), {}
    _score(unscaled, by_kind, item, np.full((10, 10), 10.0), sparse)
    assert unscaled.missing == {} and set(unscaled.per_image[0]) == {
        "name",
        "cam",
        "size",
        "pixels",
        "dense",
        "beyond_lidar",
    }
    assert unscaled.per_image[0]["dense"]["abs_rel"] == pytest.approx(0.5) and unscaled.count("sparse") == 0
    _score(unscaled, by_kind, EvalItem("d 2 l", None, None), np.full((10, 10), 10.0), sparse)  # no dense truth either
    assert unscaled.missing == {"d 2 l": NO_SCORED_PIXEL}
    sparse[6, 5] = 20.0
    _score(report, groups, EvalItem("d 1 l", None, None, dense=tmp_path / "dense.png"), np.full((10, 10), 10.0), sparse)
    assert [r["name"] for r in report.per_image] == ["d 1 l"] and report.count("sparse") == 1
    assert report.per_image[0]["scale"] == pytest.approx(2.0) and report.per_image[0]["dense"][
        "abs_rel"
    ] == pytest.approx(0.0, abs=1e-3)


def test_the_paper_row_stands_beside_the_eigen_split_less_its_lines_without_an_annotated_map():
    from kitbase.metrics import depth_metrics, metric_set
    from kittiprep.io.frame_selection import ANNOTATED_MISSING, SCAN_MISSING
    from semidepth.evaluation.report import EvalReport
    from semidepth.evaluation.run import NO_SCORED_PIXEL

    m = depth_metrics(np.array([10.0, 20.0]), np.array([10.0, 21.0]))

    def report(missing: dict[str, str], scored: int = 652, **kw) -> EvalReport:
        r = EvalReport(
            EvalSettings(),
            per_image=[{"name": f"d {i} l", "sparse": {}} for i in range(scored)],
            missing=missing,
            means={"sparse": m},
            **kw,
        )
        return r

    without_maps = {
        f"d {1000 + i} l": ANNOTATED_MISSING for i in range(45)
    }  # splits/eigen: 697 lines, 45 without a map
    assert report(without_maps).paper_comparable() and "paper (Table 1, semi)" in report(without_maps).table()
    assert report({}).paper_comparable()
    assert not report({**without_maps, "d 2000 l": SCAN_MISSING}).paper_comparable()
    assert not report({**without_maps, "d 2000 l": NO_SCORED_PIXEL}).paper_comparable()
    assert not report(without_maps, scored=651).paper_comparable()
    assert not report(without_maps, scaling=Scaling("median")).paper_comparable()
    field = report(without_maps, metrics=metric_set("field"))
    assert not field.paper_comparable() and "paper (Table 1" not in field.table()


@pytest.mark.parametrize(
    "given, name, max_depth",
    [
        ({}, "kitti_benchmark", 80.0),
        ({"kb_crop": True}, "kitti_benchmark", 80.0),
        ({"max_depth": 50.0}, "custom", 50.0),
    ],
)
def test_selection_choices_start_from_the_selection_protocol(given, name, max_depth):
    import argparse

    from semidepth.commands.evaluate import Given, _protocol
    from semidepth.evaluation.protocol import protocol_name

    args = argparse.Namespace(checkpoint=Path("m.pt"), selection=Path("val_selection_cropped"), **given)
    truth, settings = _protocol(Given.read(args))
    assert protocol_name(truth, settings) == name and settings.crop == "none" and settings.kb_crop
    assert settings.max_depth == max_depth and settings.truth_range == "positive"


def test_garg_kb_window_takes_the_garg_fractions_of_the_window():
    from kitbase.protocol import crop_mask
    from semidepth.evaluation.protocol import PROTOCOLS, TruthSpec, protocol_name

    def span(mask):
        rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
        return (rows[0], rows[-1], cols[0], cols[-1]), int(mask.sum())

    assert span(crop_mask(375, 1242, "garg_window")) == ((166, 371, 56, 1184), (372 - 166) * (1185 - 56))
    assert span(crop_mask(375, 1242, "garg"))[0] == (153, 370, 44, 1196)  # garg_kb's: the full frame's
    assert span(crop_mask(352, 1216, "garg_window")) == span(crop_mask(352, 1216, "garg"))  # a cut frame: the same
    settings = PROTOCOLS["garg_kb_window"].settings
    assert protocol_name(TruthSpec("annotated"), settings) == "garg_kb_window" and settings.kb_crop
    with pytest.raises(ValueError, match="goes with the KB crop"):
        EvalSettings(crop="garg_window")
