"""The calibration of the KITTI rig on each of the five recording days of the raw release.

The synthetic rig is the real rig of the chosen day: same rectified image size, same
rectified projections, same Velodyne-camera transform, so what is computed on a
synthetic drive of a day transfers to that day's real drives.

Which values are KITTI's and which are stand-ins (also in bench/results/synth.md):

- ``2011_09_26``: every value of the three files is the published one (the files of the
  raw release, checked against the real sample in ``../shared/kitti_sample``).
- ``2011_09_28``, ``2011_09_29``, ``2011_09_30``, ``2011_10_03``: the rectified image size
  (``S_rect_0X``), ``P_rect_00``, ``P_rect_02``, ``R_rect_00`` and ``calib_velo_to_cam.txt``
  (R, T) are the published values of that day. ``P_rect_01`` and ``P_rect_03`` are
  published for 09_28, 09_30 and 10_03 (the object and odometry benchmarks' ``P1``/``P3``
  of those days); for 09_29 only the x offset of ``P_rect_03`` (-336.3147) is known and
  ``P_rect_01``'s offset (-fx * 0.53715, the baseline to camera 1 on the four known days)
  and ``P_rect_03``'s y and z offsets (the mean of the four known days) are stand-ins.
  ``calib_imu_to_velo.txt`` is 09_26's on every day: published for 09_28 (identical to
  09_26's), a stand-in for 09_29, 09_30 and 10_03. The unrectified entries (``S_0X``,
  ``K_0X``, ``D_0X``, ``R_0X``, ``T_0X``, ``R_rect_01..03``) and ``calib_time`` are 09_26's
  stand-ins, except ``K_02``, ``D_02`` and ``R_rect_02`` of 09_30 and 10_03 and
  ``R_rect_02`` of 09_29, which are published. No stage of this project reads the
  unrectified entries; they are written so the files have every key KITTI's have.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from kittiprep.io.calib_files import write_calib_file
from kittiprep.io.layout import CALIB_CAM_TO_CAM, CALIB_IMU_TO_VELO, CALIB_VELO_TO_CAM

DEFAULT_DATE = "2011_09_26"

# 2011_09_26, every entry as published.
_CAM_TO_CAM_0926 = [
    ("calib_time", "09-Jan-2012 13:57:47"),
    ("corner_dist", [9.950000e-02]),
    ("S_00", [1.392000e03, 5.120000e02]),
    ("K_00", [9.842439e02, 0, 6.900000e02, 0, 9.808141e02, 2.331966e02, 0, 0, 1]),
    ("D_00", [-3.728755e-01, 2.037299e-01, 2.219027e-03, 1.383707e-03, -7.233722e-02]),
    ("R_00", [1, 0, 0, 0, 1, 0, 0, 0, 1]),
    ("T_00", [2.573699e-16, -1.059758e-16, 1.614870e-16]),
    ("S_rect_00", [1.242000e03, 3.750000e02]),
    (
        "R_rect_00",
        [
            9.999239e-01,
            9.837760e-03,
            -7.445048e-03,
            -9.869795e-03,
            9.999421e-01,
            -4.278459e-03,
            7.402527e-03,
            4.351614e-03,
            9.999631e-01,
        ],
    ),
    ("P_rect_00", [7.215377e02, 0, 6.095593e02, 0, 0, 7.215377e02, 1.728540e02, 0, 0, 0, 1, 0]),
    ("S_01", [1.392000e03, 5.120000e02]),
    ("K_01", [9.895267e02, 0, 7.020000e02, 0, 9.878386e02, 2.455590e02, 0, 0, 1]),
    ("D_01", [-3.644661e-01, 1.790019e-01, 1.148107e-03, -6.298563e-04, -5.314062e-02]),
    (
        "R_01",
        [
            9.993513e-01,
            1.860866e-02,
            -3.083487e-02,
            -1.887662e-02,
            9.997863e-01,
            -8.421873e-03,
            3.067156e-02,
            8.998467e-03,
            9.994890e-01,
        ],
    ),
    ("T_01", [-5.370000e-01, 4.822061e-03, -1.252488e-02]),
    ("S_rect_01", [1.242000e03, 3.750000e02]),
    (
        "R_rect_01",
        [
            9.996878e-01,
            -8.976826e-03,
            2.331651e-02,
            8.876121e-03,
            9.999508e-01,
            4.418952e-03,
            -2.335503e-02,
            -4.210612e-03,
            9.997184e-01,
        ],
    ),
    ("P_rect_01", [7.215377e02, 0, 6.095593e02, -3.875744e02, 0, 7.215377e02, 1.728540e02, 0, 0, 0, 1, 0]),
    ("S_02", [1.392000e03, 5.120000e02]),
    ("K_02", [9.597910e02, 0, 6.960217e02, 0, 9.569251e02, 2.241806e02, 0, 0, 1]),
    ("D_02", [-3.691481e-01, 1.968681e-01, 1.353473e-03, 5.677587e-04, -6.770705e-02]),
    (
        "R_02",
        [
            9.999758e-01,
            -5.267463e-03,
            -4.552439e-03,
            5.251945e-03,
            9.999804e-01,
            -3.413835e-03,
            4.570332e-03,
            3.389843e-03,
            9.999838e-01,
        ],
    ),
    ("T_02", [5.956621e-02, 2.900141e-04, 2.577209e-03]),
    ("S_rect_02", [1.242000e03, 3.750000e02]),
    (
        "R_rect_02",
        [
            9.998817e-01,
            1.511453e-02,
            -2.841595e-03,
            -1.511724e-02,
            9.998853e-01,
            -9.338510e-04,
            2.827154e-03,
            9.766976e-04,
            9.999955e-01,
        ],
    ),
    (
        "P_rect_02",
        [7.215377e02, 0, 6.095593e02, 4.485728e01, 0, 7.215377e02, 1.728540e02, 2.163791e-01, 0, 0, 1, 2.745884e-03],
    ),
    ("S_03", [1.392000e03, 5.120000e02]),
    ("K_03", [9.037596e02, 0, 6.957519e02, 0, 9.019653e02, 2.242509e02, 0, 0, 1]),
    ("D_03", [-3.639558e-01, 1.788651e-01, 6.029694e-04, -3.922424e-04, -5.382460e-02]),
    (
        "R_03",
        [
            9.995599e-01,
            1.699522e-02,
            -2.431313e-02,
            -1.704422e-02,
            9.998531e-01,
            -1.809756e-03,
            2.427880e-02,
            2.223358e-03,
            9.997028e-01,
        ],
    ),
    ("T_03", [-4.731050e-01, 5.551470e-03, -5.250882e-03]),
    ("S_rect_03", [1.242000e03, 3.750000e02]),
    (
        "R_rect_03",
        [
            9.998321e-01,
            -7.193136e-03,
            1.685599e-02,
            7.232804e-03,
            9.999712e-01,
            -2.293585e-03,
            -1.683901e-02,
            2.415116e-03,
            9.998553e-01,
        ],
    ),
    (
        "P_rect_03",
        [7.215377e02, 0, 6.095593e02, -3.395242e02, 0, 7.215377e02, 1.728540e02, 2.199936e00, 0, 0, 1, 2.729905e-03],
    ),
]

_VELO_TO_CAM_TIME = "15-Mar-2012 11:37:16"
_IMU_TO_VELO = [
    ("calib_time", "25-May-2012 16:47:16"),
    (
        "R",
        [
            9.999976e-01,
            7.553071e-04,
            -2.035826e-03,
            -7.854027e-04,
            9.998898e-01,
            -1.482298e-02,
            2.024406e-03,
            1.482454e-02,
            9.998881e-01,
        ],
    ),
    ("T", [-8.086759e-01, 3.195559e-01, -7.997231e-01]),
]


@dataclass(frozen=True)
class DayCalibration:
    """One recording day's calibration values that differ from 09_26's.

    Attributes:
        size: rectified ``(width, height)``.
        fx, cx, cy: the rectified intrinsics (shared by the four cameras).
        offsets: ``{cam: (p03, p13, p23)}``, the fourth column of ``P_rect_0X``.
        R_rect_00: 9 values, row-major.
        velo_R, velo_T: ``calib_velo_to_cam.txt``.
        unrectified: published unrectified entries of the day (``K_02`` ...), by key.
        stand_ins: the keys of ``calib_cam_to_cam.txt`` (and ``imu_to_velo``) whose values
            are not the day's published ones.
    """

    size: tuple[int, int]
    fx: float
    cx: float
    cy: float
    offsets: dict[int, tuple[float, float, float]]
    R_rect_00: tuple[float, ...]
    velo_R: tuple[float, ...]
    velo_T: tuple[float, float, float]
    unrectified: dict[str, tuple[float, ...]] = field(default_factory=dict)
    stand_ins: tuple[str, ...] = ()

    def P_rect(self, cam: int) -> list[float]:
        a, b, c = self.offsets[cam]
        return [self.fx, 0, self.cx, a, 0, self.fx, self.cy, b, 0, 0, 1, c]


_UNRECTIFIED = (
    "calib_time",
    "S_00",
    "K_00",
    "D_00",
    "R_00",
    "T_00",
    "S_01",
    "K_01",
    "D_01",
    "R_01",
    "T_01",
    "R_rect_01",
    "S_02",
    "K_02",
    "D_02",
    "R_02",
    "T_02",
    "R_rect_02",
    "S_03",
    "K_03",
    "D_03",
    "R_03",
    "T_03",
    "R_rect_03",
)


def _stand_ins(published: tuple[str, ...]) -> tuple[str, ...]:
    return tuple(k for k in _UNRECTIFIED if k not in published)


DAYS: dict[str, DayCalibration] = {
    "2011_09_26": DayCalibration(
        (1242, 375),
        7.215377e02,
        6.095593e02,
        1.728540e02,
        {
            0: (0, 0, 0),
            1: (-3.875744e02, 0, 0),
            2: (4.485728e01, 2.163791e-01, 2.745884e-03),
            3: (-3.395242e02, 2.199936e00, 2.729905e-03),
        },
        (
            9.999239e-01,
            9.837760e-03,
            -7.445048e-03,
            -9.869795e-03,
            9.999421e-01,
            -4.278459e-03,
            7.402527e-03,
            4.351614e-03,
            9.999631e-01,
        ),
        (
            7.533745e-03,
            -9.999714e-01,
            -6.166020e-04,
            1.480249e-02,
            7.280733e-04,
            -9.998902e-01,
            9.998621e-01,
            7.523790e-03,
            1.480755e-02,
        ),
        (-4.069766e-03, -7.631618e-02, -2.717806e-01),
    ),
    "2011_09_28": DayCalibration(
        (1224, 370),
        7.070493e02,
        6.040814e02,
        1.805066e02,
        {
            0: (0, 0, 0),
            1: (-3.797842e02, 0, 0),
            2: (4.575831e01, -3.454157e-01, 4.981016e-03),
            3: (-3.341081e02, 2.330660e00, 3.201153e-03),
        },
        (
            9.999128e-01,
            1.009263e-02,
            -8.511932e-03,
            -1.012729e-02,
            9.999406e-01,
            -4.037671e-03,
            8.470675e-03,
            4.123522e-03,
            9.999556e-01,
        ),
        (
            6.927964e-03,
            -9.999722e-01,
            -2.757829e-03,
            -1.162982e-03,
            2.749836e-03,
            -9.999955e-01,
            9.999753e-01,
            6.931141e-03,
            -1.143899e-03,
        ),
        (-2.457729e-02, -6.127237e-02, -3.321029e-01),
        stand_ins=_stand_ins(()),
    ),
    "2011_09_29": DayCalibration(
        (1238, 374),
        7.183351e02,
        6.003891e02,
        1.815122e02,
        # P_rect_01's offset and P_rect_03's y, z offsets are stand-ins (see the module docstring).
        {
            0: (0, 0, 0),
            1: (-3.858600e02, 0, 0),
            2: (4.450382e01, -5.951107e-01, 2.616315e-03),
            3: (-3.363147e02, 2.207446e00, 3.541193e-03),
        },
        (
            9.999478e-01,
            9.791707e-03,
            -2.925305e-03,
            -9.806939e-03,
            9.999382e-01,
            -5.238719e-03,
            2.873828e-03,
            5.267134e-03,
            9.999820e-01,
        ),
        (
            7.755449e-03,
            -9.999694e-01,
            -1.014303e-03,
            2.294056e-03,
            1.032122e-03,
            -9.999968e-01,
            9.999673e-01,
            7.753097e-03,
            2.301990e-03,
        ),
        (-7.275538e-03, -6.324057e-02, -2.670414e-01),
        {
            "R_rect_02": (
                9.998896e-01,
                1.484154e-02,
                7.649204e-04,
                -1.484114e-02,
                9.998897e-01,
                -5.289052e-04,
                -7.726858e-04,
                5.174945e-04,
                9.999996e-01,
            )
        },
        stand_ins=("P_rect_01", "P_rect_03", "imu_to_velo", *_stand_ins(("R_rect_02",))),
    ),
    "2011_09_30": DayCalibration(
        (1226, 370),
        7.070912e02,
        6.018873e02,
        1.831104e02,
        {
            0: (0, 0, 0),
            1: (-3.798145e02, 0, 0),
            2: (4.688783e01, 1.178601e-01, 6.203223e-03),
            3: (-3.334597e02, 1.930130e00, 3.318498e-03),
        },
        (
            9.999280e-01,
            8.085985e-03,
            -8.866797e-03,
            -8.123205e-03,
            9.999583e-01,
            -4.169750e-03,
            8.832711e-03,
            4.241477e-03,
            9.999520e-01,
        ),
        (
            7.027555e-03,
            -9.999753e-01,
            2.599616e-05,
            -2.254837e-03,
            -4.184312e-05,
            -9.999975e-01,
            9.999728e-01,
            7.027479e-03,
            -2.255075e-03,
        ),
        (-7.137748e-03, -7.482656e-02, -3.336324e-01),
        {
            "K_02": (9.591977e02, 0, 6.944383e02, 0, 9.529324e02, 2.416793e02, 0, 0, 1),
            "D_02": (-3.725637e-01, 1.979803e-01, 1.799970e-04, 1.250593e-03, -6.608481e-02),
            "R_rect_02": (
                9.999019e-01,
                1.307921e-02,
                -5.015634e-03,
                -1.307809e-02,
                9.999144e-01,
                2.561203e-04,
                5.018555e-03,
                -1.905003e-04,
                9.999874e-01,
            ),
        },
        stand_ins=("imu_to_velo", *_stand_ins(("K_02", "D_02", "R_rect_02"))),
    ),
    "2011_10_03": DayCalibration(
        (1241, 376),
        7.188560e02,
        6.071928e02,
        1.852157e02,
        {
            0: (0, 0, 0),
            1: (-3.861448e02, 0, 0),
            2: (4.538225e01, -1.130887e-01, 3.779761e-03),
            3: (-3.372877e02, 2.369057e00, 4.915215e-03),
        },
        (
            9.999454e-01,
            7.259129e-03,
            -7.519551e-03,
            -7.292213e-03,
            9.999638e-01,
            -4.381729e-03,
            7.487471e-03,
            4.436324e-03,
            9.999621e-01,
        ),
        (
            7.967514e-03,
            -9.999679e-01,
            -8.462264e-04,
            -2.771053e-03,
            8.241710e-04,
            -9.999958e-01,
            9.999644e-01,
            7.969825e-03,
            -2.764397e-03,
        ),
        (-1.377769e-02, -5.542117e-02, -2.918589e-01),
        {
            "K_02": (9.601149e02, 0, 6.947923e02, 0, 9.548911e02, 2.403547e02, 0, 0, 1),
            "D_02": (-3.685917e-01, 1.928022e-01, 4.069233e-04, 7.247536e-04, -6.276909e-02),
            "R_rect_02": (
                9.999191e-01,
                1.228161e-02,
                -3.316013e-03,
                -1.228209e-02,
                9.999246e-01,
                -1.245511e-04,
                3.314233e-03,
                1.652686e-04,
                9.999945e-01,
            ),
        },
        stand_ins=("imu_to_velo", *_stand_ins(("K_02", "D_02", "R_rect_02"))),
    ),
}
RECORDING_DATES = tuple(DAYS)


def check_date(date: str) -> DayCalibration:
    """The day's calibration values.

    Raises:
        ValueError: not one of KITTI's five recording days.
    """
    if date not in DAYS:
        raise ValueError(f"date: expected one of KITTI's recording days {', '.join(RECORDING_DATES)}, got {date!r}")
    return DAYS[date]


def cam_to_cam(date: str = DEFAULT_DATE) -> list[tuple[str, str | list[float]]]:
    """The entries of the day's ``calib_cam_to_cam.txt``, in KITTI's order."""
    day = check_date(date)
    w, h = day.size
    out: list[tuple[str, str | list[float]]] = []
    for key, value in _CAM_TO_CAM_0926:
        if key.startswith("S_rect_"):
            value = [float(w), float(h)]
        elif key.startswith("P_rect_"):
            value = day.P_rect(int(key[-1]))
        elif key == "R_rect_00":
            value = list(day.R_rect_00)
        elif key in day.unrectified:
            value = list(day.unrectified[key])
        out.append((key, value))
    return out


def velo_to_cam(date: str = DEFAULT_DATE) -> list[tuple[str, str | list[float]]]:
    day = check_date(date)
    return [
        ("calib_time", _VELO_TO_CAM_TIME),
        ("R", list(day.velo_R)),
        ("T", list(day.velo_T)),
        ("delta_f", [0.0, 0.0]),
        ("delta_c", [0.0, 0.0]),
    ]


def imu_to_velo(date: str = DEFAULT_DATE) -> list[tuple[str, str | list[float]]]:
    check_date(date)
    return list(_IMU_TO_VELO)


CALIB_ENTRIES = {CALIB_CAM_TO_CAM: cam_to_cam, CALIB_VELO_TO_CAM: velo_to_cam, CALIB_IMU_TO_VELO: imu_to_velo}


def write_kitti_calibration(date_dir: str | Path, date: str = DEFAULT_DATE) -> None:
    """Write the day's ``calib_cam_to_cam.txt``, ``calib_velo_to_cam.txt`` and ``calib_imu_to_velo.txt``."""
    date_dir = Path(date_dir)
    date_dir.mkdir(parents=True, exist_ok=True)
    for name, entries in CALIB_ENTRIES.items():
        write_calib_file(date_dir / name, entries(date))
