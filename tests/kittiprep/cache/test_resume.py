"""Crash safety: a killed build leaves no cache, and a rerun finishes with the datasets of an uninterrupted one."""

from __future__ import annotations

import dataclasses
import os
import signal
import subprocess
import sys
import time

import h5py
import pytest

import kittiprep.cache.build as build_module
from kittiprep.cache.build import build_cache
from kittiprep.cache.config import CacheConfig
from kittiprep.cache.file import open_cache
from kittiprep.cache.writer import partial_path


@pytest.fixture()
def assert_same(cache_io):
    return cache_io[1]


@pytest.fixture()
def drive(linked40):
    return linked40


@pytest.fixture()
def job(linked40, tmp_path):
    """``(config of a one-worker build into a fresh folder, the uninterrupted cache)``."""
    raw, annotated, ref = linked40
    return CacheConfig(raw=raw, out=tmp_path / "c.h5", annotated=annotated, jobs=1), ref


def test_killed_build_process_resumes_to_identical_datasets(drive, tmp_path, assert_same):
    raw, annotated, ref = drive
    out = tmp_path / "killed.h5"
    cmd = [
        sys.executable,
        "-m",
        "kittiprep.cli",
        "cache",
        "--raw",
        str(raw),
        "--annotated",
        str(annotated),
        "--out",
        str(out),
        "--jobs",
        "2",
        "--quiet",
    ]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    tmp = partial_path(out)
    deadline = time.time() + 120
    # ~1.6 MB per sample: kill once about 10 of the 40 samples are in.
    while time.time() < deadline and proc.poll() is None and (not tmp.exists() or tmp.stat().st_size < 16e6):
        time.sleep(0.002)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert not out.exists(), "the run finished before it was killed"
    assert tmp.exists()
    summary = build_cache(CacheConfig(raw=raw, out=out, annotated=annotated, jobs=2), progress=False)
    assert 0 < summary.resumed_from < 40 and summary.samples == 40
    assert not tmp.exists()
    assert_same(out, ref)


def _interrupted_build(cfg: CacheConfig, monkeypatch, tasks: int) -> None:
    """Run a build that is interrupted (KeyboardInterrupt) after ``tasks`` worker tasks."""
    real = build_module.make_samples
    count = {"n": 0}

    def flaky(*args, **kwargs):
        count["n"] += 1
        if count["n"] > tasks:
            raise KeyboardInterrupt
        return real(*args, **kwargs)

    monkeypatch.setattr(build_module, "make_samples", flaky)
    with pytest.raises(KeyboardInterrupt):
        build_cache(cfg, progress=False)
    monkeypatch.undo()
    assert not cfg.out.exists() and partial_path(cfg.out).exists()


def test_interrupted_build_resumes_where_it_stopped(job, assert_same, monkeypatch):
    cfg, ref = job
    _interrupted_build(cfg, monkeypatch, 3)
    with open_cache(partial_path(cfg.out), structure=False) as f:
        assert f.attrs.values["samples_done"] == 3 * build_module.CHUNK and not f.attrs.values.get("complete", False)
    summary = build_cache(cfg, progress=False)
    assert summary.resumed_from == 12 and "12 kept from an interrupted build" in summary.render()
    assert_same(cfg.out, ref)


def test_a_damaged_sample_in_the_temporary_file_is_rebuilt(job, assert_same, monkeypatch):
    cfg, ref = job
    _interrupted_build(cfg, monkeypatch, 4)
    with h5py.File(partial_path(cfg.out), "r+") as f:
        f["right"][9, 0, 0, 0] ^= 0xFF  # samples from 9 on must be redone
    assert build_cache(cfg, progress=False).resumed_from == 9
    assert_same(cfg.out, ref)


def test_temporary_files_of_another_plan_or_not_hdf5_are_not_used(job, assert_same, monkeypatch):
    cfg, ref = job
    out = cfg.out
    _interrupted_build(dataclasses.replace(cfg, height=128, width=256), monkeypatch, 2)
    assert build_cache(cfg, progress=False).resumed_from == 0  # another resolution: another plan
    assert_same(out, ref)
    out.unlink()
    partial_path(out).write_bytes(b"not an HDF5 file")
    partial_path(out).with_name(out.name + ".partial.new").write_bytes(b"left by a killed salvage")
    assert build_cache(cfg, progress=False).resumed_from == 0
    assert not partial_path(out).with_name(out.name + ".partial.new").exists()
    assert_same(out, ref)
