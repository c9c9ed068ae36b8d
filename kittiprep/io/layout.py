"""Every path of KITTI's raw-data and depth-benchmark layouts, and of our stages' outputs.

Raw drive (:class:`DrivePaths`): ``RAW/<date>/calib_*.txt`` and ``RAW/<date>/<drive>/{image_0X,
velodyne_points,oxts}/data/%010d.*`` with ``timestamps*.txt``. Depth maps (:func:`depth_maps`):
``ROOT/[train|val/]<drive>/proj_depth/<kind>/image_0X/`` for kinds groundtruth, velodyne_raw,
velodyne_filtered and occlusion_flags (the audit's flags and report, :func:`audit_folder`).
Frames are numbers, not positions: real drives have gaps. A synthetic root: :class:`SynthRoot`.
"""

from __future__ import annotations

import os
import re
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

from kitbase.errors import KittiFormatError, check_choice
from kitbase.options import option

GROUNDTRUTH = "groundtruth"
VELODYNE_RAW = "velodyne_raw"
VELODYNE_FILTERED = "velodyne_filtered"
OCCLUSION_FLAGS = "occlusion_flags"
IMAGE_EXTS = ("png", "jpg")  # the raw release's, and monodepth2's converted copies
AUTO = "auto"  # detect the image extension per drive
CALIB_CAM_TO_CAM = "calib_cam_to_cam.txt"
CALIB_VELO_TO_CAM = "calib_velo_to_cam.txt"
CALIB_IMU_TO_VELO = "calib_imu_to_velo.txt"
CALIB_FILES = (CALIB_CAM_TO_CAM, CALIB_VELO_TO_CAM, CALIB_IMU_TO_VELO)  # a date folder's
VELODYNE_POINTS, OXTS = "velodyne_points", "oxts"  # a raw drive's scan and OXTS folders
SWEEP_TIMESTAMPS = ("", "start", "end")  # velodyne_points/timestamps{,_start,_end}.txt: mid-sweep, start, end
DEPTH_SUBSETS = ("train", "val")  # where KITTI's depth releases put a drive
GRAY_CAMS, COLOR_CAMS = (0, 1), (2, 3)  # KITTI's greyscale and colour pairs (image_00/01, image_02/03)
PROJ_DEPTH = "proj_depth"  # a drive's depth maps in the depth layout, one folder per kind
_CAMERA = "image_0{}"  # camera_folder
META_NAME = "meta.json"
AUDIT_REPORT = "report.json"  # the audit's report of a drive, in its folder (audit_folder)
AUDIT_TABLE = "report.csv"  # one row per frame, camera and motion compensation
AUDIT_SUMMARY = "summary.txt"  # the printed summary
AUDIT_FIGURES = "figures"  # its figures: the overlays (audit_overlay) and the artifacts by distance
AUDIT_DISTANCE_FIGURE = "artifacts_by_distance.png"


def audit_overlay(frame: int | str, cam: int) -> str:
    """A frame's overlay figure in :data:`AUDIT_FIGURES` (``frame="*"``: the glob of all)."""
    return f"overlay_{frame if frame == '*' else f'{int(frame):010d}'}_cam{cam}.png"


# The 13 drives KITTI's depth releases file under val/; every other one is under train/.
DEPTH_VAL_DRIVES = frozenset(
    [f"2011_09_26_drive_{n}_sync" for n in ("0002", "0005", "0013", "0020", "0023", "0036", "0079", "0095", "0113")]
    + [
        "2011_09_28_drive_0037_sync",
        "2011_09_29_drive_0026_sync",
        "2011_09_30_drive_0016_sync",
        "2011_10_03_drive_0047_sync",
    ]
)

