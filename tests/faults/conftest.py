"""Fixtures of the fault-injection suite (helpers in harness.py)."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.faults.harness import shrink


@pytest.fixture()
def tiny_net(monkeypatch):
    """New runs of the in-process ``semidepth train`` use the tiny network."""
    import semidepth.commands.train as command

    monkeypatch.setattr(command, "config_from_args", shrink(command.config_from_args))


@pytest.fixture(scope="session")
def tiny_cache(synth_drive, tmp_path_factory) -> Path:
    """A raw-LiDAR cache of the 12-frame synthetic drive at 64 x 128 (12 samples)."""
    from kittiprep.cache.build import build_cache
    from kittiprep.cache.config import CacheConfig

    cfg, _ = synth_drive
    path = tmp_path_factory.mktemp("faults") / "tiny.h5"
    build_cache(CacheConfig(raw=cfg.out / "raw", out=path, source="raw", height=64, width=128, jobs=1), progress=False)
    return path
