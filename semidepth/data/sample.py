"""The contract between the cache reader and the trainer: what one sample holds.

A sample is a ``dict[str, torch.Tensor]`` with exactly these keys (a DataLoader adds the batch
axis). Images stay 8-bit and there is no mask (a target is wherever ``rho != 0``), so a sample is
1.75 MiB at 256 x 512 instead of 4.25 MiB (``bench/results/train_speed.md``).

=============== ================ =========== ==================================================
key             shape            dtype       meaning
=============== ================ =========== ==================================================
``left``        (3, H, W)        uint8       left (cam 2) RGB, 0..255
``right``       (3, H, W)        uint8       right (cam 3) RGB, 0..255
``rho_left``    (1, H, W)        float32     inverse-depth target 1/Z (1/m) of the left view; 0 where none
``rho_right``   (1, H, W)        float32     same for the right view
``bf``          ()               float32     baseline * focal length in pixels at (H, W): disparity = bf * rho
``index``       ()               int64       sample index in the cache (for provenance look-ups)
=============== ================ =========== ==================================================

On the device, :func:`semidepth.data.device.to_device` makes images float32 and adds the masks.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch.utils.data import Dataset, default_collate

SAMPLE_KEYS = ("left", "right", "rho_left", "rho_right", "bf", "index")
IMAGE_KEYS = ("left", "right")
TARGET_KEYS = ("rho_left", "rho_right")
MASK_OF = {"rho_left": "mask_left", "rho_right": "mask_right"}


def check_sample(sample: dict[str, torch.Tensor], height: int, width: int) -> None:
    """Raise ValueError if ``sample`` does not follow the contract (unbatched)."""
    missing = [k for k in SAMPLE_KEYS if k not in sample]
    if missing:
        raise ValueError(f"sample: missing keys {missing}; expected {list(SAMPLE_KEYS)}")
    extra = sorted(set(sample) - set(SAMPLE_KEYS))
    if extra:
        raise ValueError(f"sample: unexpected keys {extra}; expected exactly {list(SAMPLE_KEYS)}")
    expected = {k: ((3, height, width), torch.uint8) for k in IMAGE_KEYS}
    expected |= {k: ((1, height, width), torch.float32) for k in TARGET_KEYS}
    expected |= {"bf": ((), torch.float32), "index": ((), torch.int64)}
    for key, (shape, dtype) in expected.items():
        value = sample[key]
        if tuple(value.shape) != shape or value.dtype != dtype:
            raise ValueError(f"sample[{key!r}]: expected {shape} {dtype}, got {tuple(value.shape)} {value.dtype}")
    for key in TARGET_KEYS:
        if bool((sample[key] < 0).any()) or not bool(torch.isfinite(sample[key]).all()):
            raise ValueError(f"sample[{key!r}]: inverse depths must be finite and >= 0 (0 = no target)")


def to_uint8(image: torch.Tensor) -> torch.Tensor:
    """A float image in [0, 1] as the contract's 8-bit image (rounded, clipped)."""
    return (image.clamp(0, 1) * 255).round_().to(torch.uint8)


def to_float(image: torch.Tensor) -> torch.Tensor:
    """The contract's 8-bit image (any device, any leading shape) as float32 in [0, 1]."""
    return image.to(torch.float32).div_(255)


class IndexBatches(Dataset):
    """A contract dataset indexed by lists: ``batches[[i, j, ...]]`` is the collated batch, for
    ``DataLoader(IndexBatches(ds), batch_size=None, sampler=BatchSampler(...))``. A dataset with
    ``reads_batches = True`` (the cache reader) fills the batch itself, in shared memory inside a
    worker, without the default collate's stacking copy; any other's samples are stacked."""

    def __init__(self, base: Dataset) -> None:
        self.base = base

    def __len__(self) -> int:
        return len(self.base)  # type: ignore[arg-type]

    def __getitem__(self, indices: Sequence[int]) -> dict[str, torch.Tensor]:
        if getattr(self.base, "reads_batches", False):
            return self.base[list(indices)]
        return default_collate([self.base[int(i)] for i in indices])
