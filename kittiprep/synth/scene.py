"""Procedural street scene along the ego trajectory, as one triangle mesh.

Every triangle carries a material, a base colour and a LiDAR reflectance. The scene holds what
makes real data hard: thin poles, parked cars, trees and building edges close to the road
(camera-LiDAR parallax occlusions), tall facades and far structure above the LiDAR's +2 degree
field of view, open sky.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np
import open3d as o3d

from kittiprep.geometry.scan_mesh import raycasting_scene
from kittiprep.synth.trajectory import Trajectory

MATERIALS = "SKY ROAD SIDEWALK MARKING BUILDING CAR GLASS POLE TRUNK FOLIAGE FAR GRASS SIGN"
Material = IntEnum("Material", MATERIALS, start=0)  # coded 0..12 in a mesh's uint8 ``material``


# Lateral layout relative to the ego lane centre (left positive), metres.
ROAD_RIGHT, ROAD_LEFT = -5.0, 8.5
WALK_RIGHT, WALK_LEFT = -9.0, 12.5
KERB_HEIGHT = 0.12


@dataclass(frozen=True)
class SceneMesh:
    """Triangle soup: (V, 3) float32 world ``vertices``, (F, 3) uint32 ``triangles``, per triangle
    (F,) uint8 :class:`Material`, (F, 3) float32 linear RGB ``color`` and (F,) ``reflectance`` in [0, 1]."""

    vertices: np.ndarray
    triangles: np.ndarray
    material: np.ndarray
    color: np.ndarray
    reflectance: np.ndarray

    def raycasting_scene(self) -> o3d.t.geometry.RaycastingScene:
        return raycasting_scene(self.vertices, self.triangles)


class _Builder:
    """Collects parts (vertices, triangles, material, colour, reflectance) into one :class:`SceneMesh`."""

    def __init__(self) -> None:
        self.v: list[np.ndarray] = []
        self.f: list[np.ndarray] = []
        self.attrs: list[tuple[int, int, tuple[float, float, float], float]] = []
        self.n_vertices = 0

    def add(self, vertices: np.ndarray, triangles: np.ndarray, material: Material, color, reflectance: float) -> None:
        self.v.append(np.asarray(vertices, dtype=np.float64))
        self.f.append(np.asarray(triangles, dtype=np.int64) + self.n_vertices)
        self.attrs.append((len(triangles), int(material), tuple(float(c) for c in color), float(reflectance)))
        self.n_vertices += len(vertices)

    def build(self) -> SceneMesh:
        counts = np.array([a[0] for a in self.attrs])
        return SceneMesh(
            vertices=np.concatenate(self.v).astype(np.float32),
            triangles=np.concatenate(self.f).astype(np.uint32),
            material=np.repeat([a[1] for a in self.attrs], counts).astype(np.uint8),
            color=np.repeat(np.array([a[2] for a in self.attrs]), counts, axis=0).astype(np.float32),
            reflectance=np.repeat([a[3] for a in self.attrs], counts).astype(np.float32),
        )


_BOX_FACES = np.reshape(
    [0, 2, 1, 0, 3, 2, 4, 5, 6, 4, 6, 7, 0, 1, 5, 0, 5, 4, 1, 2, 6, 1, 6, 5, 2, 3, 7, 2, 7, 6, 3, 0, 4, 3, 4, 7],
    (12, 3),
)


def _yaw_matrix(yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def _strip_faces(n: int) -> np.ndarray:
    """Triangles joining two rows of ``n`` vertices (row 1 stored after row 0)."""
    i = np.arange(n - 1)
    return np.concatenate([np.stack([i, i + 1, i + n + 1], 1), np.stack([i, i + n + 1, i + n], 1)])


def box(center: np.ndarray, size: tuple[float, float, float], yaw: float) -> tuple[np.ndarray, np.ndarray]:
    """Box with its base centred at ``center`` (3,), ``size`` (forward, left, up), rotated by ``yaw``."""
    L, W, H = size
    x = np.array([-L, L, L, -L]) / 2
    y = np.array([-W, -W, W, W]) / 2
    corners = np.concatenate([np.stack([x, y, np.zeros(4)], 1), np.stack([x, y, np.full(4, H)], 1)])
    return corners @ _yaw_matrix(yaw).T + center, _BOX_FACES


def cylinder(base: np.ndarray, radius: float, height: float, sides: int = 12) -> tuple[np.ndarray, np.ndarray]:
    """Closed prism approximating a vertical cylinder standing on ``base``."""
    ang = np.arange(sides) * 2 * np.pi / sides
    ring = np.stack([radius * np.cos(ang), radius * np.sin(ang), np.zeros(sides)], 1)
    verts = np.concatenate([ring, ring + [0, 0, height], [[0, 0, 0], [0, 0, height]]]) + base
    i = np.arange(sides)
    j = (i + 1) % sides
    side = np.concatenate([np.stack([i, j, j + sides], 1), np.stack([i, j + sides, i + sides], 1)])
    bottom, top = np.full(sides, 2 * sides), np.full(sides, 2 * sides + 1)
    caps = np.concatenate([np.stack([bottom, j, i], 1), np.stack([top, i + sides, j + sides], 1)])
    return verts, np.concatenate([side, caps])


_SPHERE = o3d.geometry.TriangleMesh.create_sphere(radius=1.0, resolution=8)
_SPHERE_V = np.asarray(_SPHERE.vertices)
_SPHERE_F = np.asarray(_SPHERE.triangles)


def blob(center: np.ndarray, radius: float, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Irregular sphere (a tree crown): unit sphere with smooth radial bumps."""
    k = rng.normal(size=(3, 3))
    bumps = 1.0 + 0.18 * np.sin(_SPHERE_V @ k).sum(1) / 3
    return _SPHERE_V * (radius * bumps)[:, None] * [1, 1, 0.85] + center, _SPHERE_F


