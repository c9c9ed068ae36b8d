"""Evaluation of depth predictions: the standard KITTI protocol (Eigen split)."""
