"""monodepth2's evaluation files: reading its truth safely, other methods' predictions, its scalings."""

import json
from pathlib import Path

import numpy as np
import pytest

from kitbase.errors import KittiFormatError
from kittiprep.io.splits import read_split, split_line
from semidepth.evaluation.files import prediction_at, prediction_rows, read_gt_depths, read_predictions
from semidepth.evaluation.protocol import EvalSettings, Scaling, score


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
    m, fit = score(pred, gt, settings, Scaling("median"))
    assert fit.scale == pytest.approx(3.0) and m.abs_rel == pytest.approx(0.0, abs=1e-6) and m.a1 == 1.0
    m, fit = score(pred * 3 / 5.4, gt, settings, Scaling("fixed", 5.4))
    assert fit.scale == 5.4 and m.abs_rel == pytest.approx(0.0, abs=1e-6)
    # Scaled first, clamped after: 100 m predicted for 60 m of truth scores as 80 m.
    far = np.array([[60.0]], dtype=np.float32)
    m, _ = score(np.array([[50.0]], dtype=np.float32), far, settings, Scaling("fixed", 2.0))
    assert m.abs_rel == pytest.approx(20 / 60)
    m, fit = score(pred, gt, settings, Scaling())
    assert fit.scale == 1.0 and m.abs_rel == pytest.approx(2 / 3)
    with pytest.raises(ValueError, match="applies to 'fixed' only"):
        Scaling("median", 5.4)
    with pytest.raises(ValueError, match="expected one of"):
        Scaling("mean")


SPLITS = Path(__file__).resolve().parents[3].parent / "shared" / "splits"
A, B = "2011_09_26/2011_09_26_drive_0001_sync", "2011_09_28/2011_09_28_drive_0002_sync"


def _split_file(path: Path, lines: list[str]) -> Path:
    path.write_text("".join(line + "\n" for line in lines))
    return path


def test_prediction_rows_match_images_not_line_numbers(tmp_path):
    predicted = read_split(
        _split_file(tmp_path / "made.txt", [f"{A} 0000000005 l", f"{A} 0000000005 r", f"{B} 0000000012 l"])
    )
    assert prediction_rows(predicted, [f"{B} 12 l", f"{A} 5 l"]) == [2, 0]  # zero padding aside
    assert prediction_rows(predicted, [f"{A} 5 r"]) == [1]  # the side is part of the image
    with pytest.raises(
        KittiFormatError, match=rf"made\.txt: names 1 of the 2 images scored on none of its 3 lines, the first {A} 6 l"
    ):
        prediction_rows(predicted, [f"{A} 5 l", f"{A} 6 l"])
    twice = read_split(_split_file(tmp_path / "twice.txt", [f"{A} 5 l", f"{B} 12 l", f"{A} 0000000005 l"]))
    with pytest.raises(KittiFormatError, match=rf"twice\.txt: lines 1 and 3 both name {A} 5 l"):
        prediction_rows(twice, [f"{B} 12 l"])


def test_eigen_rows_of_the_benchmark_lines_are_the_authors_index():
    """The rows of monodepth2's 697 eigen lines that hold the 652 eigen_benchmark images are the
    index the SemiDepth authors published for the same purpose (eigen692_652_shared_index.txt)."""
    files = [
        SPLITS / "eigen/test_files.txt",
        SPLITS / "eigen_benchmark/test_files.txt",
        SPLITS / "semidepth/eigen692_652_shared_index.txt",
    ]
    if not all(f.is_file() for f in files):
        pytest.skip(f"split files not found under {SPLITS} (they live outside the repository, in ../shared/splits)")
    eigen, benchmark = read_split(files[0]), read_split(files[1])
    rows = prediction_rows(eigen, [split_line(ref, ref.cams[0]) for ref in benchmark.line_refs])
    authors = [int(v) for v in files[2].read_text().split()]
    assert (eigen.lines, benchmark.lines, len(rows)) == (697, 652, 652)
    assert rows == authors


