"""Plumbing that both ``kittiprep`` and ``semidepth`` use: atomic writes, run locks,
interrupt handling, the error types, and the depth metrics. It imports neither package."""
