"""Serve a dataset's samples at another resolution (e.g. a 256 x 512 cache trained at 128 x 256).

The computations are :mod:`kitbase.resize`'s, the cache stage's own rules:

* Images: area averaging (``cv2.INTER_AREA``), 8-bit in, 8-bit out.
* Sparse targets are never interpolated (that would blend a depth with empty pixels):
  they follow the rule the cache's targets were resized with (its ``target_resize``
  attribute, ``cache --target-resize``): ``zbuffer`` moves every valid pixel to the
  output pixel containing its centre and keeps the nearest surface per output pixel,
  ``nearest`` samples the pixel containing each output pixel's centre.
* ``bf`` (disparity per unit inverse depth, in pixels) scales with the width.
"""

from __future__ import annotations

import torch
from torch import Tensor
from torch.utils.data import Dataset

from kitbase.resize import DEFAULT_TARGET_RESIZE, check_target_resize, resize_image_chw, resize_sparse_inverse


def resize_image(image: Tensor, height: int, width: int) -> Tensor:
    """(3, H, W) uint8 image -> (3, height, width) uint8 (area averaging, :func:`kitbase.resize.resize_rgb`)."""
    if image.dtype != torch.uint8 or image.ndim != 3:
        raise ValueError(f"image: expected (3, H, W) torch.uint8, got {tuple(image.shape)} {image.dtype}")
    if tuple(image.shape[-2:]) == (height, width):
        return image
    return torch.from_numpy(resize_image_chw(image.numpy(), height, width))


def resize_sparse(rho: Tensor, height: int, width: int, rule: str) -> Tensor:
    """Resample a sparse (1, H, W) inverse-depth target by ``rule`` without interpolating it.

    Args:
        rho: (1, H, W) float32 inverse depth, 0 (or non-finite) where there is no target.
        height, width: output size.
        rule: ``"zbuffer"`` or ``"nearest"`` (:func:`kitbase.resize.resize_sparse_inverse`).

    Returns:
        (1, height, width) float32 target, 0 where there is none.
    """
    if rho.ndim != 3 or rho.shape[0] != 1:
        raise ValueError(f"rho: expected (1, H, W), got {tuple(rho.shape)}")
    if tuple(rho.shape[-2:]) == (height, width):
        return rho
    return torch.from_numpy(resize_sparse_inverse(rho[0].numpy(), height, width, rule))[None]


class ResizedDataset(Dataset):
    """A contract-following dataset (see :mod:`semidepth.data.sample`) served at ``height`` x ``width``.

    Args:
        base: the dataset; its samples all have one size.
        height, width: the output size.
        target_resize: the sparse targets' rule; None: the base's ``target_resize``
            attribute (a cache's, as recorded at build time), else ``"zbuffer"``.
        source_size: the base's sample (height, width), where known (a run records it).
    """

    def __init__(
        self,
        base: Dataset,
        height: int,
        width: int,
        target_resize: str | None = None,
        source_size: tuple[int, int] | None = None,
    ) -> None:
        if int(height) < 1 or int(width) < 1:
            raise ValueError(f"ResizedDataset: expected height, width >= 1, got {height} x {width}")
        self.base = base
        self.source_size = source_size
        self.height, self.width = int(height), int(width)
        rule = target_resize if target_resize is not None else getattr(base, "target_resize", DEFAULT_TARGET_RESIZE)
        self.target_resize = check_target_resize(rule)

    def __len__(self) -> int:
        return len(self.base)  # type: ignore[arg-type]

    def __getitem__(self, index: int) -> dict[str, Tensor]:
        sample = self.base[index]
        w = sample["left"].shape[-1]
        out = dict(sample)
        for view in ("left", "right"):
            out[view] = resize_image(sample[view], self.height, self.width)
            out[f"rho_{view}"] = resize_sparse(sample[f"rho_{view}"], self.height, self.width, self.target_resize)
        out["bf"] = sample["bf"] * (self.width / w)
        return out
