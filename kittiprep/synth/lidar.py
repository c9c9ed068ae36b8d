"""A Velodyne HDL-64E-like scanner ray-cast into the scene, skewed by ego-motion.

64 beams from +2.0 to -24.9 deg, 2000 columns per turn (0.18 deg, as measured on the real sample).
A sweep starts facing backwards and turns clockwise seen from above, as KITTI's; each column fires
from the sensor pose at its own time and its points are stored in that pose's frame, so the raw
scan is skewed as a real one. Points run ring by ring, top beam first, azimuth increasing from
behind the car (KITTI's start ahead; :mod:`kittiprep.geometry.scan_mesh` reads both). Tree crowns
are porous to the laser, and a beam (~2 mrad) straddling a depth edge may return the other side's
range (a "mixed" return).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from kittiprep.synth.raycast import Hits, SceneCaster
from kittiprep.synth.scene import Material

if TYPE_CHECKING:
    from kittiprep.synth.world import World

MAX_RANGE = 120.0
MIN_RANGE = 2.0
RANGE_NOISE = 0.02  # m, one sigma
DROPOUT = 0.02
FOLIAGE_GAPS = 0.7  # share of the beams reaching a tree crown that pass through it
FOOTPRINT_HALF = 1e-3  # rad: half the beam divergence of the HDL-64E (~2 mrad)
EDGE_STEP = 0.5  # m (+ 5% of the range): a depth edge
EDGE_OTHER_SIDE = 0.5  # probability that a beam straddling an edge returns the other side's range


@dataclass(frozen=True)
class Hdl64:
    """Beam geometry. elevation: (64,) rad, top beam first; n_columns per turn."""

    elevation: np.ndarray
    n_columns: int = 2000

    @classmethod
    def kitti_like(cls, rng: np.random.Generator) -> Hdl64:
        upper = np.linspace(2.0, -8.33, 32)
        lower = np.linspace(-8.83, -24.9, 32)
        jitter = rng.normal(0.0, 0.03, 64)  # per-laser calibration spread
        return cls(np.radians(np.concatenate([upper, lower]) + jitter))

    @property
    def azimuth(self) -> np.ndarray:
        """(C,) column azimuths in rad, increasing from -pi (behind, to the right)."""
        return -np.pi + (np.arange(self.n_columns) + 0.5) * 2 * np.pi / self.n_columns

    def firing_fraction(self) -> np.ndarray:
        """(C,) fraction of the sweep done when each column fires (clockwise from the back)."""
        return (np.pi - self.azimuth) / (2 * np.pi)

    def directions(self) -> np.ndarray:
        """(64, C, 3) unit ray directions in the sensor frame (x forward, y left, z up)."""
        el, az = self.elevation[:, None], self.azimuth[None, :]
        return np.stack(np.broadcast_arrays(np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)), -1)


@dataclass(frozen=True)
class Sweep:
    """One simulated sweep: ``scan`` (N, 4) float32 ``x, y, z, reflectance`` in the sensor frame at each
    point's firing time (KITTI's ``.bin``); ``world`` (N, 3) noise-free and ``world_measured`` (N, 3)
    measured points in the world frame (perfectly motion-compensated); firing ``time`` (N,) s;
    ``vehicle`` (N,) int16 moving vehicle each point lies on (-1: static scene)."""

    scan: np.ndarray
    world: np.ndarray
    world_measured: np.ndarray
    time: np.ndarray
    vehicle: np.ndarray


def _through_foliage(
    caster: SceneCaster, origins: np.ndarray, dirs: np.ndarray, times: np.ndarray, hits: Hits, passing: np.ndarray
) -> Hits:
    """``hits`` where the ``passing`` rays that hit foliage go on through it to what lies behind."""
    fields = dataclasses.asdict(hits)  # copies of the arrays
    idx = np.nonzero(passing & hits.ok & (hits.material == Material.FOLIAGE))[0]
    start = hits.t[idx] + 1e-3  # ray parameter to go on from
    for _ in range(4):  # into a crown, out of it, maybe through a second one
        if idx.size == 0:
            break
        sub = caster.cast(origins[idx] + dirs[idx] * start[:, None], dirs[idx], times[idx])
        reached = start + sub.t
        foliage = sub.ok & (sub.material == Material.FOLIAGE)
        done = ~foliage
        for name, values in fields.items():
            values[idx[done]] = (reached if name == "t" else getattr(sub, name))[done]
        idx, start = idx[foliage], reached[foliage] + 1e-3
    fields["ok"][idx], fields["t"][idx] = False, np.inf  # lost in the leaves
    return Hits(**fields)


def _edge_returns(caster: SceneCaster, origins, dirs, times, hits: Hits, n_cols: int, rng: np.random.Generator) -> Hits:
    """``hits`` where beams whose footprint straddles a depth edge may return the other side: a ray at
    the footprint's edge, towards an azimuth neighbour at another depth, tells whether it does."""
    t = np.where(hits.ok, hits.t, np.nan).reshape(-1, n_cols)
    step = lambda a, b: np.abs(a - b) > EDGE_STEP + 0.05 * np.fmin(a, b)  # noqa: E731 - NaN compares False
    side = np.zeros(t.shape, dtype=np.int8)
    side[:, 1:][step(t[:, 1:], t[:, :-1])] = -1
    side[:, :-1][step(t[:, :-1], t[:, 1:])] = 1  # where both neighbours differ, towards the next column
    idx = np.nonzero(side.ravel())[0]
    if idx.size == 0:
        return hits
    angle = side.ravel()[idx] * FOOTPRINT_HALF  # columns are in increasing azimuth (about the up axis)
    c, s_ = np.cos(angle), np.sin(angle)
    d = dirs[idx]
    rotated = np.stack([c * d[:, 0] - s_ * d[:, 1], s_ * d[:, 0] + c * d[:, 1], d[:, 2]], 1)
    other = caster.cast(origins[idx], rotated, times[idx])
    straddles = other.ok & step(other.t.astype(np.float64), hits.t[idx].astype(np.float64))
    straddles &= rng.random(idx.size) < EDGE_OTHER_SIDE
    fields = dataclasses.asdict(hits)  # copies of the arrays
    chosen = idx[straddles]
    for name, values in fields.items():
        values[chosen] = getattr(other, name)[straddles]
    return Hits(**fields)


