"""``kittiprep cache``: the HDF5 cache of stereo images and inverse-depth targets the trainer reads.

config -> plan (inputs checked) -> sample (one sample, its targets) -> writer, build (resumable,
parallel) or shards (Dask); schema is the file layout, file opens it, verify checks it.
"""
