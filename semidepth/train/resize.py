"""Serve a dataset's samples at another resolution (e.g. a 256 x 512 cache trained at 128 x 256).

* Images: area averaging when both sizes divide exactly (Monodepth's ``resize_area``),
  antialiased bilinear otherwise; 8-bit images come back 8-bit (rounded).
* Sparse targets are never interpolated (that would blend a depth with empty pixels):
  every valid pixel moves to the output pixel containing its centre and each output
  pixel keeps the nearest surface that lands on it (a z-buffer), the rule
  ``kittiprep cache`` uses.
* ``bf`` (disparity per unit inverse depth, in pixels) scales with the width.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor
from torch.utils.data import Dataset

from semidepth.data.sample import to_float, to_uint8


def resize_image(image: Tensor, height: int, width: int) -> Tensor:
    """(C, H, W) image -> (C, height, width) (area for exact reductions, antialiased bilinear otherwise).

    A uint8 image is resized in float32 and rounded back to uint8; a float image stays float.
    """
    h, w = image.shape[-2:]
    if (h, w) == (height, width):
        return image
    x = to_float(image) if image.dtype == torch.uint8 else image
    if h % height == 0 and w % width == 0:
        out = F.interpolate(x[None], size=(height, width), mode="area")[0]
    else:
        out = F.interpolate(x[None], size=(height, width), mode="bilinear", align_corners=False, antialias=True)[0]
    return to_uint8(out) if image.dtype == torch.uint8 else out


def resize_sparse(rho: Tensor, mask: Tensor, height: int, width: int) -> tuple[Tensor, Tensor]:
    """Resample a sparse (1, H, W) inverse-depth target without interpolating it.

    Each valid pixel (r, c) goes to the output pixel containing its centre,
    ``(floor((r + 0.5) * height / H), floor((c + 0.5) * width / W))``; where several land
    on one output pixel the largest inverse depth (the nearest surface) is kept. An output
    pixel is valid exactly when a valid pixel lands on it (the rule of kittiprep's cache).

    Args:
        rho: (1, H, W) inverse depth (any value where ``mask`` is False).
        mask: (1, H, W) bool validity.
        height, width: output size.

    Returns:
        (1, height, width) target (0 where invalid) and (1, height, width) bool mask.
    """
    h, w = rho.shape[-2:]
    if (h, w) == (height, width):
        return rho, mask
    rows = ((2 * torch.arange(h) + 1) * height) // (2 * h)
    cols = ((2 * torch.arange(w) + 1) * width) // (2 * w)
    flat = (rows.view(h, 1) * width + cols.view(1, w)).reshape(-1)
    valid = mask.reshape(-1)
    best = torch.full((height * width,), -torch.inf, dtype=rho.dtype)
    best.scatter_reduce_(0, flat[valid], rho.reshape(-1)[valid], reduce="amax")
    out_mask = torch.isfinite(best)
    out = torch.where(out_mask, best, torch.zeros_like(best))
    return out.view(1, height, width), out_mask.view(1, height, width)


class ResizedDataset(Dataset):
    """A contract-following dataset (see :mod:`semidepth.data.sample`) served at ``height`` x ``width``.

    Args:
        base: the dataset; its samples all have one size.
        height, width: the output size.
    """

    def __init__(self, base: Dataset, height: int, width: int) -> None:
        self.base = base
        self.height, self.width = height, width

    def __len__(self) -> int:
        return len(self.base)  # type: ignore[arg-type]

    def __getitem__(self, index: int) -> dict[str, Tensor]:
        sample = self.base[index]
        w = sample["left"].shape[-1]
        out = dict(sample)
        out["left"] = resize_image(sample["left"], self.height, self.width)
        out["right"] = resize_image(sample["right"], self.height, self.width)
        for view in ("left", "right"):
            rho = sample[f"rho_{view}"]
            out[f"rho_{view}"], _ = resize_sparse(rho, rho > 0, self.height, self.width)
        out["bf"] = sample["bf"] * (self.width / w)
        return out
