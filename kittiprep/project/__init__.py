"""``kittiprep project``: Velodyne scans into the rectified colour cameras.

Python API (the cache builder and the audit call the same code):

- :func:`kittiprep.project.frame.project_frame`: pure, arrays in, depth maps out.
- :func:`kittiprep.project.frame.sweep_motion`: the motion of one sweep from its OXTS packet.
- :func:`kittiprep.project.run.run_projection`: the whole resumable, parallel stage.
"""
