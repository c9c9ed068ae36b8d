"""Occlusion filters: the scan's own surface by hand, ring recovery, measured precision/recall."""

from __future__ import annotations

import numpy as np
import open3d as o3d
import pytest

from kittiprep.audit.filter_eval import clear_recall, real_maps, score, synthetic_maps
from kittiprep.geometry import occlusion
from kittiprep.geometry.projection import project_to_camera
from kittiprep.geometry.scan_mesh import (
    MeshParams,
    camera_centre,
    flag_occluded_points,
    ring_seam,
    scan_rings,
    zip_rings,
)
from kittiprep.lidar_maps import project_frame
from kittiprep.raw_drive import open_drive
from kittiprep.synth.world import builtin_calibration

CALIB = builtin_calibration()
SAMPLE_DRIVE = "raw/2011_09_26/2011_09_26_drive_0001_sync"
SAMPLE_ANNOTATED = "data_depth_annotated/train/2011_09_26_drive_0001_sync/proj_depth/groundtruth"


def _box(lo, hi) -> o3d.t.geometry.TriangleMesh:
    mesh = o3d.t.geometry.TriangleMesh.create_box(*(np.subtract(hi, lo)))
    mesh.vertex.positions = mesh.vertex.positions + o3d.core.Tensor(np.asarray(lo, dtype=np.float32))
    return mesh


def _scene(boxes) -> o3d.t.geometry.RaycastingScene:
    scene = o3d.t.geometry.RaycastingScene()
    for lo, hi in boxes:
        scene.add_triangles(_box(lo, hi))
    return scene


def _first_hit(scene, origin, directions) -> np.ndarray:
    rays = np.concatenate([np.broadcast_to(origin, directions.shape), directions], 1).astype(np.float32)
    return scene.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy()


def _scan(scene, half_fov: float = 45.0) -> np.ndarray:
    """(N, 4) a 64-laser scan of the front sector, in the .bin order (top ring first, azimuth increasing)."""
    elevation = np.radians(np.linspace(2.0, -24.9, 64))
    azimuth = -np.pi + (np.arange(2000) + 0.5) * 2 * np.pi / 2000
    azimuth = azimuth[np.abs(azimuth) < np.radians(half_fov)]
    el, az = np.meshgrid(elevation, azimuth, indexing="ij")
    d = np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], -1).reshape(-1, 3)
    t = _first_hit(scene, np.zeros(3), d)
    ok = np.isfinite(t)
    return np.concatenate([d[ok] * t[ok, None], np.zeros((ok.sum(), 1))], 1)


def _truly_hidden_in_view(scene, points, cam) -> tuple[np.ndarray, np.ndarray]:
    centre = camera_centre(CALIB, cam)
    t = _first_hit(scene, centre, points[:, :3] - centre)
    hidden = t < 1.0 - 0.05 / np.linalg.norm(points[:, :3] - centre, axis=1)
    uv, _, keep = project_to_camera(points, CALIB.P_velo_to_image(cam))
    width, height = CALIB.image_size
    in_view = np.zeros(len(points), dtype=bool)
    in_view[keep[(uv[:, 0] > -0.5) & (uv[:, 0] < width - 0.5) & (uv[:, 1] > -0.5) & (uv[:, 1] < height - 0.5)]] = True
    return hidden, in_view


GROUND = ([0.0, -12.0, -1.9], [30.0, 12.0, -1.73])
WALL = ([16.0, -12.0, -2.0], [16.2, 12.0, 4.0])
BOX = ([8.0, -0.6, -1.73], [8.5, 0.6, 1.0])


