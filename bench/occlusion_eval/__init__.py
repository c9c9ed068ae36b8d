"""The occlusion filter's tuning harness: labelled maps (synthetic truth, annotated maps) and scoring.

Used by ``bench/occlusion_filter.py`` (which picks the defaults of
:mod:`kittiprep.geometry.occlusion`) and by the filter's tests.
"""
