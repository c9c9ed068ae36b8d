"""A Velodyne HDL-64E-like scanner ray-cast into the scene, skewed by ego-motion.

Beams: 32 upper lasers from +2.0 to -8.33 deg (~1/3 deg apart) and 32 lower lasers
from -8.83 to -24.9 deg (~1/2 deg apart). Azimuth: 2000 columns per turn (0.18 deg),
the spacing measured on the real KITTI sample (1836 points per ring over the ~340 deg
kept; the HDL-64E's 0.08-0.09 deg figure holds at 5 Hz, not at KITTI's 10 Hz).
A sweep starts facing backwards and turns clockwise seen from above, as KITTI's (see
:mod:`kittiprep.geometry.deskew`); every column is fired from the sensor pose at its
own time, and each point is stored in the sensor frame at that time, so the raw scan
is skewed exactly as a real one. Points are written ring by ring, top beam first, with
azimuth increasing within a ring from behind the car (KITTI's ``.bin`` rings run the same
way but start straight ahead; :mod:`kittiprep.geometry.scan_mesh` recovers both).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import open3d as o3d

from kittiprep.synth.camera import INVALID, cast
from kittiprep.synth.scene import SceneMesh

MAX_RANGE = 120.0
MIN_RANGE = 2.0
RANGE_NOISE = 0.02  # m, one sigma
DROPOUT = 0.02


@dataclass(frozen=True)
class Hdl64:
    """Beam geometry. elevation: (64,) rad, top beam first; n_columns per turn."""

    elevation: np.ndarray
    n_columns: int = 2000

    @classmethod
    def kitti_like(cls, rng: np.random.Generator) -> "Hdl64":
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
        el = self.elevation[:, None]
        az = self.azimuth[None, :]
        return np.stack(np.broadcast_arrays(np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)), -1)


@dataclass(frozen=True)
class Sweep:
    """One simulated sweep.

    Attributes:
        scan: (N, 4) float32 ``x, y, z, reflectance``, each point in the sensor frame at
            its firing time (what KITTI's ``.bin`` holds).
        world: (N, 3) float64 noise-free surface points in the world frame.
        world_measured: (N, 3) float64 the measured (noisy) points in the world frame,
            i.e. perfectly motion-compensated.
        time: (N,) float64 firing time of each point (s, drive clock).
    """

    scan: np.ndarray
    world: np.ndarray
    world_measured: np.ndarray
    time: np.ndarray


def simulate_sweep(
    scene: o3d.t.geometry.RaycastingScene,
    mesh: SceneMesh,
    lidar: Hdl64,
    directions: np.ndarray,
    T_world_velo_at,
    t_start: float,
    t_end: float,
    rng: np.random.Generator,
) -> Sweep:
    """Ray-cast one sweep.

    Args:
        directions: (64, C, 3) from :meth:`Hdl64.directions` (reused across sweeps).
        T_world_velo_at: callable (C,) times -> (C, 4, 4) Velodyne poses.
        t_start, t_end: sweep interval; a column fires at ``t_start + firing_fraction * (t_end - t_start)``.
        rng: noise source (per sweep, for determinism).
    """
    n_beams, n_cols, _ = directions.shape
    t_col = t_start + lidar.firing_fraction() * (t_end - t_start)
    T = T_world_velo_at(t_col)  # (C, 4, 4)
    dirs_world = np.einsum("cij,bcj->bci", T[:, :3, :3], directions)  # (B, C, 3)
    origins = np.broadcast_to(T[None, :, :3, 3], dirs_world.shape)
    hit = cast(scene, origins.reshape(-1, 3), dirs_world.reshape(-1, 3))
    rng_true = hit["t_hit"].astype(np.float64)
    prim = hit["prim"]
    ok = np.isfinite(rng_true) & (prim != INVALID) & (rng_true > MIN_RANGE) & (rng_true < MAX_RANGE)
    n = hit["normal"].astype(np.float64)
    d_flat = dirs_world.reshape(-1, 3)
    cos_inc = np.abs((n * d_flat).sum(1))
    # Grazing and far returns drop out more often, as on the real sensor.
    p_drop = DROPOUT + 0.3 * (cos_inc < 0.08) + 0.1 * (rng_true > 80)
    ok &= rng.random(ok.size) >= p_drop
    idx = np.nonzero(ok)[0]  # ring-major order: top beam first, azimuth increasing
    measured = rng_true[idx] + rng.normal(0.0, RANGE_NOISE, idx.size)
    local = directions.reshape(-1, 3)[idx] * measured[:, None]
    refl = mesh.reflectance[prim[idx].astype(np.int64)] * (0.35 + 0.65 * cos_inc[idx]) + rng.normal(0, 0.03, idx.size)
    refl = np.round(np.clip(refl, 0.0, 0.99), 2)
    col = idx % n_cols
    origin_pts = T[col, :3, 3]
    world = origin_pts + d_flat[idx] * rng_true[idx, None]
    world_measured = origin_pts + d_flat[idx] * measured[:, None]
    scan = np.concatenate([local, refl[:, None]], 1).astype(np.float32)
    return Sweep(scan=scan, world=world, world_measured=world_measured, time=t_col[col])
