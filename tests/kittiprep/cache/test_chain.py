"""The cache reads the earlier stages' files: --projected maps (ours, KITTI's velodyne_raw),
the audit's occlusion flags, and refuses maps made with other settings."""

from __future__ import annotations

import json

import h5py
import numpy as np
import pytest

from kittiprep.agreement import FARTHER, compare_maps
from kittiprep.audit.config import AuditConfig
from kittiprep.audit.run import run_audit
from kittiprep.cache.build import build_cache
from kittiprep.cache.config import CacheConfig
from kittiprep.cache.file import open_cache
from kittiprep.cli import main
from kittiprep.io.images import read_depth_png, read_gray
from kittiprep.io.layout import OCCLUSION_FLAGS, depth_map_path, depth_maps
from kittiprep.lidar_maps import ProjectionSpec, frame_maps
from kittiprep.project.config import ProjectConfig
from kittiprep.project.run import run_projection
from kittiprep.raw_drive import open_drive

W0, H0 = 1242, 375  # the calibration's image size: caches at full size compare pixel by pixel


def _targets(path, view: str) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per sample: (index, rho) of one view."""
    with h5py.File(path, "r") as f:
        off, idx, rho = (f[f"targets/{view}/{k}"][()] for k in ("offsets", "index", "rho"))
    return [(idx[a:b], rho[a:b]) for a, b in zip(off[:-1], off[1:])]


@pytest.fixture(scope="module")
def chain(synth_drive, tmp_path_factory):
    """The synthetic drive projected (png and npz) and audited from the png maps."""
    cfg, _ = synth_drive
    work = tmp_path_factory.mktemp("chain")
    drive = cfg.out / "raw" / cfg.date / cfg.drive_name
    for fmt in ("png", "npz"):
        run_projection(ProjectConfig(drive=drive, out=work / f"proj_{fmt}", format=fmt, jobs=1), progress=False)
    run_audit(
        AuditConfig(
            drive=drive,
            annotated=cfg.out / "data_depth_annotated",
            out=work / "audit",
            projected=work / "proj_png",
            figures=0,
            jobs=1,
        ),
        progress=False,
    )
    return cfg, work


def test_audit_writes_flags_in_the_depth_layout(chain):
    cfg, work = chain
    flags = depth_maps(work / "audit", cfg.drive_name, OCCLUSION_FLAGS)
    meta = json.loads(flags.meta.read_text())
    assert (
        meta["deskew"] is True
        and meta["velocity_model"] == "forward"
        and meta["cams"] == [2, 3]
        and meta["occlusion_filter"] is None
    )
    assert meta["codes"]["2"].startswith("farther") and meta["upstream"]["generator"] == "kittiprep project"
    assert sorted(p.name for p in flags.cam_dir(2).iterdir()) == ["0000000005.png", "0000000006.png"]
    for cam in (2, 3):
        for frame in (5, 6):
            classes = read_gray(flags.path(cam, frame), (W0, H0))
            raw = read_depth_png(depth_map_path(work / "proj_png", cfg.drive_name, "velodyne_raw", cam, frame))
            ann = read_depth_png(
                depth_map_path(cfg.out / "data_depth_annotated", cfg.drive_name, "groundtruth", cam, frame, "train")
            )
            np.testing.assert_array_equal(classes, compare_maps(raw, ann)[1])
            assert set(np.unique(classes)) <= {0, 1, 2, 3, 4} and np.count_nonzero(classes == FARTHER) > 0


def test_on_the_fly_audit_flags_the_deskewed_maps(synth_drive, tmp_path):
    cfg, _ = synth_drive
    drive = cfg.out / "raw" / cfg.date / cfg.drive_name
    run_audit(
        AuditConfig(
            drive=drive,
            annotated=cfg.out / "data_depth_annotated",
            out=tmp_path / "nested" / "audit",
            cams=(2,),
            figures=0,
            jobs=1,
        ),
        progress=False,
    )
    flags = depth_maps(tmp_path / "nested" / "audit", cfg.drive_name, OCCLUSION_FLAGS)
    assert json.loads(flags.meta.read_text())["deskew"] is True
    inputs, _ = open_drive(drive, (2,), True)
    raw = frame_maps(inputs, 6, ProjectionSpec(deskew=True), (2,))[0][2]
    ann = read_depth_png(depth_map_path(cfg.out / "data_depth_annotated", cfg.drive_name, "groundtruth", 2, 6, "train"))
    np.testing.assert_array_equal(read_gray(flags.path(2, 6)), compare_maps(raw, ann)[1])


def test_projected_maps_give_the_same_bytes_as_projecting(chain, tmp_path, cache_io):
    datasets, _ = cache_io
    cfg, work = chain
    base = dict(raw=cfg.out / "raw", source="raw", height=128, width=256, jobs=1)
    build_cache(CacheConfig(out=tmp_path / "fly.h5", **base), progress=False)
    build_cache(CacheConfig(out=tmp_path / "npz.h5", projected=work / "proj_npz", **base), progress=False)
    fly, npz = datasets(tmp_path / "fly.h5"), datasets(tmp_path / "npz.h5")
    assert fly.keys() == npz.keys()
    for name in fly:
        if name not in ("provenance", "checksum"):  # these name the input files, which differ
            assert fly[name].tobytes() == npz[name].tobytes(), name
    prov = json.loads(npz["provenance"][3])
    assert prov["targets"] == [f"{cfg.drive_name}/proj_depth/velodyne_raw/image_0{c}/0000000003.npz" for c in (2, 3)]
    with open_cache(tmp_path / "npz.h5") as f:
        upstream = json.loads(f.attrs.values["upstream"])[cfg.drive_name]["velodyne_raw"]
        assert upstream["generator"] == "kittiprep project" and upstream["deskew"] is True
        assert json.loads(f.attrs.values["config"])["projected"] == str((work / "proj_npz").resolve())
    # The PNG maps hold depth on KITTI's 1/256 m grid: the same pixels, depth within half a step.
    build_cache(CacheConfig(out=tmp_path / "png.h5", projected=work / "proj_png", **base), progress=False)
    for (i_f, r_f), (i_p, r_p) in zip(_targets(tmp_path / "fly.h5", "left"), _targets(tmp_path / "png.h5", "left")):
        assert np.array_equal(i_f, i_p)
        np.testing.assert_allclose(1 / r_p, 1 / r_f, atol=0.5 / 256 + 1e-4)


def test_projected_maps_made_otherwise_are_refused(chain, tmp_path, capsys):
    cfg, work = chain
    base = dict(raw=cfg.out / "raw", source="raw", height=64, width=128, jobs=1, projected=work / "proj_npz")
    meta = depth_maps(work / "proj_npz", cfg.drive_name, "velodyne_raw").meta
    with pytest.raises(
        ValueError, match=rf"deskew: this run asks for False but {meta} says the maps were made with True"
    ):
        build_cache(CacheConfig(out=tmp_path / "a.h5", projection=ProjectionSpec(deskew=False), **base), progress=False)
    with pytest.raises(ValueError, match="velocity model: this run asks for 'full'"):
        build_cache(
            CacheConfig(out=tmp_path / "a.h5", projection=ProjectionSpec(velocity_model="full"), **base), progress=False
        )
    args = [
        "cache",
        "--raw",
        str(cfg.out / "raw"),
        "--out",
        str(tmp_path / "b.h5"),
        "--source",
        "raw",
        "--projected",
        str(work / "proj_npz"),
        "--no-deskew",
        "--quiet",
    ]
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "asks for False" in err and "made with True" in err
    assert not (tmp_path / "a.h5").exists() and not (tmp_path / "b.h5").exists()
    # Maps of camera 2 only cannot give stereo targets.
    run_projection(
        ProjectConfig(drive=cfg.out / "raw" / cfg.date / cfg.drive_name, out=tmp_path / "cam2", cams=(2,), jobs=1),
        progress=False,
    )
    with pytest.raises(ValueError, match=r"cameras: this run asks for \[2, 3\] but .* made with \[2\]"):
        build_cache(CacheConfig(out=tmp_path / "a.h5", **{**base, "projected": tmp_path / "cam2"}), progress=False)


def test_official_velodyne_raw_maps(kitti_sample, tmp_path, cache_io):
    datasets, _ = cache_io
    official = kitti_sample / "data_depth_velodyne"
    out = tmp_path / "official.h5"
    summary = build_cache(
        CacheConfig(
            raw=kitti_sample / "raw", out=out, source="raw", projected=official, height=375, width=1242, jobs=1
        ),
        progress=False,
    )
    assert summary.samples == 1
    d = datasets(out)
    for view, cam in (("left", 2), ("right", 3)):
        truth = read_depth_png(depth_map_path(official, "2011_09_26_drive_0001_sync", "velodyne_raw", cam, 5, "train"))
        idx = np.flatnonzero(truth.ravel() > 0)
        assert idx.size > 10_000
        np.testing.assert_array_equal(d[f"targets/{view}/index"], idx)
        np.testing.assert_array_equal(d[f"targets/{view}/rho"], np.float32(1) / truth.ravel()[idx])
    prov = json.loads(d["provenance"][0])
    assert prov["targets"][0] == "2011_09_26_drive_0001_sync/proj_depth/velodyne_raw/image_02/0000000005.png"
    with open_cache(out) as f:  # KITTI's release has no meta.json: nothing to check, nothing known
        assert json.loads(f.attrs.values["upstream"]) == {"2011_09_26_drive_0001_sync": {"velodyne_raw": {}}}


def test_audit_of_official_maps_then_audited_cache(kitti_sample, tmp_path):
    official, annotated = kitti_sample / "data_depth_velodyne", kitti_sample / "data_depth_annotated"
    drive = kitti_sample / "raw" / "2011_09_26" / "2011_09_26_drive_0001_sync"
    run_audit(
        AuditConfig(drive=drive, annotated=annotated, out=tmp_path / "audit", projected=official, figures=0, jobs=1),
        progress=False,
    )
    flags = depth_maps(tmp_path / "audit", drive.name, OCCLUSION_FLAGS)
    assert json.loads(flags.meta.read_text())["upstream"] == {}
    out = tmp_path / "audited.h5"
    build_cache(
        CacheConfig(
            raw=kitti_sample / "raw",
            out=out,
            annotated=annotated,
            source="audited",
            projected=official,
            flags=(tmp_path / "audit",),
            height=375,
            width=1242,
            jobs=1,
        ),
        progress=False,
    )
    ((idx, _),) = _targets(out, "left")
    classes = read_gray(flags.path(2, 5)).ravel()
    raw = read_depth_png(depth_map_path(official, drive.name, "velodyne_raw", 2, 5, "train")).ravel()
    np.testing.assert_array_equal(idx, np.flatnonzero((raw > 0) & (classes != FARTHER)))
    assert np.count_nonzero(classes == FARTHER) > 100


def test_audited_targets_are_raw_minus_every_flagged_pixel(chain, tmp_path, cache_io):
    datasets, _ = cache_io
    cfg, work = chain
    annotated = cfg.out / "data_depth_annotated"
    base = dict(raw=cfg.out / "raw", annotated=annotated, height=H0, width=W0, jobs=1)
    audited = build_cache(
        CacheConfig(
            out=tmp_path / "audited.h5", source="audited", projected=work / "proj_png", flags=(work / "audit",), **base
        ),
        progress=False,
    )
    assert audited.samples == 2 and len(audited.missing) == 10  # the annotated source's frames
    build_cache(
        CacheConfig(out=tmp_path / "fly.h5", source="audited", projected=work / "proj_png", **base), progress=False
    )
    split = tmp_path / "frames.txt"
    split.write_text("".join(f"{cfg.date}/{cfg.drive_name} {k} l\n" for k in (5, 6)))
    build_cache(
        CacheConfig(
            out=tmp_path / "raw.h5",
            source="raw",
            projected=work / "proj_png",
            split=split,
            **{k: v for k, v in base.items() if k != "annotated"},
        ),
        progress=False,
    )
    flags = depth_maps(work / "audit", cfg.drive_name, OCCLUSION_FLAGS)
    removed = 0
    for view, cam in (("left", 2), ("right", 3)):
        raw_t, aud_t, fly_t = (_targets(tmp_path / f"{n}.h5", view) for n in ("raw", "audited", "fly"))
        for k, frame in enumerate((5, 6)):
            (i_raw, r_raw), (i_aud, r_aud) = raw_t[k], aud_t[k]
            classes = read_gray(flags.path(cam, frame)).ravel()
            assert np.all(np.isin(i_aud, i_raw))  # a subset of the raw targets ...
            assert not np.any(classes[i_aud] == FARTHER)  # ... holding no flagged pixel ...
            np.testing.assert_array_equal(i_aud, i_raw[classes[i_raw] != FARTHER])  # ... and every other one
            np.testing.assert_array_equal(r_aud, r_raw[classes[i_raw] != FARTHER])
            removed += int(np.count_nonzero(classes == FARTHER))
            # Audited on the fly (no --flags) gives the same targets.
            assert np.array_equal(fly_t[k][0], i_aud) and np.array_equal(fly_t[k][1], r_aud)
    assert removed > 0
    d = datasets(tmp_path / "audited.h5")
    prov = json.loads(d["provenance"][0])
    assert prov["source"] == "audited" and sum(prov["audit_removed"]) > 0
    assert prov["flags"][0] == f"{cfg.drive_name}/proj_depth/occlusion_flags/image_02/0000000005.png"
    with open_cache(tmp_path / "audited.h5") as f:
        assert f.attrs.values["source"] == "audited"
        assert (
            json.loads(f.attrs.values["upstream"])[cfg.drive_name][OCCLUSION_FLAGS]["generator"]
            == "kittiprep audit-occlusions"
        )


def test_flags_of_other_maps_are_refused(chain, tmp_path):
    cfg, work = chain
    base = dict(
        raw=cfg.out / "raw",
        annotated=cfg.out / "data_depth_annotated",
        height=64,
        width=128,
        jobs=1,
        source="audited",
        flags=(work / "audit",),
    )
    with pytest.raises(ValueError, match="deskew: this run asks for False"):
        build_cache(CacheConfig(out=tmp_path / "a.h5", projection=ProjectionSpec(deskew=False), **base), progress=False)
    with pytest.raises(ValueError, match="occlusion flags are for the 'audited' source"):
        CacheConfig(out=tmp_path / "a.h5", **{**base, "source": "raw"})
    with pytest.raises(ValueError, match="source 'audited' needs the annotated maps' root"):
        CacheConfig(out=tmp_path / "a.h5", **{**base, "annotated": None})
