"""The calibration of the KITTI rig on each of the five recording days of the raw release.

The synthetic rig is the real rig of the chosen day, so what is computed on a synthetic drive
transfers to that day's real drives. Which values are KITTI's (also in bench/results/synth.md):
``2011_09_26``: every value of the three files (checked against ``../shared/kitti_sample``).
The other days: ``S_rect_0X``, ``P_rect_00``, ``P_rect_02``, ``R_rect_00`` and
``calib_velo_to_cam.txt``; ``P_rect_01`` and ``P_rect_03`` for 09_28, 09_30 and 10_03 (the
object and odometry benchmarks' ``P1``/``P3``); for 09_29 only ``P_rect_03``'s x offset, its y and
z offsets being the four known days' mean and ``P_rect_01``'s offset -fx * 0.53715 (their
baseline); ``K_02``, ``D_02``, ``R_rect_02`` of 09_30 and 10_03 and ``R_rect_02`` of 09_29.
Everything else is 09_26's, a stand-in (``calib_imu_to_velo.txt`` is published for 09_28 and
identical). No stage reads the unrectified entries; they are written so the files have every key.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from kittiprep.io.calib_files import TEXT_KEYS, write_calib_file
from kittiprep.io.layout import CALIB_CAM_TO_CAM, CALIB_IMU_TO_VELO, CALIB_VELO_TO_CAM

DEFAULT_DATE = "2011_09_26"
Entries = dict[str, str | list[float]]


def _entries(text: str) -> Entries:
    """KITTI's ``key: v1 v2 ...`` lines, in order (``%e`` writes each number back the same)."""
    pairs = (line.split(": ", 1) for line in text.strip().splitlines())
    return {k: v if k in TEXT_KEYS else [float(x) for x in v.split()] for k, v in pairs}


# 2011_09_26, every entry as published.
_CAM_TO_CAM_0926 = _entries(
    """
calib_time: 09-Jan-2012 13:57:47
corner_dist: 0.0995
S_00: 1392 512
K_00: 984.2439 0 690 0 980.8141 233.1966 0 0 1
D_00: -0.3728755 0.2037299 0.002219027 0.001383707 -0.07233722
R_00: 1 0 0 0 1 0 0 0 1
T_00: 2.573699e-16 -1.059758e-16 1.61487e-16
S_rect_00: 1242 375
R_rect_00: 0.9999239 0.00983776 -0.007445048 -0.009869795 0.9999421 -0.004278459 0.007402527 0.004351614 0.9999631
P_rect_00: 721.5377 0 609.5593 0 0 721.5377 172.854 0 0 0 1 0
S_01: 1392 512
K_01: 989.5267 0 702 0 987.8386 245.559 0 0 1
D_01: -0.3644661 0.1790019 0.001148107 -0.0006298563 -0.05314062
R_01: 0.9993513 0.01860866 -0.03083487 -0.01887662 0.9997863 -0.008421873 0.03067156 0.008998467 0.999489
T_01: -0.537 0.004822061 -0.01252488
S_rect_01: 1242 375
R_rect_01: 0.9996878 -0.008976826 0.02331651 0.008876121 0.9999508 0.004418952 -0.02335503 -0.004210612 0.9997184
P_rect_01: 721.5377 0 609.5593 -387.5744 0 721.5377 172.854 0 0 0 1 0
S_02: 1392 512
K_02: 959.791 0 696.0217 0 956.9251 224.1806 0 0 1
D_02: -0.3691481 0.1968681 0.001353473 0.0005677587 -0.06770705
R_02: 0.9999758 -0.005267463 -0.004552439 0.005251945 0.9999804 -0.003413835 0.004570332 0.003389843 0.9999838
T_02: 0.05956621 0.0002900141 0.002577209
S_rect_02: 1242 375
R_rect_02: 0.9998817 0.01511453 -0.002841595 -0.01511724 0.9998853 -0.000933851 0.002827154 0.0009766976 0.9999955
P_rect_02: 721.5377 0 609.5593 44.85728 0 721.5377 172.854 0.2163791 0 0 1 0.002745884
S_03: 1392 512
K_03: 903.7596 0 695.7519 0 901.9653 224.2509 0 0 1
D_03: -0.3639558 0.1788651 0.0006029694 -0.0003922424 -0.0538246
R_03: 0.9995599 0.01699522 -0.02431313 -0.01704422 0.9998531 -0.001809756 0.0242788 0.002223358 0.9997028
T_03: -0.473105 0.00555147 -0.005250882
S_rect_03: 1242 375
R_rect_03: 0.9998321 -0.007193136 0.01685599 0.007232804 0.9999712 -0.002293585 -0.01683901 0.002415116 0.9998553
P_rect_03: 721.5377 0 609.5593 -339.5242 0 721.5377 172.854 2.199936 0 0 1 0.002729905
"""
)
_VELO_TO_CAM_TIME = "15-Mar-2012 11:37:16"
_IMU_TO_VELO = _entries(
    """
calib_time: 25-May-2012 16:47:16
R: 0.9999976 0.0007553071 -0.002035826 -0.0007854027 0.9998898 -0.01482298 0.002024406 0.01482454 0.9998881
T: -0.8086759 0.3195559 -0.7997231
"""
)


