"""kittiprep cache: values of every dataset against their inputs, sources, splits, determinism."""

from __future__ import annotations

import json

import h5py
import numpy as np
import pytest

from kitbase.resize import resize_image, resize_sparse, resize_sparse_nearest, scale_intrinsics
from kittiprep.cache.build import build_cache
from kittiprep.cache.config import CacheConfig
from kittiprep.cache.file import open_cache
from kittiprep.cache.schema import SCHEMA_VERSION
from kittiprep.calibration import load_calibration
from kittiprep.cli import main
from kittiprep.geometry.occlusion import filter_occluded, filter_occluded_scan_maps
from kittiprep.io.images import read_depth_png, read_rgb
from kittiprep.io.layout import DrivePaths, depth_map_path
from kittiprep.lidar_maps import ProjectionSpec, project_frame
from kittiprep.raw_drive import open_drive


def sample_targets(d: dict, view: str, i: int, height: int, width: int) -> np.ndarray:
    """Dense rho of sample i's view from the datasets of :func:`datasets`."""
    off = d[f"targets/{view}/offsets"]
    rho = np.zeros(height * width, np.float32)
    rho[d[f"targets/{view}/index"][off[i] : off[i + 1]]] = d[f"targets/{view}/rho"][off[i] : off[i + 1]]
    return rho.reshape(height, width)


def test_annotated_cache_holds_exactly_the_resized_inputs(synth_drive, tmp_path, cache_io):
    datasets, _ = cache_io
    cfg, _ = synth_drive
    out = tmp_path / "data.h5"
    annotated = cfg.out / "data_depth_annotated"
    summary = build_cache(CacheConfig(raw=cfg.out / "raw", out=out, annotated=annotated, jobs=1), progress=False)
    assert summary.samples == 2 and summary.resumed_from == 0
    assert summary.missing == {
        f"2011_09_26/{cfg.drive_name} {k}": "no annotated map" for k in (0, 1, 2, 3, 4, 7, 8, 9, 10, 11)
    }
    assert "frames without targets: 10" in summary.render()
    d = datasets(out)
    calib = load_calibration(cfg.out / "raw" / cfg.date)
    drive = DrivePaths(cfg.out / "raw" / cfg.date / cfg.drive_name)
    assert d["left"].shape == (2, 3, 256, 512) and d["left"].dtype == np.uint8
    assert d["frame_id/frame"].tolist() == [5, 6] and d["frame_id/drive"].tolist() == [cfg.drive_name.encode()] * 2
    assert d["original_size"].tolist() == [[375, 1242]] * 2
    for i, frame in enumerate((5, 6)):
        for view, cam in (("left", 2), ("right", 3)):
            np.testing.assert_array_equal(d[view][i], resize_image(read_rgb(drive.image(cam, frame)), 256, 512))
            depth = read_depth_png(depth_map_path(annotated, cfg.drive_name, "groundtruth", cam, frame, "train"))
            small = resize_sparse_nearest(depth, 256, 512)
            rho = sample_targets(d, view, i, 256, 512)
            np.testing.assert_array_equal(rho > 0, small > 0)
            np.testing.assert_array_equal(rho[small > 0], np.float32(1) / small[small > 0])
            np.testing.assert_allclose(d[f"K_{view}"][i], scale_intrinsics(calib.K(cam), (1242, 375), (512, 256)))
            assert 0.3 < np.mean(rho > 0) < 0.6  # the synthetic annotated maps at 256 x 512
        provenance = json.loads(d["provenance"][i])
        assert provenance["source"] == "annotated"
        assert provenance["targets"][0] == f"train/{cfg.drive_name}/proj_depth/groundtruth/image_02/{frame:010d}.png"
        assert provenance["images"][1] == f"2011_09_26/{cfg.drive_name}/image_03/data/{frame:010d}.png"
    # bf = baseline * fx at 512 columns; disparity = bf * rho.
    assert d["bf"] == pytest.approx([0.5327 * 721.5377 * 512 / 1242] * 2, rel=2e-3)
    assert d["bf"][0] == pytest.approx(calib.baseline * calib.focal_length * 512 / 1242)
    with open_cache(out) as f:
        a = f.attrs.values
        assert a["schema_version"] == SCHEMA_VERSION and a["package_version"] == "0.1.0" and a["source"] == "annotated"
        assert (a["height"], a["width"], a["n_samples"], a["n_missing"]) == (256, 512, 2, 10)
        config = json.loads(a["config"])
        assert (
            config["annotated"] == str(annotated.resolve())
            and config["source"] == "annotated"
            and config["height"] == 256
        )
        assert len(json.loads(a["missing"])) == 10 and "nearest" in a["resize_rule"] and a["complete"]


