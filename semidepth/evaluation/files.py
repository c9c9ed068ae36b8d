"""The evaluation's files; every error names the file and what disagrees (:class:`KittiFormatError`).

- monodepth2's ``gt_depths.npz``: ``data``, one depth map (m, 0 = none) per split line, read
  without running pickled code; ``semidepth export-gt`` records beside it its protocol, truth
  and split lines (:class:`GtRecord`).
- predictions ``.npy``: (N, H, W), one map per split line (or one for all), disparities
  (monodepth2's ``--ext_disp_to_eval``) or depths, resized as monodepth2 does (:func:`prediction_at`).
- a KITTI submission (the devkit's readme): a uint16 PNG (depth x 256, 0 = no estimate) per test
  image, named and sized as it, at the root of a zip (:func:`check_submission`).
"""

from __future__ import annotations

import io
import pickle
import zipfile
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from kitbase.errors import KittiFormatError, check_choice
from kitbase.protocol import check_kb_size
from kitbase.resize import resize_dense
from kittiprep.io.images import is_complete_depth_png, png_header
from kittiprep.io.selection import TEST_IMAGES, anonymous_name
from kittiprep.io.splits import Split, split_line
from semidepth.evaluation.protocol import PROTOCOL_NAMES, PROTOCOLS

PREDICTION_KINDS = ("disparity", "depth")

# What np.save's object array of maps names, under numpy 1's and numpy 2's module names.
_NUMPY_GLOBALS = {("numpy", "ndarray"), ("numpy", "dtype")} | {
    (f"numpy.{core}.multiarray", name) for core in ("core", "_core") for name in ("_reconstruct", "scalar")
}


class _ArraysOnly(pickle.Unpickler):
    """An unpickler that builds numpy arrays and nothing else."""

    def find_class(self, module: str, name: str):
        if (module, name) not in _NUMPY_GLOBALS:
            raise pickle.UnpicklingError(f"{module}.{name} is not a numpy array part")
        return super().find_class(module, name)


def _object_array(member: io.BufferedIOBase, path: Path) -> np.ndarray:
    version = np.lib.format.read_magic(member)
    readers = {(1, 0): np.lib.format.read_array_header_1_0, (2, 0): np.lib.format.read_array_header_2_0}
    if version not in readers:
        raise KittiFormatError(path, f"'data': .npy format {version} not read (1.0 and 2.0 are)")
    shape, _, dtype = readers[version](member)
    if dtype.kind != "O" or len(shape) != 1:
        raise KittiFormatError(path, f"'data': expected a numeric array or a 1-D array of maps, got {dtype} {shape}")
    try:
        return _ArraysOnly(member, encoding="latin1").load()
    except (pickle.UnpicklingError, EOFError, ValueError, TypeError, AttributeError) as e:
        raise KittiFormatError(path, f"'data': not a plain array of depth maps ({e})") from None


def read_gt_depths(path: str | Path, expected: int | None = None) -> list[np.ndarray]:
    """The (H, W) float32 maps of a ``gt_depths.npz`` in order (``expected``: their count, or None)."""
    path = Path(path)
    try:
        with zipfile.ZipFile(path) as z:
            if "data.npy" not in z.namelist():
                found = sorted(n.removesuffix(".npy") for n in z.namelist())
                raise KittiFormatError(path, f"expected monodepth2's 'data' array, found {found}")
            header = io.BytesIO(z.read("data.npy"))
    except (OSError, zipfile.BadZipFile) as e:
        if isinstance(e, FileNotFoundError):
            raise KittiFormatError(path, "no such file") from None
        raise KittiFormatError(path, f"not an .npz file ({e})") from None
    try:
        data = np.load(header, allow_pickle=False)
        if data.ndim != 3:
            raise KittiFormatError(path, f"'data': expected (N, H, W) maps, got shape {data.shape}")
        maps = list(data)
    except ValueError as e:
        if "allow_pickle" not in str(e):
            raise KittiFormatError(path, f"'data': unreadable ({e})") from None
        header.seek(0)
        maps = list(_object_array(header, path))
    out = []
    for i, m in enumerate(maps):
        m = np.asarray(m)
        if m.ndim != 2 or not np.issubdtype(m.dtype, np.number):
            raise KittiFormatError(path, f"map {i}: expected an (H, W) numeric depth map, got {m.dtype} {m.shape}")
        out.append(m.astype(np.float32, copy=False))
    if expected is not None and len(out) != expected:
        raise KittiFormatError(path, f"holds {len(out)} maps, the split file has {expected} lines")
    return out


RECORD_KEYS = ("protocol", "truth", "lines")