def test_predictions_made_for_another_split_score_as_if_made_for_this_one(tmp_path, capsys):
    """697-style predictions scored on 652-style lines: each image takes its own row, the same
    numbers as a file made for the lines scored; the JSON names the split the rows follow."""
    from semidepth.cli import main

    made = _split_file(tmp_path / "made.txt", [f"{A} 0000000005 l", f"{B} 0000000012 l", f"{A} 0000000007 l"])
    scored = _split_file(tmp_path / "scored.txt", [f"{A} 7 l", f"{A} 5 l"])
    truth = np.empty(2, dtype=object)
    truth[0], truth[1] = np.full((6, 10), 10.0, dtype=np.float32), np.full((5, 8), 20.0, dtype=np.float32)
    np.savez(tmp_path / "gt.npz", data=truth)
    depth = np.stack([np.full((4, 8), d, dtype=np.float32) for d in (25.0, 3.0, 12.0)])  # rows of made.txt: A5, B12, A7
    np.save(tmp_path / "made.npy", depth)
    np.save(tmp_path / "direct.npy", depth[[2, 0]])

    def score(*args):
        out = tmp_path / "m.json"
        assert (
            main(
                [
                    "evaluate",
                    "--quiet",
                    "--split",
                    str(scored),
                    "--gt-depths",
                    str(tmp_path / "gt.npz"),
                    "--prediction-kind",
                    "depth",
                    "--scaling",
                    "none",
                    "--protocol",
                    "eigen_benchmark",
                    "--out",
                    str(out),
                    *args,
                ]
            )
            == 0
        )
        return json.loads(out.read_text())

    via = score("--predictions", str(tmp_path / "made.npy"), "--predictions-split", str(made))
    direct = score("--predictions", str(tmp_path / "direct.npy"))
    assert [r["sparse"]["abs_rel"] for r in via["per_image"]] == pytest.approx([0.2, 0.25])  # 12 m for 10, 25 m for 20
    assert via["mean"] == direct["mean"] and via["inference"]["predictions_split"] == str(made)
    capsys.readouterr()
    # Read as made for the lines scored, the file is refused: it holds three rows for two lines.
    assert (
        main(
            [
                "evaluate",
                "--quiet",
                "--split",
                str(scored),
                "--gt-depths",
                str(tmp_path / "gt.npz"),
                "--scaling",
                "none",
                "--predictions",
                str(tmp_path / "made.npy"),
                "--protocol",
                "eigen_benchmark",
            ]
        )
        == 2
    )
    assert "holds 3 predictions, the split file has 2 lines" in capsys.readouterr().err
    assert (
        main(
            [
                "evaluate",
                "--quiet",
                "--split",
                str(scored),
                "--gt-depths",
                str(tmp_path / "gt.npz"),
                "--scaling",
                "none",
                "--predictions",
                str(tmp_path / "direct.npy"),
                "--predictions-split",
                str(made),
                "--protocol",
                "eigen_benchmark",
            ]
        )
        == 2
    )
    assert f"holds 2 predictions, --predictions-split {made} has 3 lines" in capsys.readouterr().err
    # One map for every line: no row to find, whatever the predictions' split names.
    np.save(tmp_path / "one.npy", depth[:1])
    one = score(
        "--predictions",
        str(tmp_path / "one.npy"),
        "--predictions-split",
        str(_split_file(tmp_path / "few.txt", [f"{B} 1 l"])),
    )
    assert [r["sparse"]["abs_rel"] for r in one["per_image"]] == pytest.approx([1.5, 0.25])  # 25 m for 10 and for 20
    assert (
        main(
            [
                "evaluate",
                "--quiet",
                "--split",
                str(scored),
                "--gt-depths",
                str(tmp_path / "gt.npz"),
                "--checkpoint",
                "x.pt",
                "--predictions-split",
                str(made),
                "--protocol",
                "eigen_benchmark",
            ]
        )
        == 2
    )
    assert "give it with --predictions and --split" in capsys.readouterr().err