class RoadPath:
    """Arc-length parametrisation of the ego trajectory, for placing (and moving) objects along the road."""

    def __init__(self, traj: Trajectory) -> None:
        s = traj.arc_length()
        keep = np.concatenate([[True], np.diff(s) > 1e-6])
        self.s, self.x, self.y, self.yaw = s[keep], traj.x[keep], traj.y[keep], traj.yaw[keep]
        self.t = traj.t[keep]
        self.s_min, self.s_max = float(self.s[0]), float(self.s[-1])

    def frames(self, s: np.ndarray, lateral: float | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(xy (N, 2), yaw (N,))``: road frames at arc lengths ``s``, ``lateral`` m left of the ego lane."""
        x, y, yaw = (np.interp(s, self.s, a) for a in (self.x, self.y, self.yaw))
        return np.stack([x - lateral * np.sin(yaw), y + lateral * np.cos(yaw)], -1), yaw

    def at(self, s: float, lateral: float, z: float = 0.0) -> tuple[np.ndarray, float]:
        xy, yaw = self.frames(np.array([s]), lateral)
        return np.array([xy[0, 0], xy[0, 1], z]), float(yaw[0])

    def ego_arc_length(self, t: np.ndarray) -> np.ndarray:
        """(N,) arc length the ego car has reached at times ``t`` (s)."""
        return np.interp(t, self.t, self.s)


FACADE_COLORS = np.array(
    [[0.72, 0.62, 0.48], [0.55, 0.25, 0.18], [0.6, 0.6, 0.6], [0.85, 0.82, 0.75], [0.75, 0.65, 0.35], [0.45, 0.5, 0.55]]
)
CAR_COLORS = np.array(
    [[0.7, 0.05, 0.05], [0.05, 0.1, 0.5], [0.85, 0.85, 0.85], [0.1, 0.1, 0.1], [0.5, 0.5, 0.52]]
    + [[0.1, 0.35, 0.15], [0.8, 0.6, 0.1]]
)


def _ground(b: _Builder, path: RoadPath, step: float = 1.0) -> None:
    s = np.arange(path.s_min, path.s_max, step)
    lat = np.array([-60.0, WALK_RIGHT, ROAD_RIGHT, ROAD_RIGHT, ROAD_LEFT, ROAD_LEFT, WALK_LEFT, 60.0])
    z = np.array([KERB_HEIGHT] * 3 + [0.0, 0.0] + [KERB_HEIGHT] * 3)
    mats = [Material.GRASS, *[Material.SIDEWALK] * 2, Material.ROAD, *[Material.SIDEWALK] * 2, Material.GRASS]
    colors = {Material.GRASS: (0.25, 0.4, 0.15), Material.SIDEWALK: (0.62, 0.6, 0.57), Material.ROAD: (0.3, 0.3, 0.31)}
    refl = {Material.GRASS: 0.3, Material.SIDEWALK: 0.35, Material.ROAD: 0.25}
    pts = np.array([[path.at(si, li, zi)[0] for li, zi in zip(lat, z)] for si in s])  # (S, L, 3)
    for k, mat in enumerate(mats):
        b.add(np.concatenate([pts[:, k], pts[:, k + 1]]), _strip_faces(len(s)), mat, colors[mat], refl[mat])
    # A wide plane under everything so that no ray escapes below the horizon.
    corners = np.array([[-5000, -5000], [5000, -5000], [5000, 5000], [-5000, 5000]]) + [path.x.mean(), path.y.mean()]
    big = np.column_stack([corners, np.full(4, -0.05)])
    b.add(big, np.array([[0, 1, 2], [0, 2, 3]]), Material.GRASS, colors[Material.GRASS], 0.3)


def _markings(b: _Builder, path: RoadPath) -> None:
    def strip(s0: float, s1: float, lateral: float, width: float) -> None:
        s = np.linspace(s0, s1, max(2, int((s1 - s0) / 1.0) + 1))
        left = np.array([path.at(si, lateral + width / 2, 0.004)[0] for si in s])
        right = np.array([path.at(si, lateral - width / 2, 0.004)[0] for si in s])
        b.add(np.concatenate([right, left]), _strip_faces(len(s)), Material.MARKING, (0.9, 0.9, 0.88), 0.8)

    for lateral in (-3.0, 6.5):
        strip(path.s_min, path.s_max, lateral, 0.15)
    for s0 in np.arange(path.s_min, path.s_max - 3.0, 9.0):
        strip(s0, s0 + 3.0, 1.75, 0.12)


def _buildings(b: _Builder, path: RoadPath, rng: np.random.Generator) -> None:
    for side, front in ((-1, -WALK_RIGHT), (1, WALK_LEFT)):
        s = path.s_min
        while s < path.s_max:
            s += rng.uniform(4, 14) if rng.random() < 0.3 else rng.uniform(0.0, 1.5)
            length, depth, height = rng.uniform(8, 24), rng.uniform(8, 15), rng.uniform(6, 24)
            lateral = side * (front + rng.uniform(0, 3) + depth / 2)
            center, yaw = path.at(s + length / 2, lateral, 0.0)
            color = np.clip(FACADE_COLORS[rng.integers(len(FACADE_COLORS))] * rng.uniform(0.85, 1.1), 0, 1)
            b.add(*box(center, (length, depth, height), yaw), Material.BUILDING, color, rng.uniform(0.2, 0.5))
            s += length


def _street_furniture(b: _Builder, path: RoadPath, rng: np.random.Generator) -> None:
    right = (ROAD_RIGHT - 0.6, WALK_RIGHT + 1.8, ROAD_RIGHT + 1.0)  # pole, tree and parked car lateral offsets
    left = (ROAD_LEFT + 0.6, WALK_LEFT - 1.8, ROAD_LEFT - 1.0)
    for pole_lat, tree_lat, car_lat in (right, left):
        s = path.s_min + rng.uniform(0, 10)
        while s < path.s_max:  # poles, some carrying a sign
            base, yaw = path.at(s, pole_lat, KERB_HEIGHT)
            r, h = rng.uniform(0.06, 0.15), rng.uniform(3.5, 8.0)
            b.add(*cylinder(base, r, h), Material.POLE, (0.45, 0.46, 0.48), 0.6)
            if rng.random() < 0.4:
                color = rng.choice([(0.8, 0.1, 0.1), (0.1, 0.2, 0.7), (0.9, 0.8, 0.1)])
                b.add(*box(base + [0, 0, 2.0], (0.06, 0.7, 0.7), yaw), Material.SIGN, color, 0.95)
            s += rng.uniform(10, 28)
        s = path.s_min + rng.uniform(0, 8)
        while s < path.s_max:  # trees
            if rng.random() < 0.6:
                base, _ = path.at(s, tree_lat + rng.uniform(-0.5, 0.5), KERB_HEIGHT)
                trunk_h, crown = rng.uniform(2.0, 3.5), rng.uniform(1.2, 2.6)
                trunk = cylinder(base, rng.uniform(0.12, 0.25), trunk_h + crown * 0.5, sides=10)
                b.add(*trunk, Material.TRUNK, (0.3, 0.2, 0.12), 0.4)
                green = np.clip(np.array([0.15, 0.35, 0.1]) * rng.uniform(0.7, 1.3), 0, 1)
                b.add(*blob(base + [0, 0, trunk_h + crown * 0.6], crown, rng), Material.FOLIAGE, green, 0.45)
            s += rng.uniform(7, 18)
        s = path.s_min
        while s < path.s_max:  # parked cars
            s += rng.uniform(5.5, 8.0)
            if rng.random() < 0.45:
                length, width = rng.uniform(3.8, 4.8), rng.uniform(1.7, 1.9)
                base, yaw = path.at(s, car_lat + rng.uniform(-0.3, 0.3), 0.0)
                yaw += rng.normal(0, 0.03)
                paint = CAR_COLORS[rng.integers(len(CAR_COLORS))]
                R = _yaw_matrix(yaw)
                for verts, faces, material, color, refl in car_parts(length, width, paint):
                    b.add(verts @ R.T + base, faces, material, color, refl)


def car_parts(length: float, width: float, paint) -> list[tuple[np.ndarray, np.ndarray, Material, tuple, float]]:
    """``[(vertices, triangles, material, colour, reflectance)]`` of a car in its own frame (x forward,
    y left, z up, origin on the ground under its centre): body, glass cabin and four wheels (so the
    gap under the body is not empty)."""
    cabin = box(np.array([0.0, 0.0, 1.05]), (length * 0.55, width * 0.92, 0.5), 0.0)
    parts = [
        (*box(np.array([0.0, 0.0, 0.3]), (length, width, 0.75), 0.0), Material.CAR, tuple(paint), 0.7),
        (*cabin, Material.GLASS, (0.08, 0.1, 0.12), 0.15),
    ]
    for dx in (-0.32, 0.32):
        for dy in (-0.42, 0.42):
            wheel = box(np.array([dx * length, dy * width, 0.0]), (0.6, 0.2, 0.6), 0.0)
            parts.append((*wheel, Material.TRUNK, (0.05, 0.05, 0.05), 0.1))
    return parts


def _far_structure(b: _Builder, path: RoadPath, rng: np.random.Generator) -> None:
    """Large blocks 60-180 m away: visible to the cameras, beyond the LiDAR's reach or above its view."""
    s = path.s_min
    while s < path.s_max:
        for side in (-1, 1):
            center, yaw = path.at(s, side * rng.uniform(60, 180), 0.0)
            size = (rng.uniform(20, 50), rng.uniform(15, 40), rng.uniform(15, 55))
            b.add(*box(center, size, yaw + rng.normal(0, 0.3)), Material.FAR, rng.uniform(0.4, 0.7, 3), 0.3)
        s += rng.uniform(25, 50)


def build_scene(traj: Trajectory, rng: np.random.Generator) -> SceneMesh:
    """Build the whole scene along ``traj`` (deterministic for a given ``rng`` state)."""
    path = RoadPath(traj)
    b = _Builder()
    _ground(b, path)
    _markings(b, path)
    _buildings(b, path, rng)
    _street_furniture(b, path, rng)
    _far_structure(b, path, rng)
    return b.build()
