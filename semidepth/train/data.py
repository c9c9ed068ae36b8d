"""The samples a step takes: their order, Monodepth's augmentation, and the resize of samples of
another size than the run's.

Epoch ``e`` visits the samples in the order ``default_rng([seed, e]).permutation(N)``, cut into
global batches of ``batch_size`` (the tail is left out). With ``world_size`` processes, global
batch k is split into consecutive per-process slices, so one optimiser step sees the same samples
whatever the number of processes. A resumed run starts an epoch at any batch.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor
from torch.utils.data import Dataset, Sampler

from kitbase.resize import DEFAULT_TARGET_RESIZE, check_target_resize, resize_image_chw, resize_sparse_inverse
from semidepth.train.config import AugmentConfig


class ResumableSampler(Sampler[int]):
    """Seeded per-epoch permutation of ``num_samples``, split across processes, startable at any batch;
    for ``DataLoader(dataset, batch_size=sampler.local_batch_size, sampler=sampler, drop_last=True)``.

    Raises:
        ValueError: fewer samples than a batch, or a batch that does not split evenly.
    """

    def __init__(self, num_samples: int, batch_size: int, seed: int = 0, rank: int = 0, world_size: int = 1) -> None:
        if world_size < 1 or not 0 <= rank < world_size:
            raise ValueError(f"rank {rank} / world_size {world_size}: expected 0 <= rank < world_size")
        if batch_size < 1 or batch_size % world_size:
            raise ValueError(
                f"batch_size {batch_size}: must be a positive multiple of the number of processes ({world_size})"
            )
        if num_samples < batch_size:
            raise ValueError(f"the dataset has {num_samples} samples, fewer than one batch of {batch_size}")
        self.num_samples, self.batch_size, self.seed = num_samples, batch_size, seed
        self.rank, self.world_size = rank, world_size
        self.local_batch_size = batch_size // world_size
        self.batches_per_epoch = num_samples // batch_size
        self.epoch = self.start_batch = 0

    def set_epoch(self, epoch: int, start_batch: int = 0) -> None:
        """Iterate ``epoch`` from global batch ``start_batch`` (0 .. batches_per_epoch) on."""
        if epoch < 0 or not 0 <= start_batch <= self.batches_per_epoch:
            raise ValueError(
                f"epoch {epoch}, start_batch {start_batch}: expected epoch >= 0 and 0 <= start_batch <= "
                f"{self.batches_per_epoch}"
            )
        self.epoch, self.start_batch = epoch, start_batch

    def permutation(self, epoch: int) -> np.ndarray:
        """The full visiting order of ``epoch`` (all processes), (N,) int64."""
        return np.random.default_rng([int(self.seed), int(epoch)]).permutation(self.num_samples)

    def batch_indices(self, epoch: int, batch: int) -> np.ndarray:
        """The samples this process takes in global batch ``batch`` of ``epoch``."""
        start = batch * self.batch_size + self.rank * self.local_batch_size
        return self.permutation(epoch)[start : start + self.local_batch_size]

    def __iter__(self) -> Iterator[int]:
        order = self.permutation(self.epoch)[: self.batches_per_epoch * self.batch_size]
        slices = order.reshape(self.batches_per_epoch, self.world_size, self.local_batch_size)
        return iter(slices[self.start_batch :, self.rank].ravel().tolist())

    def __len__(self) -> int:
        return (self.batches_per_epoch - self.start_batch) * self.local_batch_size


# Monodepth's training augmentation, applied to a batch on the training device (after uint8 -> float).
_VIEW_PAIRS = (("left", "right"), ("rho_left", "rho_right"), ("mask_left", "mask_right"))


@dataclass(frozen=True)
class AugmentParams:
    """The random choices for B samples (CPU tensors): (B,) ``flip`` (mirror and swap the views),
    (B,) ``gamma`` and ``brightness``, (B, 3) ``colour`` factors (1 where no photometric shift)."""

    flip: Tensor
    gamma: Tensor
    brightness: Tensor
    colour: Tensor


def draw_params(config: AugmentConfig, seed: int, epoch: int, indices: Sequence[int]) -> AugmentParams:
    """Draw each sample's augmentation from ``default_rng([seed, epoch, index])`` (identity when not
    ``config.enabled``). Every sample consumes the same seven numbers in the same order (flip,
    apply, gamma, brightness, 3 colours) whatever the config, so changing a probability does not
    reshuffle the other choices."""
    n = len(indices)
    flip = np.zeros(n, dtype=bool)
    gamma, brightness, colour = np.ones(n), np.ones(n), np.ones((n, 3))
    if config.enabled:
        for i, index in enumerate(indices):
            rng = np.random.default_rng([int(seed), int(epoch), int(index)])
            u_flip, u_apply = rng.random(2)
            g = rng.uniform(*config.gamma)
            b = rng.uniform(*config.brightness)
            c = rng.uniform(*config.colour, size=3)
            flip[i] = u_flip < config.flip_probability
            if u_apply < config.probability:
                gamma[i], brightness[i], colour[i] = g, b, c
    return AugmentParams(torch.from_numpy(flip), *(torch.from_numpy(a).float() for a in (gamma, brightness, colour)))


def augment_batch(batch: dict[str, Tensor], params: AugmentParams) -> dict[str, Tensor]:
    """Apply ``params`` to a device batch (:mod:`semidepth.data.device`); returns a new dict with the
    same keys, shapes, dtypes and device."""
    out = dict(batch)
    device = batch["left"].device
    if bool(params.flip.any()):
        sel = params.flip.to(device).view(-1, 1, 1, 1)
        for a, b in _VIEW_PAIRS:
            xa, xb = batch[a], batch[b]
            out[a] = torch.where(sel, xb.flip(-1), xa)
            out[b] = torch.where(sel, xa.flip(-1), xb)
    shifted = (params.gamma != 1) | (params.brightness != 1) | (params.colour != 1).any(dim=1)
    if bool(shifted.any()):
        dtype = batch["left"].dtype
        gamma = params.gamma.to(device, dtype).view(-1, 1, 1, 1)
        scale = (params.brightness.view(-1, 1) * params.colour).to(device, dtype).view(-1, 3, 1, 1)
        for key in ("left", "right"):
            out[key] = (out[key].clamp(min=0) ** gamma * scale).clamp(0.0, 1.0)
    return out


# Serve a dataset's samples at another resolution (e.g. a 256 x 512 cache trained at 128 x 256).
def resize_image(image: Tensor, height: int, width: int) -> Tensor:
    """(3, H, W) uint8 image -> (3, height, width) uint8 (area averaging, :func:`kitbase.resize.resize_rgb`)."""
    if image.dtype != torch.uint8 or image.ndim != 3:
        raise ValueError(f"image: expected (3, H, W) torch.uint8, got {tuple(image.shape)} {image.dtype}")
    if tuple(image.shape[-2:]) == (height, width):
        return image
    return torch.from_numpy(resize_image_chw(image.numpy(), height, width))


def resize_sparse(rho: Tensor, height: int, width: int, rule: str) -> Tensor:
    """Resample a sparse (1, H, W) float32 inverse-depth target (0 or non-finite: none) by ``rule``
    (``"zbuffer"`` or ``"nearest"``, :func:`kitbase.resize.resize_sparse_inverse`), without interpolating."""
    if rho.ndim != 3 or rho.shape[0] != 1:
        raise ValueError(f"rho: expected (1, H, W), got {tuple(rho.shape)}")
    if tuple(rho.shape[-2:]) == (height, width):
        return rho
    return torch.from_numpy(resize_sparse_inverse(rho[0].numpy(), height, width, rule))[None]


class ResizedDataset(Dataset):
    """A contract dataset (:mod:`semidepth.data.sample`) whose samples all have one size, served at
    ``height`` x ``width``. ``target_resize``: the sparse targets' rule (None: the base's, as a cache
    records it, else ``"zbuffer"``); ``source_size``: the base's (height, width), which a run records."""

    def __init__(
        self, base: Dataset, height: int, width: int, target_resize: str | None = None, source_size: tuple | None = None
    ) -> None:
        if int(height) < 1 or int(width) < 1:
            raise ValueError(f"ResizedDataset: expected height, width >= 1, got {height} x {width}")
        self.base, self.source_size = base, source_size
        self.height, self.width = int(height), int(width)
        rule = target_resize if target_resize is not None else getattr(base, "target_resize", DEFAULT_TARGET_RESIZE)
        self.target_resize = check_target_resize(rule)

    def __len__(self) -> int:
        return len(self.base)  # type: ignore[arg-type]

    def __getitem__(self, index: int) -> dict[str, Tensor]:
        sample = self.base[index]
        out = dict(sample)
        for view in ("left", "right"):
            out[view] = resize_image(sample[view], self.height, self.width)
            out[f"rho_{view}"] = resize_sparse(sample[f"rho_{view}"], self.height, self.width, self.target_resize)
        out["bf"] = sample["bf"] * (self.width / sample["left"].shape[-1])
        return out