def test_exported_file_records_what_it_holds_and_monodepth2s_does_not(tmp_path):
    from semidepth.evaluation.files import GtRecord, check_gt_lines, file_protocol, read_gt_record, write_gt_depths
    from semidepth.evaluation.protocol import PROTOCOLS

    eigen = PROTOCOLS["eigen"].truth.record()
    record = GtRecord("eigen", eigen, (f"{A} 5 l", f"{B} 12 r"))
    path = tmp_path / "gt.npz"
    write_gt_depths(path, [np.full((3, 4), 7.0), np.zeros((2, 5))], record)
    assert read_gt_record(path) == record
    assert [m.shape for m in read_gt_depths(path, expected=2)] == [(3, 4), (2, 5)]
    check_gt_lines(record, path, read_split(_split_file(tmp_path / "s.txt", [f"{A} 0000000005 l", f"{B} 12 r"])))
    with pytest.raises(KittiFormatError, match=r"holds the maps of 2 split lines, .*one\.txt has 1"):
        check_gt_lines(record, path, read_split(_split_file(tmp_path / "one.txt", [f"{A} 5 l"])))
    with pytest.raises(ValueError, match="expected one map per line, got 1 maps for 2 lines"):
        write_gt_depths(tmp_path / "never.npz", [np.zeros((2, 2))], record)
    # monodepth2's environments run numpy 1, which has no numpy._core: the pickle names numpy.core.
    import io
    import pickletools
    import zipfile

    member = io.BytesIO(zipfile.ZipFile(path).read("data.npy"))
    np.lib.format.read_magic(member)
    np.lib.format.read_array_header_1_0(member)
    names = {arg for op, arg, _ in pickletools.genops(member) if op.name in ("GLOBAL", "STACK_GLOBAL")}
    assert names == {"numpy.core.multiarray _reconstruct", "numpy ndarray", "numpy dtype"}
    assert (
        np.load(path, fix_imports=True, encoding="latin1", allow_pickle=True)["data"][0][2, 3] == 7.0
    )  # as monodepth2 loads it
    # monodepth2's own file: no record, and no protocol it could be checked against.
    np.savez_compressed(tmp_path / "m2.npz", data=_maps((4, 6), (4, 6)))
    assert read_gt_record(tmp_path / "m2.npz") is None and file_protocol(None, "eigen", tmp_path / "m2.npz") is None
    # A record in part, of another type, or of a protocol not known, is refused naming the file.
    np.save(tmp_path / "plain.npy", np.zeros((1, 2, 2)))
    with pytest.raises(KittiFormatError, match=r"plain\.npy: not an \.npz file"):
        read_gt_record(tmp_path / "plain.npy")
    np.savez(tmp_path / "part.npz", data=np.zeros((1, 2, 2)), protocol=np.array("eigen"))
    with pytest.raises(
        KittiFormatError, match=r"part\.npz: records \['protocol'\] of \['protocol', 'truth', 'lines'\]"
    ):
        read_gt_record(tmp_path / "part.npz")
    np.savez(
        tmp_path / "nums.npz",
        data=np.zeros((1, 2, 2)),
        protocol=np.array(3),
        truth=np.array("x"),
        lines=np.array(["a"]),
    )
    with pytest.raises(KittiFormatError, match="must be strings"):
        read_gt_record(tmp_path / "nums.npz")
    with pytest.raises(KittiFormatError, match="was exported for protocol 'kitti15'"):
        file_protocol(GtRecord("kitti15", eigen, ()), None, path)
    with pytest.raises(KittiFormatError, match="was exported for protocol 'semidepth' with truth"):
        file_protocol(GtRecord("semidepth", eigen, ()), None, path)  # a truth that is not its protocol's
    assert file_protocol(record, None, path) == "eigen" and file_protocol(record, "eigen", path) == "eigen"
    with pytest.raises(ValueError, match="--protocol eigen_benchmark scores annotated maps"):
        file_protocol(record, "eigen_benchmark", path)


def test_a_gt_depths_file_cut_short_while_written_is_not_left(tmp_path, monkeypatch):
    from semidepth.evaluation import files as field_files

    record = field_files.GtRecord("eigen", "{}", ("a", "b"))
    path = tmp_path / "gt.npz"
    real = np.lib.format.write_array

    def fail_on_lines(fh, array, **kw):
        if array.ndim == 1:  # the record's lines, written after the maps
            raise OSError(28, "No space left on device")
        return real(fh, array, **kw)

    monkeypatch.setattr(np.lib.format, "write_array", fail_on_lines)
    with pytest.raises(OSError, match="No space left"):
        field_files.write_gt_depths(path, [np.ones((3, 4)), np.ones((3, 4))], record)
    assert list(tmp_path.iterdir()) == []


def test_an_exported_file_names_every_protocol_of_its_truth():
    from semidepth.evaluation.protocol import choose, protocol_name

    gt = Path("gt.npz")
    truth, settings = choose(None, gt_file=gt, exported_for="semidepth", crop="none", truth_range="positive")
    assert truth.exported_for == "semidepth" and protocol_name(truth, settings) == "eigen_benchmark"
    truth, settings = choose("semidepth", gt_file=gt, exported_for="eigen_benchmark")
    assert truth.exported_for == "eigen_benchmark" and protocol_name(truth, settings) == "semidepth"
    truth, settings = choose(None, gt_file=gt, exported_for="eigen", crop="none")
    assert protocol_name(truth, settings) == "custom"  # eigen's truth, eigen_benchmark's crop: no protocol's
    truth, settings = choose(None, gt_file=gt)  # monodepth2's own file, protocol not said
    assert truth.exported_for is None and protocol_name(truth, settings) == "custom"


