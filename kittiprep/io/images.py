"""Image files: KITTI's 8-bit PNGs (or ``.jpg`` conversions), uint16 depth PNGs (metres =
value / 256, 0 = none), depth ``.npz``; headers read without decoding."""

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
    """(H, W, 3) uint8 RGB."""
    image = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if image is None:
        raise KittiFormatError(path, "image is missing or unreadable")
    return cv2.cvtColor(image, cv2.COLOR_BGR2RGB)


def write_rgb(path: str | Path, rgb: np.ndarray) -> None:
    if rgb.dtype != np.uint8 or rgb.ndim != 3 or rgb.shape[2] != 3:
        raise ValueError(f"rgb: expected (H, W, 3) uint8, got {rgb.shape} {rgb.dtype}")
    _atomic_imwrite(Path(path), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))


def write_gray(path: str | Path, gray: np.ndarray) -> None:
    if gray.dtype != np.uint8 or gray.ndim != 2:
        raise ValueError(f"gray: expected (H, W) uint8, got {gray.shape} {gray.dtype}")
    _atomic_imwrite(Path(path), gray)


def encode_depth(depth: np.ndarray) -> np.ndarray:
    """Encode metric depth (0 or non-finite = none) as KITTI uint16 (value = depth * 256)."""
    depth = np.asarray(depth, dtype=np.float32)
    flat = depth.ravel()
    idx = np.flatnonzero(flat > 0)  # NaN compares False: no measurement; work on the sparse measured pixels
    values = np.clip(np.rint(flat[idx] * np.float32(DEPTH_SCALE)), 1, 65535)  # +inf -> 65535, tiny -> 1
    out = np.zeros(depth.size, dtype=np.uint16)
    out[idx] = values.astype(np.uint16)
    return out.reshape(depth.shape)


def _check_size(path: str | Path, image: np.ndarray, expected_size: tuple[int, int] | None) -> np.ndarray:
    if expected_size is not None and (image.shape[1], image.shape[0]) != tuple(expected_size):
        raise KittiFormatError(
            path, f"expected size {expected_size[0]}x{expected_size[1]}, got {image.shape[1]}x{image.shape[0]}"
        )
    return image


def _read_single_channel(path: str | Path, dtype: type, expected_size: tuple[int, int] | None, what: str) -> np.ndarray:
    raw = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if raw is None:
        raise KittiFormatError(path, f"{what} is missing or unreadable")
    if raw.dtype != dtype or raw.ndim != 2:
        raise KittiFormatError(
            path, f"expected a single-channel {np.dtype(dtype).name} PNG, got {raw.dtype} with shape {raw.shape}"
        )
    return _check_size(path, raw, expected_size)


def read_depth_png(path: str | Path, expected_size: tuple[int, int] | None = None) -> np.ndarray:
    """(H, W) float32 metres of a uint16 depth PNG (KittiFormatError: unreadable, wrong dtype or
    ``(width, height)``)."""
    raw = _read_single_channel(path, np.uint16, expected_size, "depth map")
    return raw.astype(np.float32) / np.float32(DEPTH_SCALE)


def write_depth_png(path: str | Path, depth: np.ndarray) -> None:
    if np.ndim(depth) != 2:
        raise ValueError(f"depth: expected (H, W), got shape {np.shape(depth)}")
    # No PNG row filter: smaller and faster for sparse maps than the default (bench/results/projection.md).
    _atomic_imwrite(Path(path), encode_depth(depth), (cv2.IMWRITE_PNG_FILTER, cv2.IMWRITE_PNG_FILTER_NONE))


def save_npz(path: str | Path, **arrays: np.ndarray) -> None:
    """``np.savez_compressed``, atomically (the temporary is pid-named, no ``*.npz`` match)."""
    buffer = io.BytesIO()
    np.savez_compressed(buffer, **arrays)
    write_bytes_atomic(path, buffer.getvalue())


def write_depth_npz(path: str | Path, depth: np.ndarray) -> None:
    """Metric depth as float32 ``depth`` in an ``.npz`` (0 = none), atomically."""
    if np.ndim(depth) != 2:
        raise ValueError(f"depth: expected (H, W), got shape {np.shape(depth)}")
    save_npz(path, depth=np.asarray(depth, dtype=np.float32))


def read_depth_npz(path: str | Path, expected_size: tuple[int, int] | None = None) -> np.ndarray:
    try:
        with np.load(path) as data:
            depth = data["depth"]
    except (OSError, KeyError, ValueError) as exc:
        raise KittiFormatError(path, f"not a readable depth .npz ({exc})") from None
    if depth.dtype != np.float32 or depth.ndim != 2:
        raise KittiFormatError(path, f"expected (H, W) float32 depth, got {depth.dtype} with shape {depth.shape}")
    return _check_size(path, depth, expected_size)


_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
_PNG_END = b"\x00\x00\x00\x00IEND\xaeB`\x82"


def png_header(path: str | Path) -> tuple[int, int, int, int] | None:
    """``(width, height, bit_depth, colour_type)`` of a whole PNG (38 bytes read), else None."""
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
    """``(width, height, precision, components)`` of a JPEG with SOI, start of frame and EOI, else
    None. Walks the marker segments to the first SOF: OpenCV cannot read a header alone, and
    Pillow would be slower and a further dependency."""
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
    """``(width, height, is_8_bit_colour)`` of a ``.png`` or ``.jpg`` (by suffix), or None (not whole)."""
    if Path(path).suffix.lower() == ".png":
        header = png_header(path)
        return None if header is None else (header[0], header[1], header[2] == 8 and header[3] in (2, 6))
    header = jpeg_header(path)
    return None if header is None else (header[0], header[1], header[2] == 8 and header[3] == 3)


def is_complete_depth_png(path: str | Path, size: tuple[int, int]) -> bool:
    """Whether a file is a whole uint16 grey PNG of ``(width, height)``."""
    return png_header(path) == (size[0], size[1], 16, 0)


def read_gray(path: str | Path, expected_size: tuple[int, int] | None = None) -> np.ndarray:
    """(H, W) uint8 of a single-channel PNG (KittiFormatError as :func:`read_depth_png`)."""
    return _read_single_channel(path, np.uint8, expected_size, "image")


# monodepth2's instructions convert KITTI's PNGs with ImageMagick:
# ``convert -quality 92 -sampling-factor 2x2,1x1,1x1 {.}.png {.}.jpg && rm {}``.
JPEG_QUALITY = 92


def png_to_jpeg(png: str | Path, quality: int = JPEG_QUALITY) -> Path:
    """The ``.jpg`` written beside an 8-bit PNG as monodepth2 converts (4:2:0), atomically; the PNG removed."""
    png = Path(png)
    image = cv2.imread(str(png), cv2.IMREAD_UNCHANGED)
    if image is None or image.dtype != np.uint8:
        raise KittiFormatError(png, "expected a readable 8-bit PNG to convert")
    params = [cv2.IMWRITE_JPEG_QUALITY, quality, cv2.IMWRITE_JPEG_SAMPLING_FACTOR, cv2.IMWRITE_JPEG_SAMPLING_FACTOR_420]
    ok, encoded = cv2.imencode(".jpg", image, params)
    if not ok:
        raise OSError(f"{png}: OpenCV could not encode the image as JPEG")
    jpg = png.with_suffix(".jpg")
    write_bytes_atomic(jpg, encoded.tobytes())
    png.unlink()
    return jpg
