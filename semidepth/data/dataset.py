"""The trainer's reader of ``kittiprep cache`` files: a ``torch.utils.data.Dataset`` of contract samples.

The file is checked at open (:func:`kittiprep.cache.file.open_cache`); the HDF5 handle is opened
once per process, since an h5py handle must not cross a ``fork``. ``verify=True`` checks every
sample read against its build-time checksum. Images are served as stored (uint8), sparse targets
decoded into dense ``(1, H, W)`` maps. ``ds[list_of_indices]`` fills a whole batch directly (in
shared memory inside a worker), identical to the default collate of the samples.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import Dataset, get_worker_info

from kittiprep.cache.file import CacheFile, open_cache
from kittiprep.cache.schema import VIEWS, sparse_names


def _empty(shape: tuple[int, ...], dtype: torch.dtype, shared: bool) -> torch.Tensor:
    """An uninitialised tensor, allocated in shared memory when ``shared`` (as default_collate does)."""
    if not shared:
        return torch.empty(shape, dtype=dtype)
    numel = int(np.prod(shape))
    storage = torch.empty(0, dtype=dtype)._typed_storage()._new_shared(numel)
    return torch.empty(0, dtype=dtype).set_(storage).view(shape)


class CacheDataset(Dataset):
    """Samples of a cache file; ``ds[list_of_indices]`` is a batch. KittiFormatError: missing file,
    not a cache, another schema version, an unfinished build, a malformed or empty file; with
    ``verify``, a sample whose checksum does not match (when it is read)."""

    reads_batches = True  # ds[list_of_indices] is the collated batch (see IndexBatches)

    def __init__(self, path: str | Path, verify: bool = False) -> None:
        self.path = Path(path)
        self.verify = bool(verify)
        self._handle: CacheFile | None = None
        self._pid: int | None = None
        handle = self._open()
        self._len = len(handle)
        self.attrs = handle.attrs
        self.height, self.width = handle.attrs.resolution
        self.source, self.target_resize = handle.attrs.source, handle.attrs.target_resize

    def __len__(self) -> int:
        return self._len

    def _open(self) -> CacheFile:
        if self._pid != os.getpid() or self._handle is None:
            # A handle inherited through fork belongs to the parent: leave it alone.
            self._handle = open_cache(self.path)
            self._pid = os.getpid()
            self._bf = self._handle.bf()
            self._checksums = self._handle.checksums() if self.verify else None
        return self._handle

    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        state["_handle"], state["_pid"], state["_bf"], state["_checksums"] = None, None, None, None
        return state

    def _index(self, i: object) -> int:
        i = int(i)  # type: ignore[call-overload]
        j = i + self._len if i < 0 else i
        if not 0 <= j < self._len:
            raise IndexError(f"sample {i} out of range for a cache of {self._len} samples")
        return j

    def _allocate(self, n: int, shared: bool) -> dict[str, torch.Tensor]:
        h, w = self.height, self.width
        kinds = {v: ((3, h, w), torch.uint8) for v in VIEWS} | {f"rho_{v}": ((1, h, w), torch.float32) for v in VIEWS}
        kinds |= {"bf": ((), torch.float32), "index": ((), torch.int64)}
        return {key: _empty((n, *shape), dtype, shared) for key, (shape, dtype) in kinds.items()}

    def _fill(self, out: dict[str, torch.Tensor], j: int, i: int) -> None:
        """Decode sample ``i`` into row ``j`` of the batch tensors ``out``."""
        h = self._open()
        checked = h.read_checked(i, self._checksums[i]) if self.verify else None
        for view in VIEWS:
            if checked is None:
                out[view][j].numpy()[...] = h.images(view)[i]  # slicing, not read_direct: bench/results/cache.md
                index, values = h.sparse(view, i)
            else:
                index_name, rho_name, _ = sparse_names(view)
                out[view][j].numpy()[...] = checked[view]
                index, values = checked[index_name].astype(np.intp), checked[rho_name]
            rho = out[f"rho_{view}"][j].numpy().reshape(-1)
            rho.fill(0)
            rho[index] = values  # every stored rho is > 0: the mask is rho > 0
        out["bf"][j] = float(self._bf[i])
        out["index"][j] = i

    def __getitem__(self, i: int | Sequence[int]) -> dict[str, torch.Tensor]:
        """Sample ``i``, or, for a sequence of indices, the batch ``default_collate`` would make of them."""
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
        return self._open().frame_id(self._index(i))

    def close(self) -> None:
        """Close this process's handle (reopened on the next access)."""
        if self._handle is not None and self._pid == os.getpid():
            self._handle.close()
        self._handle, self._pid = None, None
