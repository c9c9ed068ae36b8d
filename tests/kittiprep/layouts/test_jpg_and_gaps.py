"""Real KITTI as users have it: .jpg images, scans missing in the middle, drives without OXTS."""

from __future__ import annotations

import json
import shutil

import h5py
import numpy as np
import pytest

from kitbase.errors import KittiFormatError
from kittiprep.audit.config import AuditConfig
from kittiprep.audit.run import run_audit
from kittiprep.cache.build import build_cache
from kittiprep.cache.config import CacheConfig
from kittiprep.cache.file import open_cache
from kittiprep.cli import main
from kittiprep.io.images import jpeg_header, read_depth_png, read_rgb
from kittiprep.io.layout import audit_folder, depth_maps, detect_image_ext
from kittiprep.project.config import ProjectConfig
from kittiprep.project.run import run_projection
from kittiprep.testing import link_copy_drive, write_split
from semidepth.evaluation.frames import items_from_split

PNG, JPG, GAPS, NO_OXTS = "9001", "9002", "9003", "9004"  # as conftest.py builds them


def test_image_ext_is_found_per_drive_and_ambiguity_is_one_line(layouts, tmp_path, capsys):
    cfg, root, drives = layouts
    assert detect_image_ext(drives[PNG].root) == "png" and detect_image_ext(drives[JPG].root) == "jpg"
    assert detect_image_ext(drives[JPG].root, image_ext="png") == "png"  # forced
    assert detect_image_ext(tmp_path / "absent") == "png"
    assert jpeg_header(drives[JPG].image(2, 0)) == (1242, 375, 8, 3)
    both = link_copy_drive(drives[JPG], tmp_path / "raw", "9010")
    shutil.copy(drives[PNG].image(2, 0), both.image_dir(2) / "0000000000.png")
    with pytest.raises(KittiFormatError, match=r"both .png and .jpg \(1 .png, 24 .jpg\): pass --image-ext"):
        detect_image_ext(both.root)
    assert main(["project", "--drive", str(both.root), "--out", str(tmp_path / "p"), "--quiet"]) == 2
    assert capsys.readouterr().err.count("\n") == 1
    assert (
        main(
            [
                "project",
                "--drive",
                str(both.root),
                "--out",
                str(tmp_path / "p"),
                "--quiet",
                "--cams",
                "2",
                "--image-ext",
                "jpg",
                "--jobs",
                "1",
            ]
        )
        == 0
    )
    for folder in ("image_02/data", "image_03/data"):
        for p in (both.root / folder).iterdir():
            p.unlink()
    with pytest.raises(KittiFormatError, match="no .png or .jpg images in image_02/data, image_03/data"):
        detect_image_ext(both.root)


def test_jpg_gives_the_same_targets_and_nearly_the_same_samples(layouts):
    cfg, root, drives = layouts
    caches = {}
    for d in (PNG, JPG):
        out = root / f"cache_{d}.h5"
        build_cache(
            CacheConfig(
                raw=root / "raw",
                out=out,
                annotated=root / "annotated",
                split=write_split(root / f"split_{d}.txt", [drives[d]], (5, 6)),
                height=64,
                width=128,
                jobs=1,
            ),
            progress=False,
        )
        with h5py.File(out, "r") as f:
            caches[d] = (
                {
                    k: f[k][()]
                    for k in (
                        "targets/left/index",
                        "targets/left/rho",
                        "targets/right/index",
                        "targets/right/rho",
                        "bf",
                        "K_left",
                        "original_size",
                        "left",
                        "right",
                    )
                },
                json.loads(f.attrs["image_ext"]),
                json.loads(f["provenance"][0])["images"][0],
            )
    (png, png_ext, png_image), (jpg, jpg_ext, jpg_image) = caches[PNG], caches[JPG]
    assert png_ext == {drives[PNG].name: "png"} and jpg_ext == {drives[JPG].name: "jpg"}
    assert png_image.endswith(".png") and jpg_image.endswith(".jpg")
    for key in (
        "targets/left/index",
        "targets/left/rho",
        "targets/right/index",
        "targets/right/rho",
        "bf",
        "K_left",
        "original_size",
    ):
        assert png[key].tobytes() == jpg[key].tobytes(), key
    for view in ("left", "right"):
        diff = np.abs(png[view].astype(np.int16) - jpg[view].astype(np.int16))
        assert 0 < diff.mean() < 2.0 and np.percentile(diff, 99) <= 12, (view, diff.mean())