# The names above as patterns, for the paths split files give (kittiprep.io.splits).
DATE_PATTERN = r"\d{4}_\d{2}_\d{2}"
DRIVE_PATTERN = rf"(?P<drive>(?P<date>{DATE_PATTERN})_drive_\d{{4}}_sync)"  # a drive's name; groups drive, date
DRIVE_NAME_RE = re.compile(rf"^{DRIVE_PATTERN}$")
DATE_DRIVE_RE = re.compile(rf"^(?P<date2>{DATE_PATTERN})/{DRIVE_PATTERN}$")  # <date>/<drive>
_COLOR_CAM_FOLDER = _CAMERA.format(rf"(?P<cam>[{''.join(map(str, COLOR_CAMS))}])")
_FRAME_FILE = r"(?P<frame>\d+)\."
RAW_IMAGE_RE = re.compile(
    rf"(?:^|/)(?P<date2>{DATE_PATTERN})/{DRIVE_PATTERN}/{_COLOR_CAM_FOLDER}/data/{_FRAME_FILE}(?:{'|'.join(IMAGE_EXTS)})$"
)
ANNOTATED_MAP_RE = re.compile(
    rf"(?:^|/)(?P<subset>{'|'.join(DEPTH_SUBSETS)})/{DRIVE_PATTERN}/{PROJ_DEPTH}/{GROUNDTRUTH}/{_COLOR_CAM_FOLDER}/{_FRAME_FILE}png$"
)


def depth_subset(drive_name: str) -> str:
    return "val" if drive_name in DEPTH_VAL_DRIVES else "train"


def drive_name(date: str, drive: str) -> str:
    return f"{date}_drive_{drive}_sync"


def camera_folder(cam: int) -> str:
    return _CAMERA.format(cam)


def raw_drives(raw: str | Path) -> list[tuple[str, str]]:
    """Sorted ``(date, drive name)`` of every drive folder in ``raw``."""
    return sorted(
        (p.parent.name, p.name)
        for p in Path(raw).glob("*/*_drive_*_sync")
        if p.is_dir() and (m := DRIVE_NAME_RE.match(p.name)) and m["date"] == p.parent.name
    )


def _names(folder: Path) -> list[str]:
    try:
        with os.scandir(folder) as entries:
            return [e.name for e in entries]
    except (FileNotFoundError, NotADirectoryError):
        return []


def frame_numbers(folder: Path, suffix: str) -> list[int]:
    """Sorted frame numbers of the ``%010d<suffix>`` files in ``folder`` ([] where it is missing)."""
    n = len(suffix)
    return sorted(int(name[:-n]) for name in _names(folder) if name.endswith(suffix) and name[:-n].isdigit())


def detect_image_ext(root: str | Path, cams: tuple[int, ...] = COLOR_CAMS, image_ext: str = AUTO) -> str:
    """``image_ext`` unless ``auto``, else the one extension the image folders of ``cams`` hold
    (``png`` where the drive has no image folder). KittiFormatError: none, or both."""
    if image_ext in IMAGE_EXTS:
        return image_ext
    if image_ext != AUTO:
        raise ValueError(f"image_ext: expected one of {(*IMAGE_EXTS, AUTO)}, got {image_ext!r}")
    root = Path(root)
    folders = [DrivePaths(root).image_dir(c) for c in cams]
    counts: Counter = Counter()
    for folder in folders:
        suffixes = Counter(name.rpartition(".")[2].lower() for name in _names(folder))
        counts.update({ext: suffixes[ext] for ext in IMAGE_EXTS if suffixes[ext]})
    if len(counts) == 1:
        return next(iter(counts))
    if len(counts) > 1:
        found = ", ".join(f"{n} .{ext}" for ext, n in counts.items())
        raise KittiFormatError(
            root,
            f"the images of cameras {list(cams)} are both .png and .jpg ({found}): "
            "pass --image-ext png or --image-ext jpg",
        )
    if any(f.is_dir() for f in folders):
        raise KittiFormatError(
            folders[0].parent.parent,
            f"no .png or .jpg images in {', '.join(f.relative_to(root).as_posix() for f in folders)}",
        )
    return "png"


