"""The trainer's reader of ``kittiprep cache`` files: a ``torch.utils.data.Dataset``.

Samples follow :mod:`semidepth.data.sample` exactly. The HDF5 file is opened lazily, once
per process (keyed by ``os.getpid()``), on the first access there: an h5py handle must
not cross a ``fork``, so DataLoader workers (``num_workers > 0``, fork or spawn) each
open their own, and a handle opened in the parent is never used by a child. The
constructor checks what ``kittiprep verify-cache`` checks without reading the samples
(:func:`kittiprep.cache.verify.check_at_open`: schema version, a finished build, datasets
and their shapes, one sample count, at least one sample) and reads its size. With
``verify=True`` every sample read is checked against its build-time checksum
(``semidepth train/evaluate --verify``; the cost is in bench/results/reliability.md).

Images are served as stored (uint8); sparse targets (pixel index + inverse depth per
view, see :mod:`kittiprep.cache.schema`) are decoded into dense ``(1, H, W)`` maps with 0
where there is no target. Floats and masks are made on the training device
(:func:`semidepth.data.device.to_device`): a sample then crosses the worker boundary and
the bus as 1.75 MiB instead of 4.25 MiB at 256 x 512.

Two ways to load batches, with identical batches:

- ``DataLoader(ds, batch_size=B, shuffle=True, num_workers=N)``: per-sample reads, the
  default ``collate_fn`` stacks them.
- ``DataLoader(ds, batch_size=None, sampler=BatchSampler(RandomSampler(ds), B, drop_last),
  num_workers=N)``: ``ds[list_of_indices]`` fills the batch tensors directly (in shared
  memory inside a worker), saving the stack copy; the trainer's way
  (:class:`semidepth.data.sample.IndexBatches`; rates in ``bench/cache.py``).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import h5py
import numpy as np
import torch
from torch.utils.data import Dataset, get_worker_info

from kittiprep.cache.schema import CHECKSUM, VIEWS, SampleReader, open_cache, sparse_names
from kittiprep.cache.verify import check_at_open, read_checked


class _Handle:
    """One process's open file: dataset objects and the sparse offsets, held in memory."""

    def __init__(self, path: Path, verify: bool) -> None:
        self.file = h5py.File(path, "r")
        self.reader = SampleReader(self.file) if verify else None
        self.checksums = self.file[CHECKSUM][:] if verify else None
        self.images = {v: self.file[v] for v in VIEWS}
        self.targets = {}
        for view in VIEWS:
            index, rho, offsets = sparse_names(view)
            self.targets[view] = (self.file[index], self.file[rho], self.file[offsets][:])
        self.bf = self.file["bf"][:].astype(np.float32)

    def sparse(self, view: str, i: int) -> tuple[np.ndarray, np.ndarray]:
        """Pixel indices (intp) and inverse depths of sample ``i``'s ``view``."""
        index_ds, rho_ds, offsets = self.targets[view]
        a, b = int(offsets[i]), int(offsets[i + 1])
        if a == b:
            return np.empty(0, np.intp), np.empty(0, np.float32)
        # Plain slicing beats h5py's read_direct here (measured 20-60 vs ~150 us), and
        # numpy indexes with intp far faster than with uint32 (0.10 vs 0.3 ms a view).
        return index_ds[a:b].astype(np.intp), rho_ds[a:b]


def _empty(shape: tuple[int, ...], dtype: torch.dtype, shared: bool) -> torch.Tensor:
    """An uninitialised tensor, allocated in shared memory when ``shared`` (as default_collate does)."""
    if not shared:
        return torch.empty(shape, dtype=dtype)
    numel = int(np.prod(shape))
    storage = torch.empty(0, dtype=dtype)._typed_storage()._new_shared(numel)
    return torch.empty(0, dtype=dtype).set_(storage).view(shape)


