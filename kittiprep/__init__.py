"""kittiprep: staged preparation of KITTI-style stereo + LiDAR data for depth training."""

__version__ = "0.1.0"
