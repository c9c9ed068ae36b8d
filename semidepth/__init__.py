"""semidepth: semi-supervised monocular depth training from stereo and LiDAR."""

__version__ = "0.1.0"
