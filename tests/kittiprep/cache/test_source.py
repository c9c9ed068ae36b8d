"""The target source: one type, built once from ``--source`` and ``--projected``."""

from __future__ import annotations

import pytest

from kittiprep.cache.config import CacheConfig
from kittiprep.cache.source import SOURCES, TargetSource
from kittiprep.io.layout import VELODYNE_FILTERED, VELODYNE_RAW


def test_each_source_says_what_it_needs():
    table = {
        s: (
            TargetSource(s).uses_lidar,
            TargetSource(s).needs_annotated,
            TargetSource(s).filtered,
            TargetSource(s).audited,
        )
        for s in SOURCES
    }
    assert table == {
        "annotated": (False, True, False, False),
        "raw": (True, False, False, False),
        "filtered": (True, False, True, False),
        "audited": (True, True, False, True),
    }
    assert TargetSource("filtered", projected=True).projected_kind == VELODYNE_FILTERED
    assert TargetSource("raw", projected=True).projected_kind == VELODYNE_RAW
    assert TargetSource("audited", projected=True).projected_kind == VELODYNE_RAW
    assert str(TargetSource("audited")) == "audited"
    with pytest.raises(ValueError, match="reads no projected maps"):
        _ = TargetSource("raw").projected_kind


def test_bad_sources_are_refused_at_construction():
    with pytest.raises(
        ValueError, match=r"source: expected one of \('annotated', 'raw', 'filtered', 'audited'\), got 'lidar'"
    ):
        TargetSource("lidar")
    with pytest.raises(ValueError, match="projected maps are LiDAR targets.*got 'annotated'"):
        TargetSource("annotated", projected=True)
    with pytest.raises(ValueError, match="projected must be a bool"):
        TargetSource("raw", projected="yes")


def test_the_config_builds_the_source_once_from_its_name_and_projected(tmp_path):
    cfg = CacheConfig(raw=tmp_path, out=tmp_path / "c.h5", source="filtered", projected=tmp_path / "maps")
    assert cfg.source == TargetSource("filtered", projected=True)
    assert cfg.content()["source"] == "filtered" and cfg.projection.occlusion_method == "scan"
    assert CacheConfig(raw=tmp_path, out=tmp_path / "c.h5", source=TargetSource("raw")).source == TargetSource("raw")
    with pytest.raises(ValueError, match="needs the annotated maps' root"):
        CacheConfig(raw=tmp_path, out=tmp_path / "c.h5", source="audited")
