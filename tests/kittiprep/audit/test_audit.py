"""audit-occlusions: exact metrics, the synthetic truth, report files, bad input."""

from __future__ import annotations

import csv
import json
import shutil

import numpy as np
import pytest

from kitbase.errors import KittiFormatError
from kitbase.metrics import depth_metrics
from kittiprep.agreement import AGREES, FARTHER, NEARER, UNSUPPORTED, classify
from kittiprep.audit.config import AuditConfig
from kittiprep.audit.filter_eval import synthetic_maps
from kittiprep.audit.labels import annotated_pixel_truth, load_visibility, precision_recall
from kittiprep.audit.run import run_audit
from kittiprep.io.images import read_depth_png, write_depth_png
from kittiprep.io.layout import TruthDrive, audit_folder
from kittiprep.lidar_maps import ProjectionSpec, project_frame
from kittiprep.project.config import ProjectConfig
from kittiprep.project.run import run_projection
from kittiprep.raw_drive import open_drive


def test_visibility_columns_follow_the_colour_cameras(tmp_path):
    truth = TruthDrive(tmp_path / "drive")
    truth.lidar(7).parent.mkdir(parents=True)
    np.savez(truth.lidar(7), visibility=np.array([[0, 1], [2, 0], [1, 2]], dtype=np.uint8))
    assert load_visibility(truth.folder, 7, 2).tolist() == [0, 2, 1]
    assert load_visibility(truth.folder, 7, 3).tolist() == [1, 0, 2]
    with pytest.raises(ValueError, match=r"cam: expected one of \(2, 3\), got 0"):
        load_visibility(truth.folder, 7, 0)


def test_classes_by_hand():
    raw = np.array([[10.0, 10.0, 10.0, 10.0, 0.0]])
    ann = np.array([[10.4, 9.0, 11.0, 0.0, 5.0]])
    np.testing.assert_array_equal(classify(raw, ann, 0.05)[0], [AGREES, FARTHER, NEARER, UNSUPPORTED, 0])


def test_metrics_by_hand():
    m = depth_metrics(np.array([1.9, 4.0]), np.array([1.0, 4.0]))
    assert m.abs_rel == pytest.approx(0.45) and m.sq_rel == pytest.approx(0.405)
    assert m.rmse == pytest.approx(np.sqrt(0.405)) and m.rmse_log == pytest.approx(np.sqrt(np.log(1.9) ** 2 / 2))
    assert (m.a1, m.a2, m.a3) == (0.5, 0.5, 1.0)  # 1.9 is above 1.25^2 = 1.5625, below 1.25^3


def _independent(raw, ann, threshold, max_depth):
    """Straightforward loop over pixels, written apart from the library."""
    pairs, n_points, farther = [], 0, 0
    for r in range(raw.shape[0]):
        for c in range(raw.shape[1]):
            d, g = float(raw[r, c]), float(ann[r, c])
            if not 1e-3 < d < max_depth:
                continue
            n_points += 1
            if 1e-3 < g < max_depth:
                pairs.append((d, g))
                farther += d - g > threshold * g
    p, g = np.array(pairs).T
    thresh = np.maximum(p / g, g / p)
    return {
        "overlap_fraction": len(pairs) / n_points,
        "abs_rel": np.mean(np.abs(p - g) / g),
        "sq_rel": np.mean((p - g) ** 2 / g),
        "rmse": np.sqrt(np.mean((p - g) ** 2)),
        "rmse_log": np.sqrt(np.mean((np.log(p) - np.log(g)) ** 2)),
        "a1": np.mean(thresh < 1.25),
        "a2": np.mean(thresh < 1.25**2),
        "a3": np.mean(thresh < 1.25**3),
        "artifact_fraction": farther / len(pairs),
    }