@dataclass(frozen=True)
class DayCalibration:
    """One recording day: ``cam``, its ``calib_cam_to_cam.txt`` values that differ from 09_26's
    (``S_rect_00`` standing for the four ``S_rect_0X``); ``velo``, its ``calib_velo_to_cam.txt``
    R and T; ``stand_ins``, the keys (and ``imu_to_velo``) whose values are not the day's published ones."""

    cam: Entries
    velo: Entries
    stand_ins: tuple[str, ...] = ()

    @property
    def size(self) -> tuple[int, int]:
        """Rectified ``(width, height)``."""
        w, h = self.cam.get("S_rect_00", _CAM_TO_CAM_0926["S_rect_00"])
        return int(w), int(h)

    @property
    def fx(self) -> float:
        return self.cam.get("P_rect_00", _CAM_TO_CAM_0926["P_rect_00"])[0]


def _day(text: str, stand_ins: tuple[str, ...] = ()) -> DayCalibration:
    """``text``: the day's cam_to_cam entries, then velo_to_cam's ``R:`` and ``T:``."""
    cam = _entries(text)
    return DayCalibration(cam, {"R": cam.pop("R"), "T": cam.pop("T")}, stand_ins)


def _stand_ins(*published: str) -> tuple[str, ...]:
    """09_26's unrectified entries and ``calib_time``, less those ``published`` for the day."""
    skip = ("corner_dist", "S_rect", "P_rect", "R_rect_00", *published)
    return tuple(k for k in _CAM_TO_CAM_0926 if not k.startswith(skip))