@dataclass(frozen=True)
class DrivePaths:
    """Files of one raw drive ``RAW/<date>/<date>_drive_<NNNN>_sync``; images ``.<image_ext>``."""

    root: Path
    image_ext: str = "png"

    def __post_init__(self) -> None:
        object.__setattr__(self, "root", Path(self.root))
        check_choice("image_ext", self.image_ext, IMAGE_EXTS)

    @classmethod
    def in_raw(
        cls, raw: str | Path, date: str, drive_name: str, image_ext: str = "png", cams: tuple[int, ...] = COLOR_CAMS
    ) -> DrivePaths:
        """``RAW/<date>/<drive_name>``, not validated."""
        root = Path(raw) / date / drive_name
        return cls(root, detect_image_ext(root, cams, image_ext))

    @classmethod
    def from_folder(cls, folder: str | Path, image_ext: str = AUTO, cams: tuple[int, ...] = COLOR_CAMS) -> DrivePaths:
        """``folder`` validated as a raw drive folder (KittiFormatError where it is not)."""
        folder = Path(folder)
        if not folder.is_dir():
            raise KittiFormatError(folder, "drive folder does not exist")
        if not DRIVE_NAME_RE.match(folder.name):
            raise KittiFormatError(folder, "not a drive folder: expected a name like 2011_09_26_drive_0001_sync")
        if not (folder / "velodyne_points" / "data").is_dir():
            raise KittiFormatError(folder, "not a drive folder: velodyne_points/data is missing")
        return cls(folder, detect_image_ext(folder, cams, image_ext))

    @property
    def name(self) -> str:
        return self.root.name

    @property
    def date(self) -> str:
        return self.root.name[:10]

    @property
    def drive(self) -> str:
        return self.root.name[17:21]

    @property
    def date_dir(self) -> Path:
        return self.root.parent

    @property
    def scan_dir(self) -> Path:
        return self.root / VELODYNE_POINTS / "data"

    @property
    def oxts_dir(self) -> Path:
        return self.root / OXTS / "data"

    @property
    def oxts_dataformat(self) -> Path:
        return self.root / OXTS / "dataformat.txt"

    def scan(self, frame: int) -> Path:
        return self.scan_dir / f"{frame:010d}.bin"

    def image_dir(self, cam: int) -> Path:
        return self.root / camera_folder(cam) / "data"

    def image(self, cam: int, frame: int) -> Path:
        return self.image_dir(cam) / f"{frame:010d}.{self.image_ext}"

    def oxts(self, frame: int) -> Path:
        return self.oxts_dir / f"{frame:010d}.txt"

    def timestamps(self, sensor: str, which: str = "") -> Path:
        return self.root / sensor / f"timestamps{'_' + which if which else ''}.txt"

    def scan_timestamps(self, which: str = "") -> Path:
        check_choice("which", which, SWEEP_TIMESTAMPS)
        return self.timestamps(VELODYNE_POINTS, which)

    def image_timestamps(self, cam: int) -> Path:
        return self.timestamps(camera_folder(cam))

    @property
    def oxts_timestamps(self) -> Path:
        return self.timestamps(OXTS)

    def timestamp_files(self, cams: tuple[int, ...] = COLOR_CAMS) -> tuple[Path, ...]:
        """The timestamp files of the scans, OXTS and cameras ``cams``, in that order."""
        return (
            *(self.scan_timestamps(w) for w in SWEEP_TIMESTAMPS),
            self.oxts_timestamps,
            *(self.image_timestamps(c) for c in cams),
        )

    def frames(self) -> list[int]:
        return frame_numbers(self.scan_dir, ".bin")

    def image_frames(self, cam: int) -> list[int]:
        return frame_numbers(self.image_dir(cam), f".{self.image_ext}")

    def oxts_frames(self) -> list[int]:
        return frame_numbers(self.oxts_dir, ".txt")


@dataclass(frozen=True)
class DepthMaps:
    """One drive's maps of one kind: ``ROOT/[subset/]<drive>/proj_depth/<kind>/``."""

    folder: Path

    def cam_dir(self, cam: int) -> Path:
        return self.folder / camera_folder(cam)

    def path(self, cam: int, frame: int, ext: str = "png") -> Path:
        return self.cam_dir(cam) / f"{frame:010d}.{ext}"

    @property
    def meta(self) -> Path:
        return self.folder / META_NAME


def depth_maps(root: str | Path, drive_name: str, kind: str, subset: str | None = None) -> DepthMaps:
    base = Path(root) / subset if subset else Path(root)
    return DepthMaps(base / drive_name / PROJ_DEPTH / kind)


def audit_folder(root: str | Path, drive_name: str) -> DepthMaps:
    """A drive's audit: its flags (``image_0X/``, ``meta.json``) and its report files."""
    return depth_maps(root, drive_name, OCCLUSION_FLAGS)


def audit_report(root: str | Path, drive_name: str) -> Path:
    """The audit's report.json; exists once the drive's audit is complete (renamed into place whole)."""
    return audit_folder(root, drive_name).folder / AUDIT_REPORT