def test_real_frame_metrics_equal_an_independent_computation(kitti_sample, tmp_path):
    drive = kitti_sample / "raw/2011_09_26/2011_09_26_drive_0001_sync"
    annotated = kitti_sample / "data_depth_annotated"
    cfg = AuditConfig(drive=drive, annotated=annotated, out=tmp_path / "audit", figures=1, jobs=1)
    result = run_audit(cfg, progress=False)
    folder = audit_folder(tmp_path / "audit", drive.name).folder
    assert (
        folder == tmp_path / "audit" / drive.name / "proj_depth" / "occlusion_flags"
    )  # KITTI's layout, one root for all drives
    inputs, _ = open_drive(drive, (2, 3), None)
    for deskew in (False, True):
        maps = project_frame(inputs.scan(5), inputs.calib, (2, 3), inputs.motion(5, "forward") if deskew else None)
        for cam in (2, 3):
            ann = read_depth_png(
                annotated / f"train/2011_09_26_drive_0001_sync/proj_depth/groundtruth/image_0{cam}/0000000005.png"
            )
            expected = _independent(maps[cam], ann, 0.05, 80.0)
            row = next(e.row() for e in result.entries if e.cam == cam and e.deskew == deskew)
            for key, value in expected.items():
                assert row[key] == pytest.approx(value, abs=1e-6), (cam, deskew, key)
    report = json.loads((folder / "report.json").read_text())
    assert len(report["entries"]) == 4 and report["frames_without_annotation"] == {"2": [], "3": []}
    # Motion compensation matters on the real frame: the overlap with the annotation rises.
    by = {(e["cam"], e["deskew"]): e for e in report["entries"]}
    assert by[(2, True)]["overlap_fraction"] > by[(2, False)]["overlap_fraction"] + 0.1
    for key in (
        "frame",
        "cam",
        "deskew",
        "n_points",
        "overlap_fraction",
        "abs_rel",
        "sq_rel",
        "rmse",
        "rmse_log",
        "a1",
        "a2",
        "a3",
        "artifact_fraction",
    ):
        assert key in report["entries"][0] and key in report["summary"][0]
    rows = list(csv.DictReader(open(folder / "report.csv")))
    assert len(rows) == 4 + 4 and rows[0]["cam"] in ("2", "3")
    figures = sorted(p.name for p in (folder / "figures").iterdir())
    assert "artifacts_by_distance.png" in figures and any(f.startswith("overlay_0000000005") for f in figures)


def test_synthetic_audit_finds_the_true_artifacts(synth_drive):
    cfg, _ = synth_drive
    drive = cfg.out / "raw" / cfg.date / cfg.drive_name
    maps = synthetic_maps(drive, cfg.out / "truth" / cfg.drive_name, [5, 6])
    flags, truth = [], []
    for m, (frame, cam) in zip(maps, [(5, 2), (5, 3), (6, 2), (6, 3)]):
        ann = read_depth_png(
            cfg.out
            / "data_depth_annotated/train"
            / cfg.drive_name
            / f"proj_depth/groundtruth/image_0{cam}/{frame:010d}.png"
        )
        artifact, scored = annotated_pixel_truth(m.depth, ann)
        keep = scored & m.scored
        flags.append(artifact[keep])
        truth.append(m.artifact[keep])
    precision, recall, positives = precision_recall(
        np.concatenate(flags), np.concatenate(truth), np.ones(sum(map(len, flags)), bool)
    )
    assert positives > 30
    assert precision >= 0.9 and recall >= 0.9, (precision, recall)


