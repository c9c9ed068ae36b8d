"""OXTS GPS/IMU packets: one text line of 30 values per frame (``oxts/data/%010d.txt``)."""

from __future__ import annotations

from dataclasses import astuple, dataclass
from pathlib import Path

from kitbase.errors import KittiFormatError
from kittiprep.io.text import read_text

DATAFORMAT = """\
lat:   latitude of the oxts-unit (deg)
lon:   longitude of the oxts-unit (deg)
alt:   altitude of the oxts-unit (m)
roll:  roll angle (rad),    0 = level, positive = left side up,      range: -pi   .. +pi
pitch: pitch angle (rad),   0 = level, positive = front down,        range: -pi/2 .. +pi/2
yaw:   heading (rad),       0 = east,  positive = counter clockwise, range: -pi   .. +pi
vn:    velocity towards north (m/s)
ve:    velocity towards east (m/s)
vf:    forward velocity, i.e. parallel to earth-surface (m/s)
vl:    leftward velocity, i.e. parallel to earth-surface (m/s)
vu:    upward velocity, i.e. perpendicular to earth-surface (m/s)
ax:    acceleration in x, i.e. in direction of vehicle front (m/s^2)
ay:    acceleration in y, i.e. in direction of vehicle left (m/s^2)
ay:    acceleration in z, i.e. in direction of vehicle top (m/s^2)
af:    forward acceleration (m/s^2)
al:    leftward acceleration (m/s^2)
au:    upward acceleration (m/s^2)
wx:    angular rate around x (rad/s)
wy:    angular rate around y (rad/s)
wz:    angular rate around z (rad/s)
wf:    angular rate around forward axis (rad/s)
wl:    angular rate around leftward axis (rad/s)
wu:    angular rate around upward axis (rad/s)
pos_accuracy:  velocity accuracy (north/east in m)
vel_accuracy:  velocity accuracy (north/east in m/s)
navstat:       navigation status (see navstat_to_string)
numsats:       number of satellites tracked by primary GPS receiver
posmode:       position mode of primary GPS receiver (see gps_mode_to_string)
velmode:       velocity mode of primary GPS receiver (see gps_mode_to_string)
orimode:       orientation mode of primary GPS receiver (see gps_mode_to_string)
"""

N_FLOATS = 25
# The packet's values, named as in DATAFORMAT but the third acceleration, which KITTI's file misnames "ay".
FIELD_NAMES = tuple("az" if i == 13 else line.split(":")[0] for i, line in enumerate(DATAFORMAT.splitlines()))


@dataclass(frozen=True)
class OxtsPacket:
    """One OXTS packet: the :data:`FIELD_NAMES`, the first :data:`N_FLOATS` floats, the others integers."""

    __annotations__ = {name: float if i < N_FLOATS else int for i, name in enumerate(FIELD_NAMES)}


def parse_oxts_line(line: str, path: str | Path = "<string>") -> OxtsPacket:
    """Parse one packet line (25 floats then 5 integers)."""
    parts = line.split()
    if len(parts) != len(FIELD_NAMES):
        raise KittiFormatError(path, f"expected {len(FIELD_NAMES)} OXTS values, got {len(parts)}")
    try:
        floats = [float(v) for v in parts[:N_FLOATS]]
        ints = [int(float(v)) for v in parts[N_FLOATS:]]
    except ValueError as exc:
        raise KittiFormatError(path, f"OXTS value is not a number ({exc})") from None
    return OxtsPacket(*floats, *ints)


def read_oxts(path: str | Path) -> OxtsPacket:
    path = Path(path)
    if not path.is_file():
        raise KittiFormatError(path, "OXTS packet is missing")
    return parse_oxts_line(read_text(path), path)


def format_oxts(packet: OxtsPacket) -> str:
    """A packet as KITTI writes it (full float precision, space separated)."""
    values = astuple(packet)
    text = [repr(float(v)) for v in values[:N_FLOATS]] + [str(int(v)) for v in values[N_FLOATS:]]
    return " ".join(text) + "\n"


def write_oxts(path: str | Path, packet: OxtsPacket) -> None:
    Path(path).write_text(format_oxts(packet))
