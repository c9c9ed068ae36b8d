"""``kittiprep project``: Velodyne scans into the rectified colour cameras, a whole drive at a time
(:func:`kittiprep.project.run.run_projection`; the projection itself is :mod:`kittiprep.lidar_maps`)."""