def test_audit_of_projected_maps_and_drive_summary(synth_drive, tmp_path):
    cfg, _ = synth_drive
    drive = cfg.out / "raw" / cfg.date / cfg.drive_name
    out = tmp_path / "proj"
    out.mkdir()
    run_projection(ProjectConfig(drive=drive, out=out, jobs=1), progress=False)
    result = run_audit(
        AuditConfig(drive=drive, annotated=cfg.out / "data_depth_annotated", out=tmp_path / "r", projected=out, jobs=2),
        progress=False,
    )
    assert {e.deskew for e in result.entries} == {True}  # read from the projection's meta.json
    assert sorted({e.frame for e in result.entries}) == [5, 6]
    assert result.frames_without_annotation[2] == [0, 1, 2, 3, 4, 7, 8, 9, 10, 11]
    summary = (audit_folder(tmp_path / "r", cfg.drive_name).folder / "summary.txt").read_text()
    assert "paper (Eigen, raw LiDAR)" in summary and "10 frames without an annotated map" in summary


def test_bad_inputs(synth_drive, tmp_path):
    cfg, _ = synth_drive
    drive = cfg.out / "raw" / cfg.date / cfg.drive_name
    ann = tmp_path / "ann"
    shutil.copytree(cfg.out / "data_depth_annotated", ann)
    maps = ann / "train" / cfg.drive_name / "proj_depth" / "groundtruth"
    base = dict(drive=drive, annotated=ann, jobs=1)
    with pytest.raises(KittiFormatError, match="annotated folder is missing"):
        run_audit(AuditConfig(**{**base, "annotated": tmp_path / "none"}, out=tmp_path / "r1"), progress=False)
    assert not (tmp_path / "r1").exists()
    write_depth_png(maps / "image_02" / "0000000042.png", np.ones((375, 1242)))
    with pytest.raises(KittiFormatError, match="frame 42 does not exist in the drive"):
        run_audit(AuditConfig(**base, out=tmp_path / "r2"), progress=False)
    (maps / "image_02" / "0000000042.png").unlink()
    write_depth_png(maps / "image_02" / "0000000005.png", np.ones((100, 200)))
    with pytest.raises(KittiFormatError, match="expected size 1242x375, got 200x100"):
        run_audit(AuditConfig(**base, out=tmp_path / "r3"), progress=False)
    import cv2

    cv2.imwrite(str(maps / "image_02" / "0000000005.png"), np.zeros((375, 1242), np.uint8))
    with pytest.raises(KittiFormatError, match="expected a single-channel uint16 PNG"):
        run_audit(AuditConfig(**base, out=tmp_path / "r4"), progress=False)
    assert not any(p.name.startswith(("r2", "r3", "r4")) for p in tmp_path.iterdir()), "half-written report left behind"
    audit_folder(tmp_path / "exists", cfg.drive_name).folder.mkdir(parents=True)
    with pytest.raises(FileExistsError, match="use --overwrite"):
        run_audit(AuditConfig(**base, out=tmp_path / "exists"), progress=False)
    with pytest.raises(ValueError, match="threshold"):
        AuditConfig(**base, out=tmp_path / "x", threshold=2.0)


def test_project_filter_occlusions_writes_a_third_source(synth_drive, tmp_path):
    cfg, _ = synth_drive
    drive = cfg.out / "raw" / cfg.date / cfg.drive_name
    summary = run_projection(
        ProjectConfig(drive=drive, out=tmp_path, jobs=1, projection=ProjectionSpec(occlusion_method="scan")),
        progress=False,
    )
    folder = tmp_path / cfg.drive_name / "proj_depth" / "velodyne_filtered"
    meta = json.loads((folder / "meta.json").read_text())
    assert meta["occlusion_filter"]["kernel"] == 5
    filtered = read_depth_png(folder / "image_03" / "0000000006.png")
    inputs, _ = open_drive(drive, (3,), True)
    raw = project_frame(inputs.scan(6), inputs.calib, (3,), inputs.motion(6, "forward"))[3]
    assert np.all((filtered == 0) | (np.abs(filtered - raw) < 1 / 256))  # a subset of the raw map
    assert 0 < np.count_nonzero(raw) - np.count_nonzero(filtered) < 0.2 * np.count_nonzero(raw)
    assert summary.done == cfg.frames


