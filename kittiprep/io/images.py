"""Image files: KITTI's 8-bit PNGs (or their ``.jpg`` conversions) and the depth benchmark's
uint16 depth PNGs; their headers read without decoding (:func:`png_header`, :func:`jpeg_header`).

Depth PNG encoding (KITTI depth benchmark): uint16, depth in metres = value / 256,
0 = no measurement.
"""

from __future__ import annotations

import io
import os
from pathlib import Path

import cv2
import numpy as np

from kitbase.atomic import write_bytes_atomic
from kitbase.errors import KittiFormatError

DEPTH_SCALE = 256.0


def _atomic_imwrite(path: Path, image: np.ndarray, params: tuple[int, ...] = ()) -> None:
    ok, encoded = cv2.imencode(".png", image, list(params))
    if not ok:
        raise OSError(f"{path}: OpenCV could not encode the image")
    write_bytes_atomic(path, encoded.tobytes())


def read_rgb(path: str | Path) -> np.ndarray:
    """Read a colour image as (H, W, 3) uint8 RGB."""
    image = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if image is None:
        raise KittiFormatError(path, "image is missing or unreadable")
    return cv2.cvtColor(image, cv2.COLOR_BGR2RGB)


def write_rgb(path: str | Path, rgb: np.ndarray) -> None:
    """Write (H, W, 3) uint8 RGB as PNG, atomically."""
    if rgb.dtype != np.uint8 or rgb.ndim != 3 or rgb.shape[2] != 3:
        raise ValueError(f"rgb: expected (H, W, 3) uint8, got {rgb.shape} {rgb.dtype}")
    _atomic_imwrite(Path(path), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))


def write_gray(path: str | Path, gray: np.ndarray) -> None:
    """Write (H, W) uint8 as a grey PNG, atomically."""
    if gray.dtype != np.uint8 or gray.ndim != 2:
        raise ValueError(f"gray: expected (H, W) uint8, got {gray.shape} {gray.dtype}")
    _atomic_imwrite(Path(path), gray)


def encode_depth(depth: np.ndarray) -> np.ndarray:
    """Encode metric depth (0 or non-finite = none) as KITTI uint16 (value = depth * 256)."""
    depth = np.asarray(depth, dtype=np.float32)
    flat = depth.ravel()
    idx = np.flatnonzero(flat > 0)  # NaN compares False: no measurement
    # Work on the measured pixels only: the maps are sparse (4-20% filled).
    values = np.clip(np.rint(flat[idx] * np.float32(DEPTH_SCALE)), 1, 65535)  # +inf -> 65535, tiny -> 1
    out = np.zeros(depth.size, dtype=np.uint16)
    out[idx] = values.astype(np.uint16)
    return out.reshape(depth.shape)


def _read_single_channel(path: str | Path, dtype: type, expected_size: tuple[int, int] | None, what: str) -> np.ndarray:
    raw = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if raw is None:
        raise KittiFormatError(path, f"{what} is missing or unreadable")
    if raw.dtype != dtype or raw.ndim != 2:
        raise KittiFormatError(
            path, f"expected a single-channel {np.dtype(dtype).name} PNG, got {raw.dtype} with shape {raw.shape}"
        )
    if expected_size is not None and (raw.shape[1], raw.shape[0]) != tuple(expected_size):
        raise KittiFormatError(
            path, f"expected size {expected_size[0]}x{expected_size[1]}, got {raw.shape[1]}x{raw.shape[0]}"
        )
    return raw


def read_depth_png(path: str | Path, expected_size: tuple[int, int] | None = None) -> np.ndarray:
    """Read a KITTI depth PNG.

    Args:
        path: uint16 PNG.
        expected_size: ``(width, height)`` to check, or None.

    Returns:
        (H, W) float32 depth in metres, 0 where there is no measurement.

    Raises:
        KittiFormatError: missing/unreadable file, wrong dtype or size.
    """
    return _read_single_channel(path, np.uint16, expected_size, "depth map").astype(np.float32) / np.float32(
        DEPTH_SCALE
    )