@dataclass(frozen=True)
class GtRecord:
    """What an exported ``gt_depths.npz`` says of itself: the protocol it was exported for, its
    :meth:`TruthSpec.record`, and the split line of each map (``<date>/<drive> <frame> <l|r>``)."""

    protocol: str
    truth: str
    lines: tuple[str, ...]


class _Numpy1Names(pickle._Pickler):
    """Names ``numpy._core`` (numpy 2's) as ``numpy.core``, which numpy 1 (monodepth2's) can import
    too. The pure-Python pickler: the C one does not let a subclass name a global."""

    def save_global(self, obj, name=None):
        module = getattr(obj, "__module__", None) or ""
        if module == "numpy._core" or module.startswith("numpy._core."):
            self.write(
                pickle.GLOBAL + f"numpy.core{module[len('numpy._core') :]}\n{name or obj.__qualname__}\n".encode()
            )
            self.memoize(obj)
            return
        super().save_global(obj, name)


def write_gt_depths(path: str | Path, maps: list[np.ndarray], record: GtRecord) -> None:
    """Write ``maps`` (float32, one per line) as monodepth2's ``gt_depths.npz`` (its object array,
    pickled as ``np.save`` does, readable by numpy 1 and 2) with ``record`` beside; whole or not at all."""
    from kitbase.atomic import atomic_write

    if len(maps) != len(record.lines):
        raise ValueError(f"gt_depths: expected one map per line, got {len(maps)} maps for {len(record.lines)} lines")
    data = np.empty(len(maps), dtype=object)
    for i, m in enumerate(maps):
        data[i] = np.asarray(m, dtype=np.float32)
    with atomic_write(path) as fh, zipfile.ZipFile(fh, "w", zipfile.ZIP_DEFLATED, allowZip64=True) as z:
        with z.open("data.npy", "w", force_zip64=True) as member:
            np.lib.format.write_array_header_1_0(member, np.lib.format.header_data_from_array_1_0(data))
            _Numpy1Names(member, protocol=3).dump(data)
        for key, value in zip(RECORD_KEYS, (record.protocol, record.truth, record.lines)):
            with z.open(f"{key}.npy", "w") as member:
                np.lib.format.write_array(member, np.array(value, dtype=str), allow_pickle=False)


def read_gt_record(path: str | Path) -> GtRecord | None:
    """The record of a ``gt_depths.npz`` (None for monodepth2's own); reads no pickled data.
    KittiFormatError: no such file, not an ``.npz``, or a record in part or unreadable."""
    path = Path(path)
    try:
        with zipfile.ZipFile(path) as z:
            names = set(z.namelist())
            present = [k for k in RECORD_KEYS if f"{k}.npy" in names]
            if not present:
                return None
            if len(present) != len(RECORD_KEYS):
                raise KittiFormatError(path, f"records {present} of {list(RECORD_KEYS)}: expected all or none")
            protocol, truth, lines = (np.load(io.BytesIO(z.read(f"{k}.npy")), allow_pickle=False) for k in RECORD_KEYS)
    except FileNotFoundError:
        raise KittiFormatError(path, "no such file") from None
    except (OSError, zipfile.BadZipFile) as e:
        raise KittiFormatError(path, f"not an .npz file ({e})") from None
    except ValueError as e:
        raise KittiFormatError(path, f"the record is not plain arrays ({e})") from None
    arrays = (protocol, truth, lines)
    if [a.ndim for a in arrays] != [0, 0, 1] or not all(a.dtype.kind == "U" for a in arrays):
        raise KittiFormatError(path, "the record's protocol and truth must be strings, its lines a list of them")
    return GtRecord(str(protocol), str(truth), tuple(str(v) for v in lines))


def check_gt_lines(record: GtRecord, path: str | Path, split: Split) -> None:
    """Refuse (KittiFormatError) a split of another line count, or naming another image, than the record."""
    names = [split_line(ref, ref.cams[0]) for ref in split.line_refs]
    if len(names) != len(record.lines):
        raise KittiFormatError(
            path, f"holds the maps of {len(record.lines)} split lines, {split.path} has {len(names)}"
        )
    for i, (ours, theirs) in enumerate(zip(names, record.lines)):
        if ours != theirs:
            raise KittiFormatError(
                path,
                f"its entry {i} (of {len(names)}, from 0) is the truth of {theirs}; line "
                f"{split.line_refs[i].line} of {split.path} names {ours}",
            )