def test_raw_and_filtered_sources(synth_drive, tmp_path, cache_io):
    datasets, _ = cache_io
    cfg, _ = synth_drive
    outs = {name: tmp_path / f"{name}.h5" for name in ("raw", "scan", "window")}
    base = dict(raw=cfg.out / "raw", height=128, width=256, jobs=2)
    assert build_cache(CacheConfig(out=outs["raw"], source="raw", **base), progress=False).samples == 12
    assert build_cache(CacheConfig(out=outs["scan"], source="filtered", **base), progress=False).samples == 12
    window = CacheConfig(
        out=outs["window"], source="filtered", projection=ProjectionSpec(occlusion_method="window"), **base
    )
    assert build_cache(window, progress=False).samples == 12
    d = {name: datasets(out) for name, out in outs.items()}
    raw = d["raw"]
    inputs, deskew = open_drive(cfg.out / "raw" / cfg.date / cfg.drive_name, (2, 3), None)
    assert deskew
    frame = 7
    scan, motion = inputs.scan(frame), inputs.motion(frame, "forward")
    maps = project_frame(scan, inputs.calib, (2, 3), motion)
    expected = {
        "scan": filter_occluded_scan_maps(scan, inputs.calib, (2, 3), motion),
        "window": {cam: filter_occluded(depth) for cam, depth in maps.items()},
    }
    for view, cam in (("left", 2), ("right", 3)):
        small = resize_sparse_nearest(maps[cam], 128, 256)
        rho = sample_targets(raw, view, frame, 128, 256)
        np.testing.assert_array_equal(rho[small > 0], np.float32(1) / small[small > 0])
        assert np.array_equal(rho > 0, small > 0)
        for method, filtered_maps in expected.items():
            small_f = resize_sparse_nearest(filtered_maps[cam], 128, 256)
            rho_f = sample_targets(d[method], view, frame, 128, 256)
            np.testing.assert_array_equal(rho_f[small_f > 0], np.float32(1) / small_f[small_f > 0])
            # Filtering only removes points: fewer valid pixels, never a nearer one.
            assert np.all(rho[rho_f > 0] >= rho_f[rho_f > 0]) and (rho_f > 0).sum() < (rho > 0).sum()
    for method in ("scan", "window"):
        filtered = d[method]
        assert np.array_equal(raw["left"], filtered["left"])
        prov = json.loads(filtered["provenance"][frame])
        assert prov["source"] == "filtered" and prov["deskew"] is True and sum(prov["occlusion_flagged"]) > 0
        assert prov["targets"] == [f"2011_09_26/{cfg.drive_name}/velodyne_points/data/{frame:010d}.bin"]
        with open_cache(outs[method]) as f:
            assert json.loads(f.attrs.values["deskew"]) == {cfg.drive_name: True}
            recorded = json.loads(f.attrs.values["config"])["occlusion_filter"]
            assert recorded["method"] == method and recorded["kernel"] >= 1
    assert raw["bf"][0] == pytest.approx(inputs.calib.baseline * inputs.calib.focal_length * 256 / 1242)


def test_no_deskew_is_recorded(synth_drive, tmp_path):
    cfg, _ = synth_drive
    out = tmp_path / "c.h5"
    assert (
        main(
            [
                "cache",
                "--raw",
                str(cfg.out / "raw"),
                "--out",
                str(out),
                "--source",
                "raw",
                "--no-deskew",
                "--drives",
                cfg.drive_name,
                "--height",
                "64",
                "--width",
                "128",
                "--jobs",
                "1",
                "--quiet",
            ]
        )
        == 0
    )
    with h5py.File(out, "r") as f:
        assert json.loads(f.attrs["deskew"]) == {cfg.drive_name: False}
        assert json.loads(f["provenance"][0])["deskew"] is False
        assert json.loads(f.attrs["config"])["drives"] == [cfg.drive_name]


def test_target_resize_nearest_is_recorded_and_keeps_the_source_density(synth_drive, tmp_path, cache_io):
    datasets, _ = cache_io
    cfg, _ = synth_drive
    annotated = cfg.out / "data_depth_annotated"
    outs = {rule: tmp_path / f"{rule}.h5" for rule in ("zbuffer", "nearest")}
    for rule, out in outs.items():
        args = [
            "cache",
            "--raw",
            str(cfg.out / "raw"),
            "--out",
            str(out),
            "--annotated",
            str(annotated),
            "--height",
            "128",
            "--width",
            "256",
            "--jobs",
            "1",
            "--quiet",
        ]
        assert main(args + (["--target-resize", rule] if rule == "nearest" else [])) == 0
        with open_cache(out) as f:
            assert (
                f.attrs.values["target_resize"] == rule
                and json.loads(f.attrs.values["config"])["target_resize"] == rule
            )
            assert ("valid or empty" in f.attrs.values["resize_rule"]) == (rule == "nearest")
    d = {rule: datasets(out) for rule, out in outs.items()}
    assert np.array_equal(d["zbuffer"]["left"], d["nearest"]["left"])
    for view, cam in (("left", 2), ("right", 3)):
        depth = read_depth_png(depth_map_path(annotated, cfg.drive_name, "groundtruth", cam, 5, "train"))
        sampled = resize_sparse(depth, 128, 256, "nearest")
        rho = {rule: sample_targets(d[rule], view, 0, 128, 256) for rule in outs}
        np.testing.assert_array_equal(rho["nearest"] > 0, sampled > 0)
        np.testing.assert_array_equal(rho["nearest"][sampled > 0], np.float32(1) / sampled[sampled > 0])
        assert abs(np.mean(rho["nearest"] > 0) - np.mean(depth > 0)) < 0.02
        assert np.mean(rho["zbuffer"] > 0) > 1.5 * np.mean(rho["nearest"] > 0)


