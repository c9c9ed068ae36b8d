"""Sensor timing of a synthetic drive, modelled on KITTI's drive 0001: back-to-back sweeps of
:data:`PERIOD` seconds, ``timestamps.txt`` at mid-sweep (laser forward, cameras triggered), the camera
and OXTS timestamps :data:`CAMERA_DELAY` and :data:`OXTS_DELAY` later (as drive 0001's files read).
The images belong to mid-sweep: on the real sample the annotated maps agree with the scan
compensated to mid-sweep, not to the image timestamp.
"""

from __future__ import annotations

import datetime as dt
from dataclasses import dataclass

import numpy as np

PERIOD = 0.1036
CAMERA_DELAY = 0.0106
OXTS_DELAY = 0.0209
DAY_START_HOUR = 13  # the drives of a day start within the hour after 13:00 (as the clock of KITTI's files reads)


def day_start(date: str) -> float:
    """``<date> 13:00:00`` (``date`` like 2011_09_26) in seconds since 1970 (2011_09_26: 1317042000)."""
    day = dt.datetime.strptime(date, "%Y_%m_%d").replace(hour=DAY_START_HOUR)
    return (day - dt.datetime(1970, 1, 1)).total_seconds()


@dataclass(frozen=True)
class Timeline:
    """(N,) times in s relative to ``base`` (seconds since 1970 of the middle of sweep 0); ``camera``:
    what the image timestamp files say (the exposure is at ``velo_mid``)."""

    base: float
    velo_start: np.ndarray
    velo_end: np.ndarray
    velo_mid: np.ndarray
    camera: np.ndarray
    oxts: np.ndarray


def make_timeline(frames: int, rng: np.random.Generator, date: str = "2011_09_26") -> Timeline:
    bounds = np.arange(frames + 1) * PERIOD + rng.normal(0, 2e-4, frames + 1)
    mid = 0.5 * (bounds[:-1] + bounds[1:])
    camera = mid + CAMERA_DELAY + rng.normal(0, 1e-4, frames)
    oxts = mid + OXTS_DELAY + rng.normal(0, 2e-4, frames)
    shift = mid[0]
    base = day_start(date) + float(rng.integers(0, 3600)) + shift
    return Timeline(base, bounds[:-1] - shift, bounds[1:] - shift, mid - shift, camera - shift, oxts - shift)


def with_earlier_frames(times: np.ndarray, first: int) -> np.ndarray:
    """(first + N,) a sensor's relative times for a drive whose frames start at index ``first``:
    ``first`` earlier frames, one sweep period apart, before ``times`` (KITTI's timestamp files
    have one line per frame index, from frame 0)."""
    return np.concatenate([times[0] + PERIOD * np.arange(-first, 0), times])
