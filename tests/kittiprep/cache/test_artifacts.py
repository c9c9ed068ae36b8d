"""The share of a cache's targets that are the audit's artifacts: hand cases of the pixel rule,
then caches of the synthetic drive against an independent count."""

from __future__ import annotations

import numpy as np
import pytest

from kitbase.resize import sampled_pixels
from kittiprep.agreement import AGREES, FARTHER
from kittiprep.audit.config import AuditConfig
from kittiprep.audit.run import run_audit
from kittiprep.cache.artifacts import artifact_pixels, cache_artifacts
from kittiprep.cache.build import build_cache
from kittiprep.cache.config import CacheConfig
from kittiprep.io.images import read_gray
from kittiprep.io.layout import audit_folder
from kittiprep.project.config import ProjectConfig
from kittiprep.project.run import run_projection

W0, H0 = 1242, 375


def _rho(depth: np.ndarray) -> np.ndarray:
    out = np.zeros_like(depth, dtype=np.float32)
    np.divide(np.float32(1.0), depth.astype(np.float32), out=out, where=depth > 0)
    return out


def test_nearest_keeps_the_flagged_point_its_pixel_samples():
    # 4 x 4 -> 2 x 2: target (i, j) samples source (2i + 1, 2j + 1).
    raw = np.zeros((4, 4), np.float32)
    raw[1, 1], raw[1, 3], raw[3, 1], raw[0, 0] = 10.0, 20.0, 30.0, 5.0
    classes = np.zeros((4, 4), np.uint8)
    classes[1, 1], classes[1, 3], classes[3, 1], classes[0, 0] = FARTHER, AGREES, FARTHER, FARTHER
    target = _rho(raw[1::2, 1::2])  # the raw cache at 2 x 2
    found = artifact_pixels(target, raw, classes, "nearest")
    np.testing.assert_array_equal(found, [[True, False], [True, False]])  # (0, 0)'s flagged point is not sampled
    # The same pixels with other targets (annotated, or the audit's points removed) hold none.
    assert not artifact_pixels(_rho(np.full((2, 2), 9.0)), raw, classes, "nearest").any()
    target_removed = target.copy()
    target_removed[classes[1::2, 1::2] == FARTHER] = 0
    assert not artifact_pixels(target_removed, raw, classes, "nearest").any()


def test_zbuffer_keeps_a_flagged_point_only_where_it_is_the_nearest():
    raw = np.zeros((4, 4), np.float32)
    raw[0, 0], raw[1, 1] = 8.0, 12.0  # block (0, 0): an unflagged 8 m point in front of a flagged 12 m one
    raw[0, 2] = 15.0  # block (0, 1): a flagged point alone
    classes = np.zeros((4, 4), np.uint8)
    classes[0, 0], classes[1, 1], classes[0, 2] = AGREES, FARTHER, FARTHER
    target = _rho(np.array([[8.0, 15.0], [0.0, 0.0]], np.float32))  # the z-buffer's raw map
    np.testing.assert_array_equal(artifact_pixels(target, raw, classes, "zbuffer"), [[False, True], [False, False]])
    # Where the flagged point is the nearer one it survives.
    classes[0, 0], classes[1, 1] = FARTHER, AGREES
    np.testing.assert_array_equal(artifact_pixels(target, raw, classes, "zbuffer"), [[True, True], [False, False]])


def test_artifact_pixels_checks_its_inputs():
    with pytest.raises(ValueError, match="differ in shape"):
        artifact_pixels(np.zeros((2, 2)), np.zeros((4, 4)), np.zeros((4, 3), np.uint8), "nearest")
    with pytest.raises(ValueError, match="target resize"):
        artifact_pixels(np.zeros((2, 2)), np.zeros((4, 4)), np.zeros((4, 4), np.uint8), "bilinear")


@pytest.fixture(scope="module")
def audited_drive(synth_drive, tmp_path_factory):
    """The synthetic drive projected and audited (frames 5 and 6 have annotated maps), and a split of those frames."""
    cfg, _ = synth_drive
    work = tmp_path_factory.mktemp("artifacts")
    drive = cfg.out / "raw" / cfg.date / cfg.drive_name
    run_projection(ProjectConfig(drive=drive, out=work / "proj", jobs=1), progress=False)
    run_audit(
        AuditConfig(
            drive=drive,
            annotated=cfg.out / "data_depth_annotated",
            out=work / "audit",
            projected=work / "proj",
            figures=0,
            jobs=1,
        ),
        progress=False,
    )
    split = work / "frames.txt"
    split.write_text("".join(f"{cfg.date}/{cfg.drive_name} {k} l\n" for k in (5, 6)))
    return cfg, work, split


def _cache(cfg, work, split, out, source, height, width, rule):
    build_cache(
        CacheConfig(
            raw=cfg.out / "raw",
            annotated=cfg.out / "data_depth_annotated",
            out=out,
            source=source,
            projected=None if source == "annotated" else work / "proj",
            flags=(work / "audit",) if source == "audited" else (),
            split=split,
            height=height,
            width=width,
            target_resize=rule,
            jobs=1,
        ),
        progress=False,
    )
    return out


def test_caches_keep_the_artifacts_their_rule_samples(audited_drive, tmp_path):
    cfg, work, split = audited_drive
    flags = audit_folder(work / "audit", cfg.drive_name)
    classes = {(cam, f): read_gray(flags.path(cam, f), (W0, H0)) for cam in (2, 3) for f in (5, 6)}
    flagged = sum(int(np.count_nonzero(c == FARTHER)) for c in classes.values())
    assert flagged > 100

    # At the original size every flagged point is a target of the raw cache.
    full = cache_artifacts(
        _cache(cfg, work, split, tmp_path / "full.h5", "raw", H0, W0, "nearest"), work / "proj", work / "audit"
    )
    assert (full.artifacts, full.flagged_points, full.samples) == (flagged, flagged, 2)
    assert full.share == pytest.approx(flagged / full.targets) and full.original_share == pytest.approx(
        flagged / full.raw_points
    )

    # Nearest sampling at 64 x 128 keeps exactly the flagged points the sampled pixels hold.
    rows, cols = sampled_pixels((H0, W0), (64, 128))
    expect = sum(int(np.count_nonzero(c[np.ix_(rows, cols)] == FARTHER)) for c in classes.values())
    raw = cache_artifacts(
        _cache(cfg, work, split, tmp_path / "raw.h5", "raw", 64, 128, "nearest"), work / "proj", work / "audit"
    )
    assert raw.artifacts == expect > 0 and raw.rule == "nearest" and raw.source == "raw"

    # The audit's own points removed, or the annotated maps: none; the z-buffer keeps far fewer.
    for source in ("audited", "annotated"):
        none = cache_artifacts(
            _cache(cfg, work, split, tmp_path / f"{source}.h5", source, 64, 128, "nearest"),
            work / "proj",
            work / "audit",
        )
        assert none.artifacts == 0 and none.targets > 0
    zbuffer = cache_artifacts(
        _cache(cfg, work, split, tmp_path / "z.h5", "raw", 64, 128, "zbuffer"), work / "proj", work / "audit"
    )
    assert zbuffer.share < raw.share / 4
