"""Staged runs that chain the kittiprep and semidepth stages (``python -m pipelines``)."""