@pytest.mark.parametrize("cam", [2, 3])
def test_plane_behind_a_box(cam):
    scene = _scene([GROUND, WALL, BOX])
    points = _scan(scene)
    ring, _, _ = scan_rings(points)
    assert ring.max() + 1 == 64
    hidden, in_view = _truly_hidden_in_view(scene, points, cam)
    assert np.count_nonzero(hidden & in_view) > {2: 15, 3: 150}[cam]  # camera 3 sits 0.47 m to the side
    truth = hidden & in_view
    # The bare surface flags no visible point; it misses a few ground points in the gap
    # beside the box's edge, which skirts cover (and a little of the visible rest of it).
    for skirt, min_recall, max_wrong in ((0.0, 0.85, 0.0), (0.5, 0.95, 0.5), (1.0, 0.95, 1.0)):
        flags = flag_occluded_points(points, CALIB, cam, params=MeshParams(skirt=skirt))
        assert np.count_nonzero(flags & truth) >= min_recall * np.count_nonzero(truth), skirt
        assert np.count_nonzero(flags & in_view & ~hidden) <= max_wrong * np.count_nonzero(truth), skirt
        assert not np.any(flags & (points[:, 0] < 8.4)), skirt  # nothing on the box or before it
    depth, flags = occlusion.flag_occluded_scan(points, CALIB, (cam,), None)[cam]
    assert np.array_equal(depth, project_frame(points, CALIB, (cam,), None)[cam])
    assert flags.any() and depth[flags].min() > 7.9  # never the box's face (camera depth 7.73)


@pytest.mark.parametrize("cam", [2, 3])
def test_open_plane_has_nothing_flagged(cam):
    points = _scan(_scene([GROUND, WALL]))
    for skirt in (0.0, 0.5, 1.0):
        assert not flag_occluded_points(points, CALIB, cam, params=MeshParams(skirt=skirt)).any()
    assert not occlusion.flag_occluded_scan(points, CALIB, (cam,), None)[cam][1].any()


def test_zip_rings_by_hand():
    # Two rings of three points, the lower one shifted by half a step: a strip of 4 triangles.
    ring = np.array([0, 0, 0, 1, 1, 1])
    azimuth = np.array([0.0, 1.0, 2.0, 0.5, 1.5, 2.5])
    elevation = np.array([1.0, 1.0, 1.0, 0.0, 0.0, 0.0])
    tri = zip_rings(ring, azimuth, elevation)
    assert len(tri) == 4 and {frozenset(t) for t in tri.tolist()} == {
        frozenset(s) for s in ([0, 3, 1], [3, 1, 4], [1, 4, 2], [4, 2, 5])
    }


def test_rings_and_columns_of_the_real_scan(kitti_sample):
    inputs, _ = open_drive(kitti_sample / SAMPLE_DRIVE, (2, 3), None)
    scan = inputs.scan(5)
    ring, column, azimuth = scan_rings(scan)
    assert ring.max() + 1 == 64 and ring.min() == 0 and np.all(np.diff(ring) >= 0)
    assert abs(ring_seam(scan)) < np.radians(0.2)  # the real .bin starts every laser straight ahead
    sizes = np.bincount(ring)
    assert sizes.min() > 1000 and sizes.max() < 2200
    xyz = scan[:, :3].astype(np.float64)
    elevation = np.degrees(np.arctan2(xyz[:, 2], np.hypot(xyz[:, 0], xyz[:, 1])))
    medians = np.array([np.median(elevation[ring == r]) for r in range(64)])
    assert np.all(np.diff(medians) < 0)  # top laser first
    spread = np.array([np.percentile(np.abs(elevation[ring == r] - medians[r]), 90) for r in range(64)])
    assert spread.max() < 0.5  # one laser per ring: the rings are 0.33-0.5 deg apart
    assert column.min() >= 0 and column.max() < 2000
    assert np.array_equal(column, np.minimum(((azimuth + np.pi) / (2 * np.pi) * 2000).astype(int), 1999))
    # Within a ring the column only grows, except once where the azimuth wraps behind the car.
    assert np.count_nonzero((np.diff(column) < 0) & (np.diff(ring) == 0)) == 64


def test_rings_of_a_synthetic_scan(synth_drive):
    cfg, _ = synth_drive
    inputs, _ = open_drive(cfg.out / "raw" / cfg.date / cfg.drive_name, (2,), None)
    scan = inputs.scan(5)
    ring, _, _ = scan_rings(scan)
    az = np.arctan2(scan[:, 1], scan[:, 0])
    np.testing.assert_array_equal(ring[1:], np.cumsum(np.diff(az) < 0))  # the synthetic rings start behind (+-pi)
    assert ring.max() + 1 == 64


