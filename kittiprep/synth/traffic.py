"""Moving vehicles: cars that drive with the ego car (ahead or behind) and cars that come towards it.

Each is a rigid car (:func:`kittiprep.synth.scene.car_parts`) following the road at a fixed lateral
offset, its pose known at any time: the LiDAR sees it where it is when the column fires (skewed by
its own motion, which no ego-motion deskew removes), the cameras where it is at the exposure. Rays
are cast in each vehicle's own frame (a rigid transform keeps the ray parameter), so one small
ray-casting scene per vehicle serves every time.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import open3d as o3d

from kittiprep.synth.raycast import cast
from kittiprep.synth.scene import CAR_COLORS, RoadPath, SceneMesh, _Builder, car_parts

ONCOMING_LATERAL = 4.1  # m left of the ego lane centre: the middle of the opposite lane
LEADING, FOLLOWING, ONCOMING = "leading", "following", "oncoming"
MAX_DISTANCE = 200.0  # m: a camera does not look for cars farther away (they are a few pixels)


@dataclass(frozen=True)
class Vehicle:
    """One moving car, ``lateral`` m left of the ego lane centre. Oncoming: arc length ``s0`` at t = 0
    and ``speed`` (m/s, against the road). Leading/following: arc-length offset from the ego car
    ``gap + gap_amp * sin(2 pi t / gap_period + gap_phase)`` (negative behind)."""

    kind: str
    lateral: float
    length: float
    width: float
    paint: tuple[float, float, float]
    s0: float = 0.0
    speed: float = 0.0
    gap: float = 0.0
    gap_amp: float = 0.0
    gap_period: float = 1.0
    gap_phase: float = 0.0

    @property
    def radius(self) -> float:
        """Of a sphere about the local origin + 0.8 m up that holds the whole car."""
        return float(np.hypot(self.length / 2, self.width / 2) + 0.9)

    def mesh(self) -> SceneMesh:
        b = _Builder()
        for part in car_parts(self.length, self.width, self.paint):
            b.add(*part)
        return b.build()


def _arc_length(v: Vehicle, path: RoadPath, t: np.ndarray) -> np.ndarray:
    if v.kind == ONCOMING:
        return v.s0 - v.speed * t
    return path.ego_arc_length(t) + v.gap + v.gap_amp * np.sin(2 * np.pi * t / v.gap_period + v.gap_phase)


def place_vehicles(path: RoadPath, t_begin: float, t_end: float, rng: np.random.Generator) -> tuple[Vehicle, ...]:
    """Random traffic for the frames between ``t_begin`` and ``t_end`` (s)."""

    def car(kind: str, lateral: float, **motion) -> Vehicle:
        paint = tuple(float(c) for c in CAR_COLORS[rng.integers(len(CAR_COLORS))])
        return Vehicle(kind, lateral, rng.uniform(3.9, 4.9), rng.uniform(1.7, 1.9), paint, **motion)

    def follow(kind: str, sign: int, near: float, far: float) -> Vehicle:
        mean = rng.uniform(near, far)
        amp = min(rng.uniform(2.0, 8.0), mean - near + 2.0)
        lateral, period = rng.uniform(-0.25, 0.25), rng.uniform(12.0, 30.0)
        return car(kind, lateral, gap=sign * mean, gap_amp=amp, gap_period=period, gap_phase=rng.uniform(0, 2 * np.pi))

    vehicles = []
    if rng.random() < 0.85:
        vehicles.append(follow(LEADING, 1, 10.0, 30.0))
    if rng.random() < 0.5:
        vehicles.append(follow(FOLLOWING, -1, 10.0, 25.0))
    # Oncoming cars: one traffic flow (one speed, so no car ever runs into another), spaced
    # along the road so that over the frames they pass by.
    speed, duration = rng.uniform(8.0, 14.0), t_end - t_begin
    ego = path.ego_arc_length(np.array([t_begin, t_end]))
    s = ego[0] - 40.0 + rng.uniform(0.0, 30.0)  # arc length at t_begin
    while s - speed * duration < ego[1] + 120.0:
        if path.s_min + 5.0 < s - speed * duration and s < path.s_max - 5.0:
            lateral = ONCOMING_LATERAL + rng.uniform(-0.2, 0.2)
            vehicles.append(car(ONCOMING, lateral, s0=s + speed * t_begin, speed=speed))
        s += rng.uniform(30.0, 90.0)
    return tuple(vehicles)


@dataclass(frozen=True)
class VehicleHits:
    """Where N rays hit the moving vehicles: ray parameter ``t`` (inf: none), ``vehicle`` index (-1: none),
    triangle ``prim`` in its mesh, world unit ``normal`` (N, 3), hit point in the vehicle's frame ``local``."""

    t: np.ndarray
    vehicle: np.ndarray
    prim: np.ndarray
    normal: np.ndarray
    local: np.ndarray


