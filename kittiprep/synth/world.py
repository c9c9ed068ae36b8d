"""Everything that defines one synthetic drive, rebuilt identically from its seed."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from kittiprep.calibration import Calibration, calibration_from_files_content, invert_rigid
from kittiprep.io.calib_files import format_calib_text, parse_calib_text
from kittiprep.synth import kitti_calib
from kittiprep.synth.lidar import Hdl64
from kittiprep.synth.raycast import SceneCaster
from kittiprep.synth.scene import RoadPath, SceneMesh, build_scene
from kittiprep.synth.textures import make_noise_tile
from kittiprep.synth.timeline import Timeline, make_timeline
from kittiprep.synth.traffic import Traffic, place_vehicles
from kittiprep.synth.trajectory import Trajectory, make_trajectory

MARGIN = 15.0  # s of trajectory before the first and after the last frame


def builtin_calibration(date: str = kitti_calib.DEFAULT_DATE) -> Calibration:
    """The calibration of KITTI's recording day ``date`` (see :mod:`kittiprep.synth.kitti_calib`)
    as a :class:`Calibration`, exactly as :func:`kittiprep.calibration.load_calibration` reads
    the files :func:`~kittiprep.synth.kitti_calib.write_kitti_calibration` writes."""
    files = (parse_calib_text(format_calib_text(e)) for e in kitti_calib.calib_entries(date).values())
    return calibration_from_files_content(*files)


@dataclass(frozen=True)
class World:
    """Seeded world: timing, trajectory, scene, traffic, sensor and lighting, on the rig of recording day ``date``."""

    seed: int
    frames: int
    moving_vehicles: bool = True
    date: str = kitti_calib.DEFAULT_DATE

    @cached_property
    def _rng_streams(self) -> dict[str, np.random.Generator]:
        names = ("time", "traj", "scene", "lidar", "light", "tex", "traffic")
        return {name: np.random.default_rng([self.seed, k]) for k, name in enumerate(names)}

    @cached_property
    def calib(self) -> Calibration:
        return builtin_calibration(self.date)

    @cached_property
    def timeline(self) -> Timeline:
        return make_timeline(self.frames, self._rng_streams["time"], self.date)

    @cached_property
    def trajectory(self) -> Trajectory:
        tl, rng = self.timeline, self._rng_streams["traj"]
        return make_trajectory(rng, float(tl.velo_start[0]) - MARGIN, float(tl.velo_end[-1]) + MARGIN)

    @cached_property
    def mesh(self) -> SceneMesh:
        return build_scene(self.trajectory, self._rng_streams["scene"])

    @cached_property
    def traffic(self) -> Traffic:
        """The moving vehicles (none when ``moving_vehicles`` is off)."""
        path, tl = RoadPath(self.trajectory), self.timeline
        vehicles = place_vehicles(path, float(tl.velo_start[0]), float(tl.velo_end[-1]), self._rng_streams["traffic"])
        return Traffic(vehicles if self.moving_vehicles else (), path)

    @cached_property
    def caster(self) -> SceneCaster:
        return SceneCaster(self.mesh, self.traffic)

    @cached_property
    def lidar(self) -> Hdl64:
        return Hdl64.kitti_like(self._rng_streams["lidar"])

    @cached_property
    def sun(self) -> np.ndarray:
        rng = self._rng_streams["light"]
        el, az = rng.uniform(np.radians(30), np.radians(60)), rng.uniform(-np.pi, np.pi)
        return np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])

    @cached_property
    def tile(self) -> np.ndarray:
        return make_noise_tile(self._rng_streams["tex"])

    def T_world_velo(self, times: np.ndarray) -> np.ndarray:
        """(N, 4, 4) Velodyne poses at relative ``times``."""
        return self.trajectory.T_world_imu(times) @ invert_rigid(self.calib.T_velo_imu)
