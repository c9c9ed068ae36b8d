"""``kittiprep audit-occlusions``: projected raw LiDAR against the annotated maps."""
