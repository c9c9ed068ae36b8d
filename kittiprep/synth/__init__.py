"""A procedural street world written in KITTI's exact file formats, with ground truth."""
