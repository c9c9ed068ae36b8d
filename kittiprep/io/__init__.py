"""Readers and writers for KITTI's file formats. No computation lives here."""
