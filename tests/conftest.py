"""Shared fixtures: a small synthetic drive and the real KITTI sample (if present)."""

from __future__ import annotations

import signal
import time
from pathlib import Path

import pytest

from kittiprep.synth.config import SynthConfig
from kittiprep.synth.drive import generate

# A suite started in the background without job control (nohup, `cmd &` in a script) inherits
# SIGINT ignored, and so would every command the interrupt tests start: give them what a
# terminal gives, Python's own handler here and the default disposition in the children.
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)

REPO = Path(__file__).resolve().parents[1]
KITTI_SAMPLE = REPO.parent / "shared" / "kitti_sample"
SAMPLE_DATE = KITTI_SAMPLE / "raw" / "2011_09_26"
SAMPLE_DRIVE = SAMPLE_DATE / "2011_09_26_drive_0001_sync"
SAMPLE_FRAME = 5
SYNTH_FRAMES = 12


@pytest.fixture(scope="session")
def kitti_sample() -> Path:
    """The real KITTI frame in ../shared/kitti_sample (skips when it is absent)."""
    if not SAMPLE_DRIVE.is_dir():
        pytest.skip(f"real KITTI sample not found at {KITTI_SAMPLE} (it lives outside the repository, in ../shared)")
    return KITTI_SAMPLE


@pytest.fixture(scope="session")
def synth_drive(tmp_path_factory) -> tuple[SynthConfig, dict]:
    """A 12-frame synthetic drive (annotated maps for frames 5 and 6), built once per session."""
    cfg = SynthConfig(out=tmp_path_factory.mktemp("synth"), frames=SYNTH_FRAMES, seed=3, jobs=2)
    return cfg, generate(cfg, progress=False)


@pytest.fixture(scope="session")
def raw_cache(synth_drive, tmp_path_factory) -> Path:
    """A raw-LiDAR cache of the 12-frame synthetic drive at 64 x 128 (12 samples), built once
    per session: tests read it, or copy it before damaging it."""
    from kittiprep.cache.build import build_cache
    from kittiprep.cache.config import CacheConfig

    cfg, _ = synth_drive
    path = tmp_path_factory.mktemp("raw_cache") / "raw.h5"
    build_cache(CacheConfig(raw=cfg.out / "raw", out=path, source="raw", height=64, width=128, jobs=1), progress=False)
    return path


@pytest.fixture(scope="session", autouse=True)
def no_worker_outlives_the_suite():
    """After the last test, no loky worker started by an in-process build is left (issue 16)."""
    yield
    from kittiprep.testing import loky_workers

    deadline = time.monotonic() + 5
    while loky_workers() and time.monotonic() < deadline:
        time.sleep(0.1)
    assert loky_workers() == [], "loky worker processes outlived the test suite (a stage without shutdown_workers?)"
