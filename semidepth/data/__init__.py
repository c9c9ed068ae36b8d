"""Data for the trainer: the sample contract and the HDF5 cache reader."""