def test_median_scaling_reports_monodepth2s_scaling_ratios(tmp_path, capsys):
    from semidepth.cli import main

    split = _split_file(tmp_path / "s.txt", [f"{A} 5 l", f"{A} 7 l"])
    truth = np.empty(2, dtype=object)
    truth[0], truth[1] = np.full((6, 10), 10.0, dtype=np.float32), np.full((5, 8), 20.0, dtype=np.float32)
    np.savez(tmp_path / "gt.npz", data=truth)
    np.save(
        tmp_path / "p.npy", np.stack([np.full((4, 8), 5.0, np.float32), np.full((4, 8), 5.0, np.float32)])
    )  # off by 2 and by 4
    out = tmp_path / "m.json"
    assert (
        main(
            [
                "evaluate",
                "--quiet",
                "--split",
                str(split),
                "--gt-depths",
                str(tmp_path / "gt.npz"),
                "--predictions",
                str(tmp_path / "p.npy"),
                "--prediction-kind",
                "depth",
                "--scaling",
                "median",
                "--protocol",
                "eigen_benchmark",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    assert "scaling ratios (2 images): median 3.000, std / median 0.333" in capsys.readouterr().out
    ratios = json.loads(out.read_text())["scale_ratios"]
    assert ratios["median"] == pytest.approx(3.0) and ratios["std_over_median"] == pytest.approx(1 / 3)
    assert (
        main(
            [
                "evaluate",
                "--quiet",
                "--split",
                str(split),
                "--gt-depths",
                str(tmp_path / "gt.npz"),
                "--predictions",
                str(tmp_path / "p.npy"),
                "--prediction-kind",
                "depth",
                "--scaling",
                "none",
                "--protocol",
                "eigen_benchmark",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    assert "scaling ratios" not in capsys.readouterr().out and json.loads(out.read_text())["scale_ratios"] is None


def test_kb_crop_cuts_a_full_frame_map_keeps_the_window_and_refuses_other_shapes():
    from kitbase.protocol import KB_HEIGHT, KB_WIDTH, kb_window
    from semidepth.evaluation.run import _prediction_map

    shape = (375, 1242)
    top, left = kb_window(*shape)
    full = np.tile(np.arange(1, shape[1] + 1, dtype=np.float32), (shape[0], 1))  # depth = column + 1
    out = _prediction_map(full, "depth", shape, True, "p.npy")
    np.testing.assert_allclose(out[top:, left : left + KB_WIDTH], full[top:, left : left + KB_WIDTH], rtol=1e-6)
    assert np.isinf(out[:top]).all() and np.isinf(out[:, :left]).all()
    window = np.full((KB_HEIGHT // 2, KB_WIDTH // 2), 7.0, np.float32)  # the window at half size
    np.testing.assert_allclose(
        _prediction_map(window, "depth", shape, True, "p.npy")[top:, left : left + KB_WIDTH], 7.0
    )
    with pytest.raises(KittiFormatError, match=r"p\.npy: .*\(375, 1242\).*got \(192, 640\)"):
        _prediction_map(np.ones((192, 640), np.float32), "depth", shape, True, "p.npy")


def test_selection_rows_follow_every_groundtruth_file_frames_without_an_image_counted(tmp_path):
    from kittiprep.io.selection import GROUNDTRUTH_DEPTH, IMAGE, val_name
    from semidepth.evaluation.frames import items_from_selection

    drive = "2011_09_26_drive_0002_sync"
    for folder in (IMAGE, GROUNDTRUTH_DEPTH):
        (tmp_path / folder).mkdir()
    for frame in (5, 6, 7):
        (tmp_path / GROUNDTRUTH_DEPTH / val_name(drive, GROUNDTRUTH_DEPTH, frame, 2)).touch()
        if frame != 5:  # the first frame has no image
            (tmp_path / IMAGE / val_name(drive, IMAGE, frame, 2)).touch()
    items, missing = items_from_selection(tmp_path)
    assert [(item.name, item.index) for item in items] == [
        ("2011_09_26/2011_09_26_drive_0002_sync 6 l", 1),
        ("2011_09_26/2011_09_26_drive_0002_sync 7 l", 2),
    ]
    assert list(missing) == [val_name(drive, GROUNDTRUTH_DEPTH, 5, 2)]