def test_jpg_drive_through_project_audit_and_evaluate(layouts, tmp_path):
    cfg, root, drives = layouts
    maps = {}
    for d in (PNG, JPG):
        run_projection(ProjectConfig(drive=drives[d].root, out=tmp_path / d, cams=(2,), jobs=1), progress=False)
        maps[d] = read_depth_png(depth_maps(tmp_path / d, drives[d].name, "velodyne_raw").path(2, 5))
    assert np.array_equal(maps[PNG], maps[JPG]) and np.count_nonzero(maps[JPG]) > 1000
    meta = json.loads(depth_maps(tmp_path / JPG, drives[JPG].name, "velodyne_raw").meta.read_text())
    assert meta["image_ext"] == "jpg"
    result = run_audit(
        AuditConfig(
            drive=drives[JPG].root,
            annotated=root / "annotated",
            out=tmp_path / "audit",
            cams=(2,),
            projected=tmp_path / JPG,
            figures=1,
            jobs=1,
        ),
        progress=False,
    )
    assert sorted({e.frame for e in result.entries}) == [5, 6]
    assert any(
        p.name.startswith("overlay_")
        for p in (audit_folder(tmp_path / "audit", drives[JPG].name).folder / "figures").iterdir()
    )  # drawn over the .jpg
    items, missing = items_from_split(
        root / "raw", root / "annotated", write_split(tmp_path / "s.txt", [drives[JPG]], (4, 5))
    )
    assert [i.image.suffix for i in items] == [".jpg"] and missing == {
        f"{cfg.date}/{drives[JPG].name} 4 l": "no annotated map"
    }
    assert read_rgb(items[0].image).shape == (375, 1242, 3)  # what predict and evaluate read: any OpenCV image


def test_gaps_and_a_drive_without_oxts_through_project_audit_and_cache(layouts, tmp_path, capsys):
    cfg, root, drives = layouts
    out = tmp_path / "proj"
    for d in (GAPS, NO_OXTS):
        assert (
            main(
                ["project", "--drive", str(drives[d].root), "--out", str(out), "--cams", "2", "--jobs", "1", "--quiet"]
            )
            == 0
        )
    text = capsys.readouterr().out
    assert "12: 10 projected, 0 already done, 0 bad, 2 with inputs missing" in text
    assert "skipped, inputs missing: no scan 2 (frames 3, 6;" in text
    assert (
        "motion compensation: off (no OXTS data (oxts/data is missing): projected without motion compensation)" in text
    )
    gaps_meta = json.loads(depth_maps(out, drives[GAPS].name, "velodyne_raw").meta.read_text())
    assert gaps_meta["missing_frames"] == {"3": "no scan", "6": "no scan"} and gaps_meta["deskew"] is True
    oxts_meta = json.loads(depth_maps(out, drives[NO_OXTS].name, "velodyne_raw").meta.read_text())
    assert oxts_meta["deskew"] is False and "no OXTS data" in oxts_meta["notice"]
    # Audit: annotated frame 6 has no scan (skipped, reported); the OXTS-less drive is audited without deskew.
    gaps = run_audit(
        AuditConfig(
            drive=drives[GAPS].root, annotated=root / "annotated", out=tmp_path / "a1", cams=(2,), figures=0, jobs=1
        ),
        progress=False,
    )
    assert {e.frame for e in gaps.entries} == {5} and gaps.skipped == {6: "no scan"}
    report = json.loads((audit_folder(tmp_path / "a1", drives[GAPS].name).folder / "report.json").read_text())
    assert report["skipped_frames"] == {"6": "no scan"}
    assert (
        "1 annotated frames skipped, inputs missing: no scan 1"
        in (audit_folder(tmp_path / "a1", drives[GAPS].name).folder / "summary.txt").read_text()
    )
    no_oxts = run_audit(
        AuditConfig(
            drive=drives[NO_OXTS].root, annotated=root / "annotated", out=tmp_path / "a2", cams=(2,), figures=0, jobs=1
        ),
        progress=False,
    )
    assert no_oxts.deskew_variants == (False,) and "no OXTS data" in no_oxts.notice
    assert (
        "notice: no OXTS data"
        in (audit_folder(tmp_path / "a2", drives[NO_OXTS].name).folder / "summary.txt").read_text()
    )
    # Cache, raw LiDAR: frame 6 of the gappy drive is left out with its reason; the other drive has no deskew.
    summary = build_cache(
        CacheConfig(
            raw=root / "raw",
            out=tmp_path / "c.h5",
            split=write_split(tmp_path / "s.txt", [drives[GAPS], drives[NO_OXTS]], (5, 6)),
            source="raw",
            height=32,
            width=64,
            jobs=1,
        ),
        progress=False,
    )
    assert summary.samples == 3 and summary.missing == {f"{cfg.date}/{drives[GAPS].name} 6": "no scan"}
    assert summary.notices == [
        f"{drives[NO_OXTS].name}: no OXTS data (oxts/data is missing): projected without motion compensation"
    ]
    with open_cache(tmp_path / "c.h5") as f:
        assert json.loads(f.attrs.values["missing"]) == summary.missing
        assert json.loads(f.attrs.values["deskew"]) == {drives[GAPS].name: True, drives[NO_OXTS].name: False}
    assert "frames without targets: 1 (no scan 1)" in summary.render() and "notice: " in summary.render()
