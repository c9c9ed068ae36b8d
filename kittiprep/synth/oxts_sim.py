"""OXTS packets of the synthetic drive, consistent with pykitti's Mercator poses."""

from __future__ import annotations

import numpy as np

from kittiprep.io.oxts import OxtsPacket

EARTH_RADIUS = 6378137.0
LAT0, LON0, ALT0 = 49.011, 8.423, 112.0  # Karlsruhe, where KITTI was recorded
VEL_NOISE = 0.02  # m/s
RATE_NOISE = 0.001  # rad/s


def world_to_latlon(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Inverse of pykitti's Mercator projection (scale from LAT0), x east / y north in metres."""
    scale = np.cos(np.radians(LAT0))
    mx0 = scale * np.radians(LON0) * EARTH_RADIUS
    my0 = scale * EARTH_RADIUS * np.log(np.tan(np.radians(90 + LAT0) / 2))
    lon = np.degrees((mx0 + x) / (scale * EARTH_RADIUS))
    lat = np.degrees(2 * np.arctan(np.exp((my0 + y) / (scale * EARTH_RADIUS)))) - 90
    return lat, lon


def oxts_packets(world, rng: np.random.Generator) -> list[OxtsPacket]:
    """One packet per frame at the OXTS timestamps, with small sensor noise on rates."""
    from kittiprep.synth.trajectory import IMU_HEIGHT

    s = world.trajectory.sample(world.timeline.oxts)
    lat, lon = world_to_latlon(s["x"], s["y"])
    packets = []
    for i in range(len(lat)):
        v = s["speed"][i] + rng.normal(0, VEL_NOISE)
        w = s["yaw_rate"][i] + rng.normal(0, RATE_NOISE)
        yaw = float(np.arctan2(np.sin(s["yaw"][i]), np.cos(s["yaw"][i])))
        a_f, a_l = s["accel"][i], v * w
        pose = (float(lat[i]), float(lon[i]), ALT0 + IMU_HEIGHT, 0.0, 0.0, yaw)  # lat lon alt roll pitch yaw
        vl, vu = float(rng.normal(0, VEL_NOISE)), float(rng.normal(0, VEL_NOISE))
        velocity = (float(v * np.sin(yaw)), float(v * np.cos(yaw)), float(v), vl, vu)  # vn ve vf vl vu
        accel = (float(a_f), float(a_l), 9.81) * 2  # ax ay az af al au
        rates = (0.0, 0.0, float(w)) * 2  # wx wy wz wf wl wu
        packets.append(OxtsPacket(*pose, *velocity, *accel, *rates, 0.03, 0.013, 4, 11, 6, 6, 6))
    return packets
