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
        packets.append(
            OxtsPacket(
                lat=float(lat[i]),
                lon=float(lon[i]),
                alt=ALT0 + IMU_HEIGHT,
                roll=0.0,
                pitch=0.0,
                yaw=yaw,
                vn=float(v * np.sin(yaw)),
                ve=float(v * np.cos(yaw)),
                vf=float(v),
                vl=float(rng.normal(0, VEL_NOISE)),
                vu=float(rng.normal(0, VEL_NOISE)),
                ax=float(a_f),
                ay=float(a_l),
                az=9.81,
                af=float(a_f),
                al=float(a_l),
                au=9.81,
                wx=0.0,
                wy=0.0,
                wz=float(w),
                wf=0.0,
                wl=0.0,
                wu=float(w),
                pos_accuracy=0.03,
                vel_accuracy=0.013,
                navstat=4,
                numsats=11,
                posmode=6,
                velmode=6,
                orimode=6,
            )
        )
    return packets
