"""The contract between the cache reader and the trainer: what one sample holds.

A sample is a ``dict[str, torch.Tensor]`` (so the default ``collate_fn`` batches it)
with exactly these keys; shapes are per sample, a DataLoader adds the batch axis.

=============== ================ =========== ==================================================
key             shape            dtype       meaning
=============== ================ =========== ==================================================
``left``        (3, H, W)        float32     left (cam 2) RGB in [0, 1]
``right``       (3, H, W)        float32     right (cam 3) RGB in [0, 1]
``rho_left``    (1, H, W)        float32     inverse-depth target 1/Z (1/m) of the left view, 0 where none
``mask_left``   (1, H, W)        bool        where ``rho_left`` is a target
``rho_right``   (1, H, W)        float32     same for the right view
``mask_right``  (1, H, W)        bool
``bf``          ()               float32     baseline * focal length in pixels at (H, W): disparity = bf * rho
``index``       ()               int64       sample index in the cache (for provenance look-ups)
=============== ================ =========== ==================================================
"""

from __future__ import annotations

import torch

SAMPLE_KEYS = ("left", "right", "rho_left", "mask_left", "rho_right", "mask_right", "bf", "index")


def check_sample(sample: dict[str, torch.Tensor], height: int, width: int) -> None:
    """Raise ValueError if ``sample`` does not follow the contract (unbatched)."""
    missing = [k for k in SAMPLE_KEYS if k not in sample]
    if missing:
        raise ValueError(f"sample: missing keys {missing}; expected {list(SAMPLE_KEYS)}")
    expected = {
        "left": ((3, height, width), torch.float32),
        "right": ((3, height, width), torch.float32),
        "rho_left": ((1, height, width), torch.float32),
        "mask_left": ((1, height, width), torch.bool),
        "rho_right": ((1, height, width), torch.float32),
        "mask_right": ((1, height, width), torch.bool),
        "bf": ((), torch.float32),
        "index": ((), torch.int64),
    }
    for key, (shape, dtype) in expected.items():
        value = sample[key]
        if tuple(value.shape) != shape or value.dtype != dtype:
            raise ValueError(f"sample[{key!r}]: expected {shape} {dtype}, got {tuple(value.shape)} {value.dtype}")