def write_depth_png(path: str | Path, depth: np.ndarray) -> None:
    """Write metric depth as a KITTI uint16 depth PNG, atomically."""
    if np.ndim(depth) != 2:
        raise ValueError(f"depth: expected (H, W), got shape {np.shape(depth)}")
    # No PNG row filter: smaller and faster for sparse maps than the default (bench/results/projection.md).
    _atomic_imwrite(Path(path), encode_depth(depth), (cv2.IMWRITE_PNG_FILTER, cv2.IMWRITE_PNG_FILTER_NONE))


def write_depth_npz(path: str | Path, depth: np.ndarray) -> None:
    """Write metric depth as float32 ``depth`` in an ``.npz`` (0 = none), atomically."""
    if np.ndim(depth) != 2:
        raise ValueError(f"depth: expected (H, W), got shape {np.shape(depth)}")
    path = Path(path)
    buffer = io.BytesIO()
    np.savez_compressed(buffer, depth=np.asarray(depth, dtype=np.float32))
    write_bytes_atomic(path, buffer.getvalue())


def read_depth_npz(path: str | Path, expected_size: tuple[int, int] | None = None) -> np.ndarray:
    """Read a depth ``.npz`` written by :func:`write_depth_npz` -> (H, W) float32."""
    try:
        with np.load(path) as data:
            depth = data["depth"]
    except (OSError, KeyError, ValueError) as exc:
        raise KittiFormatError(path, f"not a readable depth .npz ({exc})") from None
    if depth.dtype != np.float32 or depth.ndim != 2:
        raise KittiFormatError(path, f"expected (H, W) float32 depth, got {depth.dtype} with shape {depth.shape}")
    if expected_size is not None and (depth.shape[1], depth.shape[0]) != tuple(expected_size):
        raise KittiFormatError(
            path, f"expected size {expected_size[0]}x{expected_size[1]}, got {depth.shape[1]}x{depth.shape[0]}"
        )
    return depth


_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
_PNG_END = b"\x00\x00\x00\x00IEND\xaeB`\x82"


def png_header(path: str | Path) -> tuple[int, int, int, int] | None:
    """``(width, height, bit_depth, colour_type)`` of a PNG whose signature, IHDR and IEND
    trailer are in place, else None (missing, truncated or not a PNG).

    Reads 38 bytes, so a resumed run can check thousands of finished files without
    decoding them.
    """
    try:
        with open(path, "rb") as fh:
            head = fh.read(26)
            fh.seek(-12, os.SEEK_END)
            tail = fh.read(12)
    except OSError:
        return None
    if len(head) < 26 or head[:8] != _PNG_SIGNATURE or head[12:16] != b"IHDR" or tail != _PNG_END:
        return None
    return int.from_bytes(head[16:20], "big"), int.from_bytes(head[20:24], "big"), head[24], head[25]


_JPEG_SOF = frozenset(range(0xC0, 0xD0)) - {0xC4, 0xC8, 0xCC}  # start-of-frame markers (not DHT, JPG, DAC)
_JPEG_NO_LENGTH = frozenset(range(0xD0, 0xD8)) | {0x01}  # RSTn, TEM: markers without a length field


