"""Shared fixtures: a small synthetic drive and the real KITTI sample (if present)."""

from __future__ import annotations

import contextlib
import os
import signal
import time
from pathlib import Path

import pytest

from kittiprep.synth.config import SynthConfig
from kittiprep.synth.drive import generate
from tests.faults import processes

# Every process the suite starts inherits this marker, so that the check at the end finds
# it even after its parent died (tests/faults/processes.py).
TOKEN = f"{os.getpid()}-{time.time_ns()}"
os.environ[processes.MARKER] = TOKEN
# Helpers of this process that end with it: they read end-of-file on their pipe when it exits.
OWN_HELPERS = ("resource_tracker", "compile_worker")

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
def no_process_outlives_the_suite():
    """After the last test, no process the suite started is left: neither a child of this
    process or of its children (a stage's loky workers, a DataLoader's), nor a process that
    carries the run's environment marker whatever its parent now (the workers of a
    command a test killed). This process's own helpers that end with it (its resource
    trackers, a compile worker) are not counted. The run fails, naming each one, and they
    are killed."""
    yield
    me = os.getpid()

    def ends_with_this_process(pid: int) -> bool:
        return processes.parent_of(pid) == me and any(h in processes.command_line(pid) for h in OWN_HELPERS)

    left = processes.wait_gone(
        {p for p in processes.marked(TOKEN) | processes.descendants(me) if not ends_with_this_process(p)}, 5
    )
    report = processes.describe(left)
    for pid in left:
        with contextlib.suppress(OSError):
            os.kill(pid, signal.SIGKILL)
    assert not left, f"processes started by the test suite outlived it:\n{report}"