def read_predictions(path: str | Path, expected: int | None = None, split: str = "the split file") -> np.ndarray:
    """An (N, H, W) float32 ``.npy`` of predictions, checked for shape, count (``expected``: the
    line count of ``split``, or one map for every line) and finiteness."""
    path = Path(path)
    try:
        pred = np.load(path, allow_pickle=False)
    except FileNotFoundError:
        raise KittiFormatError(path, "no such file") from None
    except (OSError, ValueError) as e:
        raise KittiFormatError(path, f"not a numeric .npy array ({e})") from None
    if pred.ndim == 4 and pred.shape[1] == 1:  # monodepth2 saves (N, 1, H, W) from some scripts
        pred = pred[:, 0]
    if pred.ndim != 3 or not np.issubdtype(pred.dtype, np.number):
        raise KittiFormatError(path, f"expected an (N, H, W) numeric array, got {pred.dtype} {pred.shape}")
    if expected is not None and pred.shape[0] not in (1, expected):
        raise KittiFormatError(path, f"holds {pred.shape[0]} predictions, {split} has {expected} lines")
    if not np.isfinite(pred).all():
        raise KittiFormatError(path, f"{int((~np.isfinite(pred)).sum())} values are not finite")
    return pred.astype(np.float32, copy=False)


def prediction_rows(predicted: Split, scored: list[str]) -> list[int]:
    """The row of a predictions file following ``predicted``'s lines that holds each image of
    ``scored`` (:func:`~kittiprep.io.splits.split_line`'s names). KittiFormatError: an image on
    two lines, or an image scored on none."""
    rows: dict[str, int] = {}
    for row, ref in enumerate(predicted.line_refs):
        name = split_line(ref, ref.cams[0])
        if name in rows:
            raise KittiFormatError(
                predicted.path,
                f"lines {predicted.line_refs[rows[name]].line} and {ref.line} both name {name}: "
                "which row holds its prediction is not known",
            )
        rows[name] = row
    absent = [name for name in scored if name not in rows]
    if absent:
        raise KittiFormatError(
            predicted.path,
            f"names {len(absent)} of the {len(scored)} images scored on none of its {predicted.lines} lines, the first "
            f"{absent[0]}: the predictions were made for other images",
        )
    return [rows[name] for name in scored]


@dataclass(frozen=True)
class PredictionFile:
    """Another method's predictions: the ``.npy``, ``kind`` (``disparity``: depth = 1 / value
    before scaling; ``depth``: metres), and ``split``: the split its rows follow when it is not
    the split scored (monodepth2's 697 ``eigen`` lines scored on the 652 ``eigen_benchmark``), or None."""

    path: Path
    kind: str = "disparity"
    split: Split | None = None

    def __post_init__(self) -> None:
        check_choice("prediction kind", self.kind, PREDICTION_KINDS)

    def rows(self, names: list[str], lines: list[int | None], expected: int | None) -> tuple[np.ndarray, list[int]]:
        """The file's maps and the row of each image scored (``names``, at ``lines`` of the split
        scored, of ``expected`` lines)."""
        if self.split is None:
            preds, rows = read_predictions(self.path, expected), list(lines)
        else:
            preds = read_predictions(self.path, self.split.lines, f"--predictions-split {self.split.path}")
            rows = prediction_rows(self.split, names) if len(preds) > 1 else [0] * len(names)
        return preds, [row if len(preds) > 1 else 0 for row in rows]  # one map: every image's

    def describe(self) -> dict:
        """What a report records of the predictions."""
        split = {"predictions_split": str(self.split.path)} if self.split is not None else {}
        return {"predictions": str(self.path), "kind": self.kind, **split}


def prediction_at(pred: np.ndarray, kind: str, height: int, width: int) -> np.ndarray:
    """(height, width) float32 unscaled depth ``1 / resize(inverse depth)`` (inf where it is 0) of
    an (h, w) ``disparity`` or ``depth`` map."""
    check_choice("prediction kind", kind, PREDICTION_KINDS)
    if pred.ndim != 2:
        raise ValueError(f"pred: expected (h, w), got {pred.shape}")
    with np.errstate(divide="ignore"):
        inverse = resize_dense(pred if kind == "disparity" else 1.0 / pred, height, width)
        return (1.0 / inverse).astype(np.float32)


def file_protocol(record: GtRecord | None, given: str | None, path: Path) -> str | None:
    """The protocol whose truth a file records it holds (None without a record), checked against
    ``--protocol`` ``given``: one of the same truth is taken, one of another refused (ValueError).
    KittiFormatError: the record names no known protocol, or another truth than that protocol's."""
    if record is None:
        return None
    if record.protocol not in PROTOCOLS or PROTOCOLS[record.protocol].truth.record() != record.truth:
        raise KittiFormatError(
            path,
            f"was exported for protocol {record.protocol!r} with truth {record.truth}; "
            f"expected one of {PROTOCOL_NAMES} with its own truth",
        )
    if given in PROTOCOLS and PROTOCOLS[given].truth.record() != record.truth:
        raise ValueError(
            f"{path} holds {record.protocol}'s truth ({PROTOCOLS[record.protocol].truth.line()}); "
            f"--protocol {given} scores {PROTOCOLS[given].truth.line()}: leave out --protocol, or export its truth"
        )
    return record.protocol