def jpeg_header(path: str | Path) -> tuple[int, int, int, int] | None:
    """``(width, height, precision, components)`` of a JPEG whose SOI, start-of-frame segment
    and EOI trailer are in place, else None (missing, truncated or not a JPEG).

    Walks the marker segments from the start of the file to the first SOF (usually within
    the first kilobyte: the APPn segments before it are skipped by their length, not read).
    Hand-written because neither OpenCV (no header-only read) nor the standard library
    reads JPEG headers; Pillow's lazy ``Image.open`` does, at about 3x the cost (70 against
    25 us per 1242 x 375 file, page cache warm) and as a further dependency.
    """
    try:
        with open(path, "rb") as fh:
            fh.seek(-2, os.SEEK_END)
            if fh.read(2) != b"\xff\xd9":
                return None
            fh.seek(0)
            if fh.read(2) != b"\xff\xd8":
                return None
            while True:
                marker = fh.read(2)
                while len(marker) == 2 and marker[0] == 0xFF and marker[1] == 0xFF:  # fill bytes
                    marker = marker[1:] + fh.read(1)
                if len(marker) < 2 or marker[0] != 0xFF:
                    return None
                if marker[1] in _JPEG_NO_LENGTH:
                    continue
                length = fh.read(2)
                if len(length) < 2:
                    return None
                size = int.from_bytes(length, "big")
                if marker[1] in _JPEG_SOF:
                    body = fh.read(6)
                    if len(body) < 6:
                        return None
                    return int.from_bytes(body[3:5], "big"), int.from_bytes(body[1:3], "big"), body[0], body[5]
                if marker[1] in (0xD9, 0xDA) or size < 2:  # EOI or scan data before any frame header
                    return None
                fh.seek(size - 2, os.SEEK_CUR)
    except OSError:
        return None


def colour_image_header(path: str | Path) -> tuple[int, int, bool] | None:
    """``(width, height, is_8_bit_colour)`` from a ``.png`` or ``.jpg`` image's header (by its
    suffix), or None where the file is missing, truncated or not of its kind."""
    if Path(path).suffix.lower() == ".png":
        header = png_header(path)
        return None if header is None else (header[0], header[1], header[2] == 8 and header[3] in (2, 6))
    header = jpeg_header(path)
    return None if header is None else (header[0], header[1], header[2] == 8 and header[3] == 3)


def is_complete_depth_png(path: str | Path, size: tuple[int, int]) -> bool:
    """Whether a file is a whole uint16 grey PNG of ``(width, height)`` (see :func:`png_header`)."""
    return png_header(path) == (size[0], size[1], 16, 0)


def read_gray(path: str | Path, expected_size: tuple[int, int] | None = None) -> np.ndarray:
    """Read a single-channel uint8 PNG (e.g. occlusion flags) -> (H, W) uint8.

    Raises:
        KittiFormatError: missing/unreadable file, wrong dtype or size.
    """
    return _read_single_channel(path, np.uint8, expected_size, "image")


# monodepth2's instructions convert KITTI's PNGs with ImageMagick:
# ``convert -quality 92 -sampling-factor 2x2,1x1,1x1 {.}.png {.}.jpg && rm {}``.
JPEG_QUALITY = 92


def png_to_jpeg(png: str | Path, quality: int = JPEG_QUALITY) -> Path:
    """Convert an 8-bit PNG the way monodepth2 tells its users to (JPEG quality 92, 4:2:0
    chroma), writing ``<name>.jpg`` beside it atomically and then removing the PNG.

    Returns:
        The ``.jpg`` path.

    Raises:
        KittiFormatError: the PNG is missing or unreadable.
    """
    png = Path(png)
    image = cv2.imread(str(png), cv2.IMREAD_UNCHANGED)
    if image is None or image.dtype != np.uint8:
        raise KittiFormatError(png, "expected a readable 8-bit PNG to convert")
    ok, encoded = cv2.imencode(
        ".jpg",
        image,
        [cv2.IMWRITE_JPEG_QUALITY, quality, cv2.IMWRITE_JPEG_SAMPLING_FACTOR, cv2.IMWRITE_JPEG_SAMPLING_FACTOR_420],
    )
    if not ok:
        raise OSError(f"{png}: OpenCV could not encode the image as JPEG")
    jpg = png.with_suffix(".jpg")
    write_bytes_atomic(jpg, encoded.tobytes())
    png.unlink()
    return jpg
