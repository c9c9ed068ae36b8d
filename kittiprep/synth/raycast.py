"""Ray casting into the synthetic world: the static scene and the moving vehicles at a time."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import open3d as o3d

if TYPE_CHECKING:
    from kittiprep.synth.scene import SceneMesh
    from kittiprep.synth.traffic import Traffic

INVALID = o3d.t.geometry.RaycastingScene.INVALID_ID
STATIC = -1  # ``Hits.vehicle`` of a hit on the static scene (or of no hit)
_CAST_KEYS = (("t_hit", "t_hit"), ("prim", "primitive_ids"), ("normal", "primitive_normals"))


def cast(scene: o3d.t.geometry.RaycastingScene, origins: np.ndarray, directions: np.ndarray) -> dict[str, np.ndarray]:
    """Cast rays into one open3d scene; ``t_hit`` is in units of the (unnormalised) direction length."""
    rays = np.empty((len(directions), 6), dtype=np.float32)
    rays[:, :3] = origins
    rays[:, 3:] = directions
    ans = scene.cast_rays(o3d.core.Tensor(rays))
    return {ours: ans[theirs].numpy() for ours, theirs in _CAST_KEYS}


@dataclass(frozen=True)
class Hits:
    """The nearest surface along each of N rays: ray parameter ``t`` (inf: sky), ``ok``; ``material``,
    ``color`` (N, 3), ``reflectance`` (0 where none); world unit ``normal`` (not turned to the viewer);
    ``texture_point``: the world point, or on a vehicle the point in its own frame (the paint moves
    with it); ``vehicle`` (N,) int16, ``STATIC`` (-1) off the vehicles."""

    t: np.ndarray
    ok: np.ndarray
    material: np.ndarray
    color: np.ndarray
    reflectance: np.ndarray
    normal: np.ndarray
    texture_point: np.ndarray
    vehicle: np.ndarray


class SceneCaster:
    """Casts rays into the static mesh and, at given times, into the moving vehicles."""

    def __init__(self, mesh: SceneMesh, traffic: Traffic | None) -> None:
        self.mesh = mesh
        self.traffic = traffic if traffic is not None and traffic.vehicles else None
        self.static = mesh.raycasting_scene()

    def cast(self, origins: np.ndarray, directions: np.ndarray, times: np.ndarray | float) -> Hits:
        """Nearest hit of each ray ((N, 3) or (3,) origins), cast at ``times`` ((N,) or scalar)."""
        n = len(directions)
        hit = cast(self.static, origins, directions)
        t = np.where(hit["prim"] != INVALID, hit["t_hit"], np.inf).astype(np.float32)
        prim = np.where(np.isfinite(t), hit["prim"], 0).astype(np.int64)
        m = self.mesh
        material, color, reflectance = m.material[prim], m.color[prim], m.reflectance[prim]
        normal = hit["normal"]
        texture_point = np.asarray(origins, dtype=np.float32) + directions * np.where(np.isfinite(t), t, 0)[:, None]
        vehicle = np.full(n, STATIC, dtype=np.int16)
        if self.traffic is not None:
            vh = self.traffic.cast(origins, directions, times)
            nearer = np.nonzero(vh.t < t)[0]
            if nearer.size:
                k, vp = vh.vehicle[nearer], vh.prim[nearer]
                for j in np.unique(k):
                    sel, vm = k == j, self.traffic.meshes[j]
                    for ours, theirs in ((material, vm.material), (color, vm.color), (reflectance, vm.reflectance)):
                        ours[nearer[sel]] = theirs[vp[sel]]
                t[nearer] = vh.t[nearer]
                normal[nearer] = vh.normal[nearer]
                # Offset per car to decorrelate the cars' textures.
                texture_point[nearer] = vh.local[nearer] + 1000.0 * (vh.vehicle[nearer, None] + 1)
                vehicle[nearer] = vh.vehicle[nearer]
        ok = np.isfinite(t)
        material = np.where(ok, material, 0).astype(np.uint8)
        return Hits(t, ok, material, color, reflectance, normal, texture_point, vehicle)