class CacheDataset(Dataset):
    """Samples of a cache file, ready for the trainer; ``ds[list_of_indices]`` is a batch.

    Args:
        path: a cache written by ``kittiprep cache`` (checked at open, see the module docstring).
        verify: check every sample read against its build-time checksum.

    Raises:
        KittiFormatError: missing file, not a cache, another schema version, an unfinished
            build, a malformed or empty file; with ``verify``, a sample whose checksum does
            not match (when it is read).
    """

    reads_batches = True  # ds[list_of_indices] is the collated batch (see IndexBatches)

    def __init__(self, path: str | Path, verify: bool = False) -> None:
        self.path = Path(path)
        self.verify = bool(verify)
        with open_cache(self.path) as f:
            self._len = check_at_open(f, self.path)
            self.height, self.width = int(f.attrs["height"]), int(f.attrs["width"])
            self.source = str(f.attrs["source"])
            self.target_resize = str(f.attrs.get("target_resize", "zbuffer"))
        self._pid: int | None = None
        self._handle: _Handle | None = None

    def __len__(self) -> int:
        return self._len

    def _open(self) -> _Handle:
        if self._pid != os.getpid() or self._handle is None:
            # A handle inherited through fork belongs to the parent: leave it alone.
            self._handle = _Handle(self.path, self.verify)
            self._pid = os.getpid()
        return self._handle

    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        state["_handle"], state["_pid"] = None, None
        return state

    def _index(self, i: object) -> int:
        i = int(i)  # type: ignore[call-overload]
        j = i + self._len if i < 0 else i
        if not 0 <= j < self._len:
            raise IndexError(f"sample {i} out of range for a cache of {self._len} samples")
        return j

    def _allocate(self, n: int, shared: bool) -> dict[str, torch.Tensor]:
        h, w = self.height, self.width
        out = {v: _empty((n, 3, h, w), torch.uint8, shared) for v in VIEWS}
        for v in VIEWS:
            out[f"rho_{v}"] = _empty((n, 1, h, w), torch.float32, shared)
        out["bf"] = _empty((n,), torch.float32, shared)
        out["index"] = _empty((n,), torch.int64, shared)
        return out

    def _fill(self, out: dict[str, torch.Tensor], j: int, i: int) -> None:
        """Decode sample ``i`` into row ``j`` of the batch tensors ``out``."""
        h = self._open()
        checked = read_checked(h.reader, h.checksums, i, self.path) if self.verify else None
        for view in VIEWS:
            if checked is None:
                out[view][j].numpy()[...] = h.images[view][i]  # slicing beats read_direct here (measured)
                index, values = h.sparse(view, i)
            else:
                index_name, rho_name, _ = sparse_names(view)
                out[view][j].numpy()[...] = checked[view]
                index, values = checked[index_name].astype(np.intp), checked[rho_name]
            rho = out[f"rho_{view}"][j].numpy().reshape(-1)
            rho.fill(0)
            rho[index] = values  # every stored rho is > 0: the mask is rho > 0
        out["bf"][j] = float(h.bf[i])
        out["index"][j] = i

    def __getitem__(self, i: int | Sequence[int]) -> dict[str, torch.Tensor]:
        """Sample ``i``, or, for a sequence of indices, the batch ``default_collate`` would make of them.

        See :mod:`semidepth.data.sample` for keys, shapes and dtypes (a batch adds a leading axis).
        """
        if isinstance(i, (Sequence, np.ndarray, torch.Tensor)) and not isinstance(i, (str, bytes)) and np.ndim(i) == 1:
            indices = [self._index(k) for k in i]
            batch = self._allocate(len(indices), shared=get_worker_info() is not None)
            for j, k in enumerate(indices):
                self._fill(batch, j, k)
            return batch
        one = self._allocate(1, shared=False)
        self._fill(one, 0, self._index(i))
        return {k: v[0] for k, v in one.items()}

    def frame_id(self, i: int) -> tuple[str, str, int]:
        """``(date, drive, frame)`` of sample ``i``."""
        f = self._open().file
        i = self._index(i)
        return f["frame_id/date"][i].decode(), f["frame_id/drive"][i].decode(), int(f["frame_id/frame"][i])

    def close(self) -> None:
        """Close this process's handle (reopened on the next access)."""
        if self._handle is not None and self._pid == os.getpid():
            self._handle.file.close()
        self._handle, self._pid = None, None