def test_same_bytes_in_every_dataset_whatever_the_jobs(linked, tmp_path, cache_io):
    datasets, assert_same = cache_io
    raw, annotated, _ = linked(10)
    one, two = tmp_path / "one.h5", tmp_path / "two.h5"
    build_cache(CacheConfig(raw=raw, out=one, annotated=annotated, jobs=1), progress=False)
    build_cache(CacheConfig(raw=raw, out=two, annotated=annotated, jobs=2), progress=False)
    assert len(datasets(one)["left"]) == 10
    assert_same(one, two)


def test_split_file_on_the_real_sample(kitti_sample, tmp_path, cache_io):
    datasets, _ = cache_io
    split = tmp_path / "tiny.txt"
    split.write_text("2011_09_26/2011_09_26_drive_0001_sync 5 l\n2011_09_26/2011_09_26_drive_0001_sync 0000000005 r\n")
    out = tmp_path / "real.h5"
    annotated = kitti_sample / "data_depth_annotated"
    summary = build_cache(
        CacheConfig(raw=kitti_sample / "raw", out=out, annotated=annotated, split=split, jobs=1), progress=False
    )
    assert summary.samples == 1 and not summary.missing
    assert summary.selection["lines"] == 2 and summary.selection["duplicates"] == 1
    d = datasets(out)
    depth = read_depth_png(
        annotated / "train/2011_09_26_drive_0001_sync/proj_depth/groundtruth/image_02/0000000005.png"
    )
    small = resize_sparse_nearest(depth, 256, 512)
    rho = sample_targets(d, "left", 0, 256, 512)
    np.testing.assert_array_equal(rho[small > 0], np.float32(1) / small[small > 0])
    assert 0.25 < (rho > 0).mean() < 0.45 and 1 / 90 < np.median(rho[rho > 0]) < 1 / 5
    assert d["bf"][0] == pytest.approx(0.5327 * 721.5377 * 512 / 1242, rel=2e-3)
    assert d["frame_id/frame"].tolist() == [5]
    with open_cache(out) as f:
        assert f.attrs.values["split"] == str(split.resolve())


def test_semidepth_list_and_missing_annotations_on_the_real_sample(kitti_sample, tmp_path, cache_io):
    datasets, _ = cache_io
    split = tmp_path / "withgt.txt"
    line = (
        "KITTI/KITTI_Raw/2011_09_26/2011_09_26_drive_0001_sync/image_02/data/0000000005.png "
        "KITTI/KITTI_Raw/2011_09_26/2011_09_26_drive_0001_sync/image_03/data/0000000005.png "
        "KITTI/KITTI_Depth/data_depth_annotated/train/2011_09_26_drive_0001_sync/proj_depth/groundtruth/image_02/0000000005.png "
        "KITTI/KITTI_Depth/data_depth_annotated/train/2011_09_26_drive_0001_sync/proj_depth/groundtruth/image_03/0000000005.png"
    )
    split.write_text(line + "\n" + line.replace("/train/", "/val/") + "\n")
    summary = build_cache(
        CacheConfig(
            raw=kitti_sample / "raw",
            out=tmp_path / "a.h5",
            annotated=kitti_sample / "data_depth_annotated",
            split=split,
            jobs=1,
        ),
        progress=False,
    )
    assert summary.samples == 1 and summary.selection["format"] == "semidepth" and summary.selection["duplicates"] == 1
    # The same frame via the raw source (deskewed with the sample's OXTS packet).
    raw = build_cache(
        CacheConfig(raw=kitti_sample / "raw", out=tmp_path / "r.h5", source="raw", jobs=1), progress=False
    )
    assert raw.samples == 1
    rho = sample_targets(datasets(tmp_path / "r.h5"), "left", 0, 256, 512)
    assert 12_000 < (rho > 0).sum() < 20_000


def test_split_frames_without_annotations_are_counted_and_listed(synth_drive, tmp_path, cache_io):
    datasets, _ = cache_io
    cfg, _ = synth_drive
    split = tmp_path / "s.txt"
    split.write_text("".join(f"2011_09_26/{cfg.drive_name} {k} l\n" for k in (6, 2, 5, 9)))
    out = tmp_path / "c.h5"
    summary = build_cache(
        CacheConfig(raw=cfg.out / "raw", out=out, annotated=cfg.out / "data_depth_annotated", split=split, jobs=1),
        progress=False,
    )
    assert summary.samples == 2 and list(summary.missing) == [
        f"2011_09_26/{cfg.drive_name} 2",
        f"2011_09_26/{cfg.drive_name} 9",
    ]
    assert datasets(out)["frame_id/frame"].tolist() == [6, 5]  # split order
