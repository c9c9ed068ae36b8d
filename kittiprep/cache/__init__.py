"""``kittiprep cache``: the HDF5 cache of stereo images and inverse-depth targets the trainer reads.

- :mod:`~kittiprep.cache.config`: the frozen build configuration.
- :mod:`~kittiprep.io.splits`: split files (monodepth2, SemiDepth 4-column) and drive discovery.
- :mod:`~kittiprep.cache.plan`: every sample's inputs, checked before anything is written.
- :mod:`~kittiprep.cache.targets`, :mod:`~kittiprep.cache.sample`: pure computation of one sample
  (targets per source; the resizes and intrinsics are :mod:`kitbase.resize`'s).
- :mod:`~kittiprep.cache.schema`: datasets, storage, checksum, schema version (the file layout).
- :mod:`~kittiprep.cache.writer`, :mod:`~kittiprep.cache.build`: crash-safe, resumable, parallel build.
- :mod:`~kittiprep.cache.verify`: ``kittiprep verify-cache``.
- :mod:`~kittiprep.cache.shards`: per-drive shards on a Dask cluster, joined with virtual datasets.

The trainer's reader is :class:`semidepth.data.dataset.CacheDataset`.
"""