DEPTH_SCALE = 256  # KITTI's uint16 depth PNGs: value = depth (m) x 256


def zip_path(folder: Path) -> Path:
    """``<folder>.zip``."""
    return folder.with_name(folder.name + ".zip")


def check_submission_inputs(images: list[Path], folder: Path, kb_crop: bool = False) -> None:
    """Refuse, before anything runs, two images of one name or a ``folder`` that holds files
    (ValueError), or an image that is not a readable ``.png`` or (``kb_crop``) is smaller than
    the KB window (KittiFormatError)."""
    names = [p.name for p in images]
    if len(set(names)) != len(names):
        raise ValueError(
            f"two input images share a file name (e.g. {next(n for n in names if names.count(n) > 1)}): "
            "a submission names each prediction after its image"
        )
    for image in images:
        if image.suffix.lower() != ".png":
            raise KittiFormatError(image, "expected a .png test image (the server's names are the images' own)")
        header = png_header(image)
        if header is None:
            raise KittiFormatError(image, "expected a whole PNG image (its header could not be read)")
        if kb_crop:
            check_kb_size(image, header[1], header[0])
    if folder.exists() and (not folder.is_dir() or any(folder.iterdir())):
        raise ValueError(f"{folder}: not empty; a submission folder holds its predictions alone")


def submission_warnings(images: list[Path]) -> list[str]:
    """Warning lines where ``images`` are not the test set's count or names (the server's)."""
    names = sorted(p.name for p in images)
    warnings = []
    if len(names) != TEST_IMAGES:
        warnings.append(
            f"warning: {len(names)} predictions; the benchmark's test set has {TEST_IMAGES} images "
            "(the server takes them all)"
        )
    expected = [anonymous_name(i) for i in range(len(names))]
    if names != expected:
        wrong = next(n for n, e in zip(names, expected) if n != e)
        warnings.append(
            f"warning: the test images are named {expected[0]} on, in order; {wrong} is not "
            "(the predictions are named as the images given)"
        )
    return warnings


def check_submission(
    folder: Path, images: list[Path], depth_range: tuple[float, float] | None = None, zipped: Path | None = None
) -> None:
    """Refuse (KittiFormatError, naming the file) the first break of the devkit's rules: one PNG per
    image of its name and nothing else, 16-bit one-channel at its size, estimates within
    ``depth_range`` x 256 where given (a map of metres falls outside), and the zip (default
    :func:`zip_path`) holding exactly those at its root."""
    want = sorted(p.name for p in images)
    have = sorted(p.name for p in folder.iterdir())
    if have != want:
        extra, lacking = sorted(set(have) - set(want)), sorted(set(want) - set(have))
        raise KittiFormatError(
            folder,
            f"expected {len(want)} files named as the images, got {len(have)}"
            + (f"; extra {extra[:3]}" if extra else "")
            + (f"; missing {lacking[:3]}" if lacking else ""),
        )
    for image in images:
        path, size = folder / image.name, png_header(image)
        if size is None:
            raise KittiFormatError(image, "expected a whole PNG image (its header could not be read)")
        if not is_complete_depth_png(path, size[:2]):
            h = png_header(path)
            got = "an unreadable PNG" if h is None else f"{h[0]}x{h[1]}, {h[2]}-bit, colour type {h[3]}"
            raise KittiFormatError(
                path, f"expected a one-channel 16-bit PNG of its image's size {size[0]}x{size[1]}, got {got}"
            )
        if depth_range is not None:
            _check_scale(path, depth_range)
    zipped = zip_path(folder) if zipped is None else zipped
    with zipfile.ZipFile(zipped) as z:
        if sorted(z.namelist()) != want:
            raise KittiFormatError(zipped, "expected the predictions alone, at the zip's root")


def _check_scale(path: Path, depth_range: tuple[float, float]) -> None:
    """Refuse a map whose non-zero values lie outside ``depth_range`` x 256."""
    values = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    estimates = values[values > 0]
    low, high = int(np.floor(depth_range[0] * DEPTH_SCALE)), int(np.ceil(depth_range[1] * DEPTH_SCALE))
    if estimates.size and (estimates.min() < low or estimates.max() > high):
        raise KittiFormatError(
            path,
            f"values {int(estimates.min())}..{int(estimates.max())}, expected depth x {DEPTH_SCALE} within "
            f"{depth_range[0]:g}-{depth_range[1]:g} m ({low}..{high}) or 0 (no estimate)",
        )