def test_scan_method_shortcut_and_filtered_maps(kitti_sample):
    inputs, _ = open_drive(kitti_sample / SAMPLE_DRIVE, (2, 3), None)
    scan, motion = inputs.scan(5), inputs.motion(5, "forward")
    raw = project_frame(scan, inputs.calib, (2, 3), motion)
    full = occlusion.scan_occlusion_maps(
        scan, inputs.calib, (2, 3), motion, (occlusion.DEFAULT_SURE, occlusion.DEFAULT_VETO)
    )
    fast = occlusion.flag_occluded_scan(scan, inputs.calib, (2, 3), motion)
    filtered = occlusion.filter_occluded_scan_maps(scan, inputs.calib, (2, 3), motion)
    for cam in (2, 3):
        depth, (sure, veto) = full[cam]
        assert np.array_equal(depth, raw[cam]) and np.array_equal(fast[cam][0], raw[cam])
        np.testing.assert_array_equal(fast[cam][1], occlusion.combine_flags(depth, sure, veto))
        assert np.all((filtered[cam] == 0) | (filtered[cam] == raw[cam]))
        emptied = np.count_nonzero(raw[cam]) - np.count_nonzero(filtered[cam])
        assert emptied == np.count_nonzero(fast[cam][1]) and 0 < emptied < 0.05 * np.count_nonzero(raw[cam])
    assert occlusion.scan_filter_meta()["kernel"] == occlusion.SCAN_KERNEL


def _surface_only(params: MeshParams):
    return lambda m: occlusion.scan_occlusion_maps(m.scan, m.calib, (m.cam,), m.motion, (params,))[m.cam][1][0]


HALF_SKIRTS = MeshParams(edge_ratio=0.1, skirt=0.5)


def _default(m):
    depth, flags = occlusion.flag_occluded_scan(m.scan, m.calib, (m.cam,), m.motion)[m.cam]
    assert np.array_equal(depth, m.depth)
    return flags


def test_default_precision_recall_on_the_synthetic_drive(synth_drive):
    # Measured (seed 3, frames 5-6, 2117 artifacts): default P 0.759 R 0.778; window P 0.725 R 0.767;
    # the surface alone with half skirts P 0.914 R 0.621. Lower recall than in the former static world
    # (1511 artifacts, R 0.913 / 0.881 / 0.818): porous tree crowns and mixed edge
    # returns add occluded points that the scan's own surface cannot reveal, as on real data.
    cfg, _ = synth_drive
    maps = synthetic_maps(cfg.out / "raw" / cfg.date / cfg.drive_name, cfg.out / "truth" / cfg.drive_name, [5, 6])
    precision, recall, positives = score(_default, maps)
    assert positives > 1000
    assert precision >= 0.73 and recall >= 0.75, (precision, recall)
    p_mesh, r_mesh, _ = score(_surface_only(HALF_SKIRTS), maps)
    assert p_mesh >= 0.88 and r_mesh >= 0.6, (p_mesh, r_mesh)
    p_window, _, _ = score(lambda m: occlusion.flag_occluded(m.depth), maps)
    assert precision > p_window + 0.02


def test_default_precision_recall_on_the_real_frame(kitti_sample):
    # Measured (212 artifacts, 82 of them > 20% farther): default P 0.509 R 0.509 (108 of 212),
    # window P 0.462 R 0.538. The 0.8 / 0.8 target is not reached on this frame (bench/studies/occlusion_filter.py).
    maps = real_maps(kitti_sample / SAMPLE_DRIVE, kitti_sample / SAMPLE_ANNOTATED, 5)
    precision, recall, positives = score(_default, maps)
    assert positives == 212
    assert precision >= 0.49 and recall >= 0.49, (precision, recall)
    assert clear_recall(_default, maps) >= 0.8
    p_mesh, r_mesh, _ = score(_surface_only(HALF_SKIRTS), maps)
    assert p_mesh >= 0.8 and r_mesh < 0.35  # precise, but most labels here are beyond the scan's resolution
