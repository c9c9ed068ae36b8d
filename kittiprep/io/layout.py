"""Every path of KITTI's raw-data and depth-benchmark layouts, and of our stages' outputs.

Raw drive (:class:`DrivePaths`)::

    RAW/<date>/calib_{cam_to_cam,velo_to_cam,imu_to_velo}.txt
    RAW/<date>/<date>_drive_<NNNN>_sync/image_0X/data/%010d.{png,jpg}, image_0X/timestamps.txt
    RAW/<date>/<date>_drive_<NNNN>_sync/velodyne_points/data/%010d.bin, timestamps{,_start,_end}.txt
    RAW/<date>/<date>_drive_<NNNN>_sync/oxts/data/%010d.txt

Depth maps in KITTI's depth layout (:func:`depth_maps`), ``ROOT/[train|val/]<drive>/proj_depth/<kind>/``:

- ``groundtruth``: the annotated maps (``data_depth_annotated``, under ``train/`` or ``val/``);
- ``velodyne_raw``: projected raw LiDAR, KITTI's official ``data_depth_velodyne`` (under
  ``train/`` or ``val/``) or ``kittiprep project``'s output (directly under ``ROOT``);
- ``velodyne_filtered``: ``kittiprep project --filter-occlusions``;
- ``occlusion_flags``: ``kittiprep audit-occlusions``' per-pixel classes, and beside them
  the audit's report of the drive (:func:`audit_folder`; ``report.json``, ``report.csv``,
  ``summary.txt``, ``figures/``): one folder per drive, written whole, so one root holds
  every drive's audit (``cache --flags ROOT``) and can be the root ``project`` writes to.

Images are ``.png`` (the raw release) or ``.jpg`` (converted, as monodepth2 tells its users
to do); :func:`detect_image_ext` decides per drive, and :class:`DrivePaths` carries the answer.
Frames are numbers, not positions: real sync drives have gaps (``2011_09_26_drive_0009_sync``
lacks scans in the middle), so every listing here returns frame numbers.

Each of our folders carries a ``meta.json`` with the settings that made it.

A synthetic root (``kittiprep synth``, ``kittiprep synth-mirror``; :class:`SynthRoot`)::

    ROOT/raw/...                         the raw layout above (RAW = ROOT/raw)
    ROOT/data_depth_annotated/{train,val}/<drive>/proj_depth/groundtruth/image_0X/%010d.png
    ROOT/truth/<drive>/...               the world's truth (:class:`TruthDrive`)
    ROOT/splits/<name>/<file>.txt        (a mirror) the split files given, cut to the frames it holds
    ROOT/mirror.json                     (a mirror) what was generated from which split lines
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path

from kitbase.errors import KittiFormatError
from kitbase.options import option

GROUNDTRUTH = "groundtruth"
VELODYNE_RAW = "velodyne_raw"
VELODYNE_FILTERED = "velodyne_filtered"
OCCLUSION_FLAGS = "occlusion_flags"
IMAGE_EXTS = ("png", "jpg")  # the raw release's, and monodepth2's converted copies
AUTO = "auto"  # detect the image extension per drive
CALIB_CAM_TO_CAM, CALIB_VELO_TO_CAM, CALIB_IMU_TO_VELO = (
    "calib_cam_to_cam.txt",
    "calib_velo_to_cam.txt",
    "calib_imu_to_velo.txt",
)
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
    """The name of a frame's overlay figure in an audit's :data:`AUDIT_FIGURES` (``frame`` ``*``: the glob of every frame's)."""
    return f"overlay_{frame if frame == '*' else f'{int(frame):010d}'}_cam{cam}.png"


# The 13 drives KITTI's depth releases (data_depth_annotated, data_depth_velodyne) file under
# val/; every other drive they hold is under train/.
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
# .../<date>/<drive>/image_0X/data/<frame>.{png,jpg}, X a colour camera
RAW_IMAGE_RE = re.compile(
    rf"(?:^|/)(?P<date2>{DATE_PATTERN})/{DRIVE_PATTERN}/{_COLOR_CAM_FOLDER}/data/{_FRAME_FILE}(?:{'|'.join(IMAGE_EXTS)})$"
)
# .../{train,val}/<drive>/proj_depth/groundtruth/image_0X/<frame>.png, X a colour camera
ANNOTATED_MAP_RE = re.compile(
    rf"(?:^|/)(?P<subset>{'|'.join(DEPTH_SUBSETS)})/{DRIVE_PATTERN}/{PROJ_DEPTH}/{GROUNDTRUTH}/{_COLOR_CAM_FOLDER}/{_FRAME_FILE}png$"
)


def depth_subset(drive_name: str) -> str:
    """``val`` or ``train``: where KITTI's depth releases file a drive's maps."""
    return "val" if drive_name in DEPTH_VAL_DRIVES else "train"


def drive_name(date: str, drive: str) -> str:
    """``<date>_drive_<NNNN>_sync``."""
    return f"{date}_drive_{drive}_sync"


def camera_folder(cam: int) -> str:
    """``image_0X``: the folder of camera ``cam`` in a raw drive and in a drive's depth maps."""
    return _CAMERA.format(cam)


def raw_drives(raw: str | Path) -> list[tuple[str, str]]:
    """``(date, drive name)`` of every drive folder ``RAW/<date>/<date>_drive_<NNNN>_sync``, sorted."""
    return sorted(
        (p.parent.name, p.name)
        for p in Path(raw).glob("*/*_drive_*_sync")
        if p.is_dir() and (m := DRIVE_NAME_RE.match(p.name)) and m["date"] == p.parent.name
    )


def frame_numbers(folder: Path, suffix: str) -> list[int]:
    """Sorted frame numbers of the ``%010d<suffix>`` files in ``folder`` ([] where it is missing)."""
    try:
        with os.scandir(folder) as entries:
            names = [e.name for e in entries]
    except (FileNotFoundError, NotADirectoryError):
        return []
    n = len(suffix)
    return sorted(int(name[:-n]) for name in names if name.endswith(suffix) and name[:-n].isdigit())


def _image_counts(root: Path, cam: int) -> dict[str, int]:
    folder = DrivePaths(root).image_dir(cam)
    try:
        with os.scandir(folder) as entries:
            suffixes = [e.name.rpartition(".")[2].lower() for e in entries]
    except (FileNotFoundError, NotADirectoryError):
        return {}
    return {ext: n for ext in IMAGE_EXTS if (n := suffixes.count(ext))}


def detect_image_ext(root: str | Path, cams: tuple[int, ...] = COLOR_CAMS, image_ext: str = AUTO) -> str:
    """The extension of a drive's images: ``image_ext`` where it is ``png`` or ``jpg``, else
    the one the ``image_0X/data`` folders of ``cams`` hold.

    A drive folder that does not exist, or holds no image folder at all, gets ``png`` (the
    callers report its missing frames).

    Raises:
        KittiFormatError: ``image_ext`` unknown; the image folders hold neither ``.png`` nor
            ``.jpg`` files, or both (a half-finished conversion: pass ``--image-ext``).
    """
    if image_ext in IMAGE_EXTS:
        return image_ext
    if image_ext != AUTO:
        raise ValueError(f"image_ext: expected one of {(*IMAGE_EXTS, AUTO)}, got {image_ext!r}")
    root = Path(root)
    counts: dict[str, int] = {}
    folders = [DrivePaths(root).image_dir(c) for c in cams]
    for cam in cams:
        for ext, n in _image_counts(root, cam).items():
            counts[ext] = counts.get(ext, 0) + n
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
        if self.image_ext not in IMAGE_EXTS:
            raise ValueError(f"image_ext: expected one of {IMAGE_EXTS}, got {self.image_ext!r}")

    @classmethod
    def in_raw(
        cls, raw: str | Path, date: str, drive_name: str, image_ext: str = "png", cams: tuple[int, ...] = COLOR_CAMS
    ) -> DrivePaths:
        """``RAW/<date>/<drive_name>`` (not validated; ``image_ext="auto"``: see :func:`detect_image_ext`)."""
        root = Path(raw) / date / drive_name
        return cls(root, detect_image_ext(root, cams, image_ext))

    @classmethod
    def from_folder(cls, folder: str | Path, image_ext: str = AUTO, cams: tuple[int, ...] = COLOR_CAMS) -> DrivePaths:
        """Validate that ``folder`` is a KITTI raw drive folder (images: :func:`detect_image_ext`).

        Raises:
            KittiFormatError: not a folder, a name not like ``<date>_drive_<NNNN>_sync``,
                or no ``velodyne_points/data`` inside.
        """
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
        """The four-digit drive number, as pykitti takes it."""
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
        """``oxts/dataformat.txt``: the fields of an OXTS packet."""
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
        """``<sensor>/timestamps[_<which>].txt`` (``sensor`` a folder of the drive)."""
        suffix = f"_{which}" if which else ""
        return self.root / sensor / f"timestamps{suffix}.txt"

    def scan_timestamps(self, which: str = "") -> Path:
        """``velodyne_points/timestamps[_<which>].txt``, ``which`` one of :data:`SWEEP_TIMESTAMPS`."""
        if which not in SWEEP_TIMESTAMPS:
            raise ValueError(f"which: expected one of {SWEEP_TIMESTAMPS}, got {which!r}")
        return self.timestamps(VELODYNE_POINTS, which)

    def image_timestamps(self, cam: int) -> Path:
        """``image_0X/timestamps.txt``: the exposure times of camera ``cam``."""
        return self.timestamps(camera_folder(cam))

    @property
    def oxts_timestamps(self) -> Path:
        """``oxts/timestamps.txt``."""
        return self.timestamps(OXTS)

    def timestamp_files(self, cams: tuple[int, ...] = COLOR_CAMS) -> tuple[Path, ...]:
        """Every timestamp file of the drive's scans, OXTS and cameras ``cams``, in that order."""
        return (
            *(self.scan_timestamps(w) for w in SWEEP_TIMESTAMPS),
            self.oxts_timestamps,
            *(self.image_timestamps(c) for c in cams),
        )

    def frames(self) -> list[int]:
        """Frame numbers that have a Velodyne scan, sorted."""
        return frame_numbers(self.scan_dir, ".bin")

    def image_frames(self, cam: int) -> list[int]:
        """Frame numbers that have an image of ``cam``, sorted."""
        return frame_numbers(self.image_dir(cam), f".{self.image_ext}")

    def oxts_frames(self) -> list[int]:
        """Frame numbers that have an OXTS packet, sorted."""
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
    """The maps of ``kind`` of a drive under ``root`` (``subset``: ``train`` or ``val``, or None)."""
    base = Path(root) / subset if subset else Path(root)
    return DepthMaps(base / drive_name / PROJ_DEPTH / kind)


def audit_folder(root: str | Path, drive_name: str) -> DepthMaps:
    """``root/<drive>/proj_depth/occlusion_flags/``: a drive's audit, its flags (``image_0X/``,
    ``meta.json``) and its report (``report.json`` ... , :data:`AUDIT_REPORT`)."""
    return depth_maps(root, drive_name, OCCLUSION_FLAGS)


def audit_report(root: str | Path, drive_name: str) -> Path:
    """``root/<drive>/proj_depth/occlusion_flags/report.json`` (the folder is renamed into
    place whole: the file exists when the drive's audit is complete)."""
    return audit_folder(root, drive_name).folder / AUDIT_REPORT


def find_depth_maps(
    root: str | Path, drive_name: str, kind: str, subsets: tuple[str | None, ...] = (None, *DEPTH_SUBSETS)
) -> DepthMaps | None:
    """The first of ``root/[subset/]<drive>/proj_depth/<kind>`` that exists, or None.

    The default looks directly under ``root`` (our stages' outputs), then under ``train/``
    and ``val/`` (KITTI's releases).
    """
    for subset in subsets:
        maps = depth_maps(root, drive_name, kind, subset)
        if maps.folder.is_dir():
            return maps
    return None


def depth_map_path(
    root: str | Path, drive_name: str, kind: str, cam: int, frame: int, split: str | None = None
) -> Path:
    """``root/[split/]<drive>/proj_depth/<kind>/image_0X/%010d.png``."""
    return depth_maps(root, drive_name, kind, split).path(cam, frame)


def annotated_maps(
    root: str | Path, drive_name: str, frame: int, cams: tuple[int, ...] = COLOR_CAMS, subset: str | None = None
) -> tuple[Path, ...] | None:
    """The annotated maps of ``frame`` for ``cams`` in ``root/{train,val}`` (or ``subset``), all
    in one subset; None where no subset has them all."""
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
    """Synthetic dense truth ``TRUTH/<drive>/depth/image_0X/%010d.png``."""
    return TruthDrive(Path(truth) / drive_name).depth(cam, frame)


@dataclass(frozen=True)
class SynthRoot:
    """The folders of a synthetic root (see the module docstring)."""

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
        """Where a mirror writes its cut of split file ``source``: ``splits/<its folder>/<its name>``
        (``splits/eigen/test_files.txt`` for monodepth2's ``splits/eigen/test_files.txt``)."""
        source = Path(source)
        return self.splits / source.parent.name / source.name


def image_ext_option():
    """A configuration's ``image_ext`` field (``--image-ext``): the drives' images, found per drive unless forced."""
    return option(
        AUTO,
        choices=(*IMAGE_EXTS, AUTO),
        help="images are .png (raw release) or .jpg (converted, as monodepth2 does); default: found per drive",
    )