def test_drives_audited_into_one_root_keep_their_own_audit_and_the_cache_reads_that_root(synth_drive, tmp_path):
    import os

    from kittiprep.cache.build import build_cache
    from kittiprep.cache.config import CacheConfig
    from kittiprep.io.layout import CALIB_FILES, drive_name

    cfg, _ = synth_drive
    twin = drive_name(cfg.date, "9009")  # the synthetic drive again, under a second name (links)
    raw, ann = tmp_path / "raw" / cfg.date, tmp_path / "ann" / "train"
    raw.mkdir(parents=True)
    ann.mkdir(parents=True)
    for name in CALIB_FILES:
        os.symlink(cfg.out / "raw" / cfg.date / name, raw / name)
    for name in (cfg.drive_name, twin):
        os.symlink(cfg.out / "raw" / cfg.date / cfg.drive_name, raw / name)
        os.symlink(cfg.out / "data_depth_annotated" / "train" / cfg.drive_name, ann / name)
    root = tmp_path / "audit"
    for name in (cfg.drive_name, twin):
        run_audit(AuditConfig(drive=raw / name, annotated=ann.parent, out=root, figures=0, jobs=1), progress=False)
    reports = {
        name: json.loads((audit_folder(root, name).folder / "report.json").read_text())
        for name in (cfg.drive_name, twin)
    }
    assert {n: r["drive"] for n, r in reports.items()} == {
        n: str(raw / n) for n in reports
    }  # neither replaced the other
    assert sorted(p.name for p in root.iterdir()) == sorted([cfg.drive_name, twin])
    assert sorted(p.name for p in audit_folder(root, twin).cam_dir(2).iterdir()) == ["0000000005.png", "0000000006.png"]
    summary = build_cache(
        CacheConfig(
            raw=tmp_path / "raw",
            annotated=ann.parent,
            out=tmp_path / "audited.h5",
            source="audited",
            flags=(root,),
            height=64,
            width=128,
            jobs=1,
        ),
        progress=False,
    )
    assert summary.samples == 4  # frames 5 and 6 of both drives, their targets cut by each drive's own flags


def test_the_distance_bins_end_at_the_max_depth_scored(synth_drive, tmp_path):
    from kittiprep.audit.summary import distance_bins
    from kittiprep.io.stage_files import read_flags

    assert distance_bins(80.0).tolist() == [0, 5, 10, 15, 20, 30, 40, 60, 80]
    assert distance_bins(100.0).tolist() == [0, 5, 10, 15, 20, 30, 40, 60, 80, 100]
    assert distance_bins(50.0).tolist() == [0, 5, 10, 15, 20, 30, 40, 50]
    cfg, _ = synth_drive
    drive = cfg.out / "raw" / cfg.date / cfg.drive_name
    annotated = cfg.out / "data_depth_annotated"
    result = run_audit(
        AuditConfig(drive=drive, annotated=annotated, out=tmp_path / "r", max_depth=100.0, figures=0, jobs=1),
        progress=False,
    )
    flags = audit_folder(tmp_path / "r", cfg.drive_name)
    beyond_80 = 0
    for e in (e for e in result.entries if e.deskew == result.deskew_variants[-1]):
        assert len(e.overlap_by_distance) == len(e.artifacts_by_distance) == 9
        ann = read_depth_png(
            annotated / "train" / cfg.drive_name / f"proj_depth/groundtruth/image_0{e.cam}/{e.frame:010d}.png"
        )
        classes = read_flags(flags, e.cam, e.frame, ann.shape[::-1])
        overlap = np.isin(classes, (AGREES, FARTHER, NEARER))
        far = overlap & (ann > 80) & (ann <= 100)
        assert e.overlap_by_distance[-1] == np.count_nonzero(far)
        assert e.artifacts_by_distance[-1] == np.count_nonzero(far & (classes == FARTHER))
        beyond_80 += e.overlap_by_distance[-1]
    assert beyond_80 > 0
