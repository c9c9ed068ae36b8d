"""``kittiprep cache``: the HDF5 cache of stereo images and inverse-depth targets the trainer reads.

config -> plan (inputs checked, then one sample each) -> writer, build (resumable,
parallel, or sharded on Dask); schema is the file layout, file opens and verifies it.
"""
