"""``kittiprep project``: Velodyne scans into the rectified colour cameras.

The stage over a whole drive (resumable, parallel): :func:`kittiprep.project.run.run_projection`.
The projection itself is the library :mod:`kittiprep.lidar_maps` (``project_frame``,
``frame_maps``, ``ProjectionSpec``), which the audit and the cache call too.
"""