def find_depth_maps(
    root: str | Path, drive_name: str, kind: str, subsets: tuple[str | None, ...] = (None, *DEPTH_SUBSETS)
) -> DepthMaps | None:
    """The first of ``root/[subset/]<drive>/proj_depth/<kind>`` that exists, or None."""
    found = (depth_maps(root, drive_name, kind, subset) for subset in subsets)
    return next((maps for maps in found if maps.folder.is_dir()), None)


def depth_map_path(
    root: str | Path, drive_name: str, kind: str, cam: int, frame: int, split: str | None = None
) -> Path:
    return depth_maps(root, drive_name, kind, split).path(cam, frame)


def annotated_maps(
    root: str | Path, drive_name: str, frame: int, cams: tuple[int, ...] = COLOR_CAMS, subset: str | None = None
) -> tuple[Path, ...] | None:
    """The annotated maps of ``frame`` for ``cams``, all in one subset; None where none has them all."""
    for s in (subset,) if subset else DEPTH_SUBSETS:
        paths = tuple(depth_map_path(root, drive_name, GROUNDTRUTH, cam, frame, s) for cam in cams)
        if all(p.is_file() for p in paths):
            return paths
    return None


# Visibility codes of a LiDAR point from a camera in a truth drive's ``lidar/*.npz``.
OUTSIDE, VISIBLE, OCCLUDED = 0, 1, 2


@dataclass(frozen=True)
class TruthDrive:
    """The truth of one synthetic drive, ``TRUTH/<drive>/``::

    depth/image_0X/%010d.png    dense true depth (uint16, depth*256, 0 = sky)
    moving/image_0X/%010d.npz   the moving vehicle seen per pixel
    lidar/%010d.npz             per-point truth of each scan ("visibility": (N, 2) codes
                                for cams 2 and 3, :data:`OUTSIDE`, :data:`VISIBLE`, :data:`OCCLUDED`)
    vehicles.npz, poses_cam02.txt, meta.json
    """

    folder: Path

    def depth(self, cam: int, frame: int) -> Path:
        return self.folder / "depth" / camera_folder(cam) / f"{frame:010d}.png"

    def moving(self, cam: int, frame: int) -> Path:
        return self.folder / "moving" / camera_folder(cam) / f"{frame:010d}.npz"

    def lidar(self, frame: int) -> Path:
        return self.folder / "lidar" / f"{frame:010d}.npz"

    @property
    def vehicles(self) -> Path:
        return self.folder / "vehicles.npz"

    @property
    def poses(self) -> Path:
        return self.folder / "poses_cam02.txt"

    @property
    def meta(self) -> Path:
        return self.folder / META_NAME


def truth_depth_path(truth: str | Path, drive_name: str, cam: int, frame: int) -> Path:
    return TruthDrive(Path(truth) / drive_name).depth(cam, frame)


@dataclass(frozen=True)
class SynthRoot:
    """A synthetic root: ``raw/`` (the raw layout), ``data_depth_annotated/``, ``truth/<drive>/``,
    and for a mirror ``splits/<name>/<file>.txt`` (the split files cut to its frames) and ``mirror.json``."""

    root: Path

    def __post_init__(self) -> None:
        object.__setattr__(self, "root", Path(self.root))

    @property
    def raw(self) -> Path:
        return self.root / "raw"

    @property
    def annotated(self) -> Path:
        return self.root / "data_depth_annotated"

    @property
    def truth(self) -> Path:
        return self.root / "truth"

    @property
    def splits(self) -> Path:
        return self.root / "splits"

    @property
    def manifest(self) -> Path:
        return self.root / "mirror.json"

    def date_dir(self, date: str) -> Path:
        return self.raw / date

    def drive(self, date: str, drive_name: str) -> DrivePaths:
        return DrivePaths.in_raw(self.raw, date, drive_name)

    def annotated_maps(self, drive_name: str, subset: str) -> DepthMaps:
        return depth_maps(self.annotated, drive_name, GROUNDTRUTH, subset)

    def truth_drive(self, drive_name: str) -> TruthDrive:
        return TruthDrive(self.truth / drive_name)

    def split_file(self, source: str | Path) -> Path:
        """Where a mirror writes its cut of split file ``source``: ``splits/<its folder>/<its name>``."""
        source = Path(source)
        return self.splits / source.parent.name / source.name


def image_ext_option():
    return option(
        AUTO,
        choices=(*IMAGE_EXTS, AUTO),
        help="images are .png (raw release) or .jpg (converted, as monodepth2 does); default: found per drive",
    )