def simulate_sweep(world: World, t_start: float, t_end: float, rng: np.random.Generator) -> Sweep:
    """Ray-cast one sweep of ``world``'s scanner along its poses; a column fires at
    ``t_start + firing_fraction * (t_end - t_start)``."""
    caster, lidar = world.caster, world.lidar
    directions = lidar.directions()
    n_beams, n_cols, _ = directions.shape
    t_col = t_start + lidar.firing_fraction() * (t_end - t_start)
    T = world.T_world_velo(t_col)  # (C, 4, 4)
    dirs_world = np.einsum("cij,bcj->bci", T[:, :3, :3], directions)  # (B, C, 3)
    origins = np.broadcast_to(T[None, :, :3, 3], dirs_world.shape).reshape(-1, 3)
    d_flat = dirs_world.reshape(-1, 3)
    times = np.broadcast_to(t_col[None, :], (n_beams, n_cols)).reshape(-1)
    hits = caster.cast(origins, d_flat, times)
    hits = _through_foliage(caster, origins, d_flat, times, hits, rng.random(times.size) < FOLIAGE_GAPS)
    hits = _edge_returns(caster, origins, d_flat, times, hits, n_cols, rng)
    rng_true = hits.t.astype(np.float64)
    ok = hits.ok & (rng_true > MIN_RANGE) & (rng_true < MAX_RANGE)
    cos_inc = np.abs((hits.normal.astype(np.float64) * d_flat).sum(1))
    # Grazing and far returns drop out more often, as on the real sensor.
    p_drop = DROPOUT + 0.3 * (cos_inc < 0.08) + 0.1 * (rng_true > 80)
    ok &= rng.random(ok.size) >= p_drop
    idx = np.nonzero(ok)[0]  # ring-major order: top beam first, azimuth increasing
    measured = rng_true[idx] + rng.normal(0.0, RANGE_NOISE, idx.size)
    local = directions.reshape(-1, 3)[idx] * measured[:, None]
    refl = hits.reflectance[idx] * (0.35 + 0.65 * cos_inc[idx]) + rng.normal(0, 0.03, idx.size)
    refl = np.round(np.clip(refl, 0.0, 0.99), 2)
    col = idx % n_cols
    origin_pts = T[col, :3, 3]
    world = origin_pts + d_flat[idx] * rng_true[idx, None]
    world_measured = origin_pts + d_flat[idx] * measured[:, None]
    scan = np.concatenate([local, refl[:, None]], 1).astype(np.float32)
    return Sweep(scan, world, world_measured, t_col[col], hits.vehicle[idx])