DAYS: dict[str, DayCalibration] = {
    "2011_09_26": _day(
        """
R: 0.007533745 -0.9999714 -0.000616602 0.01480249 0.0007280733 -0.9998902 0.9998621 0.00752379 0.01480755
T: -0.004069766 -0.07631618 -0.2717806
"""
    ),
    "2011_09_28": _day(
        """
S_rect_00: 1224 370
P_rect_00: 707.0493 0 604.0814 0 0 707.0493 180.5066 0 0 0 1 0
P_rect_01: 707.0493 0 604.0814 -379.7842 0 707.0493 180.5066 0 0 0 1 0
P_rect_02: 707.0493 0 604.0814 45.75831 0 707.0493 180.5066 -0.3454157 0 0 1 0.004981016
P_rect_03: 707.0493 0 604.0814 -334.1081 0 707.0493 180.5066 2.33066 0 0 1 0.003201153
R_rect_00: 0.9999128 0.01009263 -0.008511932 -0.01012729 0.9999406 -0.004037671 0.008470675 0.004123522 0.9999556
R: 0.006927964 -0.9999722 -0.002757829 -0.001162982 0.002749836 -0.9999955 0.9999753 0.006931141 -0.001143899
T: -0.02457729 -0.06127237 -0.3321029
""",
        _stand_ins(),
    ),
    # P_rect_01's offset and P_rect_03's y, z offsets are stand-ins (see the module docstring).
    "2011_09_29": _day(
        """
S_rect_00: 1238 374
P_rect_00: 718.3351 0 600.3891 0 0 718.3351 181.5122 0 0 0 1 0
P_rect_01: 718.3351 0 600.3891 -385.86 0 718.3351 181.5122 0 0 0 1 0
P_rect_02: 718.3351 0 600.3891 44.50382 0 718.3351 181.5122 -0.5951107 0 0 1 0.002616315
P_rect_03: 718.3351 0 600.3891 -336.3147 0 718.3351 181.5122 2.207446 0 0 1 0.003541193
R_rect_00: 0.9999478 0.009791707 -0.002925305 -0.009806939 0.9999382 -0.005238719 0.002873828 0.005267134 0.999982
R_rect_02: 0.9998896 0.01484154 0.0007649204 -0.01484114 0.9998897 -0.0005289052 -0.0007726858 0.0005174945 0.9999996
R: 0.007755449 -0.9999694 -0.001014303 0.002294056 0.001032122 -0.9999968 0.9999673 0.007753097 0.00230199
T: -0.007275538 -0.06324057 -0.2670414
""",
        ("P_rect_01", "P_rect_03", "imu_to_velo", *_stand_ins("R_rect_02")),
    ),
    "2011_09_30": _day(
        """
S_rect_00: 1226 370
P_rect_00: 707.0912 0 601.8873 0 0 707.0912 183.1104 0 0 0 1 0
P_rect_01: 707.0912 0 601.8873 -379.8145 0 707.0912 183.1104 0 0 0 1 0
P_rect_02: 707.0912 0 601.8873 46.88783 0 707.0912 183.1104 0.1178601 0 0 1 0.006203223
P_rect_03: 707.0912 0 601.8873 -333.4597 0 707.0912 183.1104 1.93013 0 0 1 0.003318498
R_rect_00: 0.999928 0.008085985 -0.008866797 -0.008123205 0.9999583 -0.00416975 0.008832711 0.004241477 0.999952
K_02: 959.1977 0 694.4383 0 952.9324 241.6793 0 0 1
D_02: -0.3725637 0.1979803 0.000179997 0.001250593 -0.06608481
R_rect_02: 0.9999019 0.01307921 -0.005015634 -0.01307809 0.9999144 0.0002561203 0.005018555 -0.0001905003 0.9999874
R: 0.007027555 -0.9999753 2.599616e-05 -0.002254837 -4.184312e-05 -0.9999975 0.9999728 0.007027479 -0.002255075
T: -0.007137748 -0.07482656 -0.3336324
""",
        ("imu_to_velo", *_stand_ins("K_02", "D_02", "R_rect_02")),
    ),
    "2011_10_03": _day(
        """
S_rect_00: 1241 376
P_rect_00: 718.856 0 607.1928 0 0 718.856 185.2157 0 0 0 1 0
P_rect_01: 718.856 0 607.1928 -386.1448 0 718.856 185.2157 0 0 0 1 0
P_rect_02: 718.856 0 607.1928 45.38225 0 718.856 185.2157 -0.1130887 0 0 1 0.003779761
P_rect_03: 718.856 0 607.1928 -337.2877 0 718.856 185.2157 2.369057 0 0 1 0.004915215
R_rect_00: 0.9999454 0.007259129 -0.007519551 -0.007292213 0.9999638 -0.004381729 0.007487471 0.004436324 0.9999621
K_02: 960.1149 0 694.7923 0 954.8911 240.3547 0 0 1
D_02: -0.3685917 0.1928022 0.0004069233 0.0007247536 -0.06276909
R_rect_02: 0.9999191 0.01228161 -0.003316013 -0.01228209 0.9999246 -0.0001245511 0.003314233 0.0001652686 0.9999945
R: 0.007967514 -0.9999679 -0.0008462264 -0.002771053 0.000824171 -0.9999958 0.9999644 0.007969825 -0.002764397
T: -0.01377769 -0.05542117 -0.2918589
""",
        ("imu_to_velo", *_stand_ins("K_02", "D_02", "R_rect_02")),
    ),
}
RECORDING_DATES = tuple(DAYS)


def check_date(date: str) -> DayCalibration:
    """The day's calibration; ValueError if ``date`` is not one of KITTI's five recording days."""
    if date not in DAYS:
        raise ValueError(f"date: expected one of KITTI's recording days {', '.join(RECORDING_DATES)}, got {date!r}")
    return DAYS[date]


def calib_entries(date: str = DEFAULT_DATE) -> dict[str, list[tuple[str, str | list[float]]]]:
    """The entries of the day's three calibration files, by file name, each in KITTI's order."""
    day = check_date(date)
    cam = [(k, day.cam.get("S_rect_00" if k.startswith("S_rect_") else k, v)) for k, v in _CAM_TO_CAM_0926.items()]
    velo = [("calib_time", _VELO_TO_CAM_TIME), ("R", day.velo["R"]), ("T", day.velo["T"])]
    velo += [("delta_f", [0.0, 0.0]), ("delta_c", [0.0, 0.0])]
    return {CALIB_CAM_TO_CAM: cam, CALIB_VELO_TO_CAM: velo, CALIB_IMU_TO_VELO: list(_IMU_TO_VELO.items())}


def write_kitti_calibration(date_dir: str | Path, date: str = DEFAULT_DATE) -> None:
    """Write the day's ``calib_cam_to_cam.txt``, ``calib_velo_to_cam.txt`` and ``calib_imu_to_velo.txt``."""
    date_dir = Path(date_dir)
    date_dir.mkdir(parents=True, exist_ok=True)
    for name, entries in calib_entries(date).items():
        write_calib_file(date_dir / name, entries)