@dataclass(frozen=True)
class Traffic:
    """The moving vehicles of one drive, with their poses and ray casting at any time."""

    vehicles: tuple[Vehicle, ...]
    path: RoadPath

    @cached_property
    def meshes(self) -> list[SceneMesh]:
        return [v.mesh() for v in self.vehicles]

    @cached_property
    def _scenes(self) -> list[o3d.t.geometry.RaycastingScene]:
        return [m.raycasting_scene() for m in self.meshes]

    def poses(self, k: int, times: np.ndarray) -> np.ndarray:
        """(N, 4, 4) ``T_world_vehicle`` of vehicle ``k`` at ``times`` (N,) s."""
        v = self.vehicles[k]
        times = np.atleast_1d(np.asarray(times, dtype=np.float64))
        xy, yaw = self.path.frames(_arc_length(v, self.path, times), v.lateral)
        if v.kind == ONCOMING:
            yaw = yaw + np.pi
        c, s = np.cos(yaw), np.sin(yaw)
        T = np.tile(np.eye(4), (len(times), 1, 1))
        T[:, 0, 0], T[:, 0, 1], T[:, 1, 0], T[:, 1, 1] = c, -s, s, c
        T[:, :2, 3] = xy
        return T

    def cast(self, origins: np.ndarray, directions: np.ndarray, times: np.ndarray | float) -> VehicleHits:
        """Rays ((N, 3) or (3,) ``origins``, (N, 3) world ``directions``: ``t`` in units of their length)
        against the vehicles, each ray at its own time ((N,) or scalar, s)."""
        n = len(directions)
        single_origin = np.ndim(origins) == 1
        origins = np.broadcast_to(np.asarray(origins, dtype=np.float64), (n, 3))
        no_hit = np.full(n, np.inf, np.float32), np.full(n, -1, np.int16), np.zeros(n, np.int64)
        out = VehicleHits(*no_hit, np.zeros((n, 3), np.float32), np.zeros((n, 3), np.float32))
        if n == 0 or not self.vehicles:
            return out
        if np.ndim(times) == 0:
            unique, inverse = np.atleast_1d(times), np.zeros(n, np.int64)
        else:
            unique, inverse = np.unique(times, return_inverse=True)
        inv_len = 1.0 / np.linalg.norm(directions, axis=1)
        for k, v in enumerate(self.vehicles):
            T = self.poses(k, unique)
            centre = T[:, :3, 3] + [0.0, 0.0, 0.8]
            if single_origin:  # one viewpoint (a camera): cull by the angle to the car
                rel = centre[0] - origins[0]
                dist2 = float(rel @ rel)
                if dist2 > (MAX_DISTANCE + v.radius) ** 2:
                    continue
                along = (directions @ rel.astype(directions.dtype)) * inv_len
                miss = dist2 - along**2
            else:
                rel = centre[inverse] - origins
                along = np.einsum("ij,ij->i", rel, directions) * inv_len
                miss = np.einsum("ij,ij->i", rel, rel) - along**2
            idx = np.nonzero((along > -v.radius) & (miss < v.radius**2))[0]
            if idx.size == 0:
                continue
            R, p = T[inverse[idx], :3, :3], T[inverse[idx], :3, 3]
            o_local = np.einsum("nji,nj->ni", R, origins[idx] - p)
            d_local = np.einsum("nji,nj->ni", R, directions[idx])
            hit = cast(self._scenes[k], o_local.astype(np.float32), d_local.astype(np.float32))
            t = hit["t_hit"]
            better = np.isfinite(t) & (t < out.t[idx])
            sel = idx[better]
            out.t[sel] = t[better]
            out.vehicle[sel] = k
            out.prim[sel] = hit["prim"][better]
            out.normal[sel] = np.einsum("nij,nj->ni", R[better], hit["normal"][better])
            out.local[sel] = o_local[better] + d_local[better] * t[better, None]
        return out
