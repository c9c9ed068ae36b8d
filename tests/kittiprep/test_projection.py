import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from kittiprep.calibration import invert_rigid
from kittiprep.geometry.projection import depth_map_from_projection, project_to_camera
from kittiprep.synth.world import builtin_calibration


def test_nearest_point_wins_on_collisions():
    uv = np.array([[1.0, 1.0], [1.2, 0.9], [0.6, 1.4], [2.0, 1.0], [1.51, 1.0]])
    z = np.array([5.0, 3.0, 4.0, 7.0, 1.0])
    depth, winner = depth_map_from_projection(uv, z, width=3, height=2)
    # Points 0-2 round to (1, 1): nearest is 3.0 (index 1). Point 4 rounds to (2, 1) and beats 7.0.
    assert depth[1, 1] == 3.0 and winner[1, 1] == 1
    assert depth[1, 2] == 1.0 and winner[1, 2] == 4
    assert np.count_nonzero(depth) == 2 and winner[0, 0] == -1


def test_drops_points_outside_and_behind():
    calib = builtin_calibration()
    pts = np.array([[-10.0, 0, 0], [10.0, 0, 0], [10.0, 100.0, 0]])
    uv, z, keep = project_to_camera(pts, calib.P_velo_to_image(2))
    assert list(keep) == [1, 2]
    depth, _ = depth_map_from_projection(uv, z, 1242, 375)
    assert np.count_nonzero(depth) == 1


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 1241), st.integers(0, 374), st.floats(1.0, 80.0), st.sampled_from([2, 3]))
def test_point_from_pixel_lands_back(col, row, depth, cam):
    """Back-project a pixel at a known depth into the Velodyne frame; it projects to the same pixel."""
    calib = builtin_calibration()
    K = calib.K(cam)
    x_cam = np.array([(col - K[0, 2]) * depth / K[0, 0], (row - K[1, 2]) * depth / K[1, 1], depth, 1.0])
    x_velo = invert_rigid(calib.T_cam_velo(cam)) @ x_cam
    uv, z, _ = project_to_camera(x_velo[None, :3], calib.P_velo_to_image(cam))
    dmap, _ = depth_map_from_projection(uv, z, 1242, 375)
    assert abs(dmap[row, col] - depth) < 1e-4
