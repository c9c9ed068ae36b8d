"""Write one synthetic drive: KITTI raw layout, depth-benchmark layout, ground truth.

Output under ``out``::

    raw/<date>/calib_{cam_to_cam,velo_to_cam,imu_to_velo}.txt
    raw/<date>/<drive>/image_0{0..3}/data/%010d.png, image_0X/timestamps.txt
    raw/<date>/<drive>/velodyne_points/data/%010d.bin, timestamps{,_start,_end}.txt
    raw/<date>/<drive>/oxts/data/%010d.txt, timestamps.txt, dataformat.txt
    data_depth_annotated/train/<drive>/proj_depth/groundtruth/image_0{2,3}/%010d.png
    truth/<drive>/depth/image_0{2,3}/%010d.png      dense true depth (uint16, depth*256, 0 = sky)
    (the images are exposed at mid-sweep, ``velodyne_points/timestamps.txt``; see timeline.py)
    truth/<drive>/lidar/%010d.npz                   per-point truth of each scan (see below)
    truth/<drive>/vehicles.npz                      the moving vehicles: kind, size, pose at each exposure
    truth/<drive>/moving/image_0{2,3}/%010d.npz     "vehicle" (H, W) int16: the moving vehicle seen (index into vehicles.npz), -1 elsewhere
    truth/<drive>/poses_cam02.txt                   T_world_cam2 per frame, 12 values row-major
    truth/<drive>/meta.json
"""

from __future__ import annotations

import io
import json
import shutil
import time
from collections.abc import Iterator
from dataclasses import dataclass


import numpy as np
from joblib import Parallel, delayed
from tqdm import tqdm

from kittiprep import __version__
from kittiprep.calibration import invert_rigid
from kittiprep.io.atomic import write_bytes_atomic
from kittiprep.io.images import write_depth_png, write_gray, write_rgb
from kittiprep.io.layout import DrivePaths, depth_map_path
from kittiprep.io.oxts import DATAFORMAT, write_oxts
from kittiprep.io.timestamps import write_timestamps
from kittiprep.io.velodyne import write_scan
from kittiprep.synth import kitti_calib
from kittiprep.synth.annotate import WINDOW, annotated_depth, misregister
from kittiprep.synth.camera import RectifiedCamera, rect0_pose, render, visible_from
from kittiprep.synth.config import SynthConfig
from kittiprep.synth.lidar import Sweep, simulate_sweep
from kittiprep.synth.oxts_sim import oxts_packets
from kittiprep.synth.stereo import matchable
from kittiprep.synth.textures import to_display
from kittiprep.synth.world import World

COLOR_CAMS = (2, 3)
# Visibility codes in truth/<drive>/lidar/*.npz "visibility" (N, 2) for cams 2 and 3.
OUTSIDE, VISIBLE, OCCLUDED = 0, 1, 2
# Frames per task: each task also simulates the +-WINDOW neighbouring sweeps its first and last
# annotated frames need, so a few long tasks (one per worker) beat many short ones.
MIN_CHUNK, MAX_CHUNK = 8, 64


@dataclass(frozen=True)
class FrameStats:
    frame: int
    n_points: int
    annotated_density: tuple[float, ...]  # per colour camera, empty when no map
    occluded_fraction: tuple[float, ...]  # of the in-image points, per colour camera
    moving_fraction: float  # of the scan's points, on moving vehicles


def _world(cfg: SynthConfig, _cache: dict = {}) -> World:  # noqa: B006 - per-process cache
    key = (cfg.seed, cfg.frames, cfg.moving_vehicles)
    if key not in _cache:
        _cache.clear()
        _cache[key] = World(cfg.seed, cfg.frames, cfg.moving_vehicles)
    return _cache[key]


def _sweep(world: World, cfg: SynthConfig, frame: int) -> Sweep:
    tl = world.timeline
    rng = np.random.default_rng([cfg.seed, frame, 2])
    return simulate_sweep(world.caster, world.lidar, world.lidar.directions(), world.T_world_velo,
                          float(tl.velo_start[frame]), float(tl.velo_end[frame]), rng)


def _visibility(world: World, sweep: Sweep, T_world_cam: np.ndarray, camera: RectifiedCamera, time: float) -> np.ndarray:
    T_cam_world = invert_rigid(T_world_cam)
    cam = sweep.world @ T_cam_world[:3, :3].T + T_cam_world[:3, 3]
    z = cam[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = camera.K[0, 0] * cam[:, 0] / z + camera.K[0, 2]
        v = camera.K[1, 1] * cam[:, 1] / z + camera.K[1, 2]
    inside = (z > 0.1) & (u > -0.5) & (u < camera.width - 0.5) & (v > -0.5) & (v < camera.height - 0.5)
    codes = np.full(len(cam), OUTSIDE, dtype=np.uint8)
    idx = np.nonzero(inside)[0]
    seen = visible_from(world.caster, T_world_cam[:3, 3], sweep.world[idx], time)
    codes[idx] = np.where(seen, VISIBLE, OCCLUDED)
    return codes


def _save_npz(path, **arrays) -> None:
    """``np.savez_compressed`` to ``path``, atomically (the project's temporaries: pid-named, no ``*.npz`` match)."""
    buffer = io.BytesIO()
    np.savez_compressed(buffer, **arrays)
    write_bytes_atomic(path, buffer.getvalue())


def _render_chunk(cfg: SynthConfig, frames: list[int]) -> list[FrameStats]:
    world = _world(cfg)
    calib, tl = world.calib, world.timeline
    paths = DrivePaths(cfg.out / "raw" / cfg.date / cfg.drive_name)
    truth = cfg.out / "truth" / cfg.drive_name
    annot_root = cfg.out / "data_depth_annotated" / "train"
    cameras = {c: RectifiedCamera.from_calibration(calib, c) for c in range(4)}
    directions = cameras[0].pixel_directions()  # identical for all four (same K)
    sweeps: dict[int, Sweep] = {}
    stats = []
    for frame in frames:
        lo, hi = max(0, frame - WINDOW), min(cfg.frames - 1, frame + WINDOW)
        has_annotation = frame - WINDOW >= 0 and frame + WINDOW < cfg.frames
        needed = range(lo, hi + 1) if has_annotation else [frame]
        for k in list(sweeps):
            if k not in needed:
                del sweeps[k]
        for k in needed:
            if k not in sweeps:
                sweeps[k] = _sweep(world, cfg, k)
        sweep = sweeps[frame]
        write_scan(paths.scan(frame), sweep.scan)

        exposure = float(tl.velo_mid[frame])
        T_world_velo = world.T_world_velo(np.array([exposure]))[0]
        T_world_rect0 = rect0_pose(T_world_velo, calib)
        poses, images, depths = {}, {}, {}
        for c in range(4):
            poses[c] = cameras[c].T_world_cam(T_world_rect0)
            linear, depths[c], seen = render(world.caster, cameras[c], poses[c], exposure, directions, world.tile, world.sun)
            noise_rng = np.random.default_rng([cfg.seed, frame, 10 + c])
            if c in COLOR_CAMS:
                images[c] = to_display(linear, noise_rng)
                write_rgb(paths.image(c, frame), images[c])
                write_depth_png(truth / "depth" / f"image_0{c}" / f"{frame:010d}.png", depths[c])
                _save_npz(truth / "moving" / f"image_0{c}" / f"{frame:010d}.npz", vehicle=seen)
            else:
                gray = linear @ np.array([0.299, 0.587, 0.114], dtype=np.float32)
                write_gray(paths.image(c, frame), to_display(gray, noise_rng))
        if has_annotation:
            accumulated = np.concatenate([
                misregister(sweeps[k].world_measured, T_world_velo[:3, 3], abs(k - frame), np.random.default_rng([cfg.seed, frame, k, 3]))
                for k in needed])
        visibility, density, occluded = [], [], []
        for c, other in zip(COLOR_CAMS, reversed(COLOR_CAMS)):
            codes = _visibility(world, sweep, poses[c], cameras[c], exposure)
            visibility.append(codes)
            in_image = np.count_nonzero(codes != OUTSIDE)
            occluded.append(float(np.count_nonzero(codes == OCCLUDED) / max(in_image, 1)))
            if has_annotation:
                stereo_ok = None
                if cfg.stereo_check:
                    focal_baseline = cameras[c].K[0, 0] * abs(cameras[c].t_rect[0] - cameras[other].t_rect[0])
                    direction = 1 if cameras[other].t_rect[0] > cameras[c].t_rect[0] else -1
                    stereo_ok = matchable(images[c], images[other], depths[c], depths[other], focal_baseline, direction)
                annotated = annotated_depth(accumulated, invert_rigid(poses[c]), cameras[c].K, depths[c], stereo_ok)
                write_depth_png(depth_map_path(annot_root, cfg.drive_name, "groundtruth", c, frame), annotated)
                density.append(float(np.count_nonzero(annotated) / annotated.size))
        T_velo_world = invert_rigid(T_world_velo)
        deskewed = sweep.world_measured @ T_velo_world[:3, :3].T + T_velo_world[:3, 3]
        _save_npz(truth / "lidar" / f"{frame:010d}.npz", visibility=np.stack(visibility, 1), time=sweep.time - tl.velo_mid[frame],
                  deskewed=deskewed.astype(np.float32), vehicle=sweep.vehicle)
        moving = float(np.count_nonzero(sweep.vehicle >= 0) / max(len(sweep.vehicle), 1))
        stats.append(FrameStats(frame, len(sweep.scan), tuple(density), tuple(occluded), moving))
    return stats


def _write_static(cfg: SynthConfig, world: World) -> None:
    tl = world.timeline
    date_dir = cfg.out / "raw" / cfg.date
    kitti_calib.write_kitti_calibration(date_dir)
    drive = date_dir / cfg.drive_name
    for c in range(4):
        (drive / f"image_0{c}" / "data").mkdir(parents=True, exist_ok=True)
        write_timestamps(drive / f"image_0{c}" / "timestamps.txt", tl.base + tl.camera)
    (drive / "velodyne_points" / "data").mkdir(parents=True, exist_ok=True)
    write_timestamps(drive / "velodyne_points" / "timestamps.txt", tl.base + tl.velo_mid)
    write_timestamps(drive / "velodyne_points" / "timestamps_start.txt", tl.base + tl.velo_start)
    write_timestamps(drive / "velodyne_points" / "timestamps_end.txt", tl.base + tl.velo_end)
    (drive / "oxts" / "data").mkdir(parents=True, exist_ok=True)
    (drive / "oxts" / "dataformat.txt").write_text(DATAFORMAT)
    write_timestamps(drive / "oxts" / "timestamps.txt", tl.base + tl.oxts)
    for frame, packet in enumerate(oxts_packets(world, np.random.default_rng([cfg.seed, 99]))):
        write_oxts(drive / "oxts" / "data" / f"{frame:010d}.txt", packet)
    for c in COLOR_CAMS:
        (cfg.out / "data_depth_annotated" / "train" / cfg.drive_name / "proj_depth" / "groundtruth" / f"image_0{c}").mkdir(parents=True, exist_ok=True)
    truth = cfg.out / "truth" / cfg.drive_name
    for c in COLOR_CAMS:
        (truth / "depth" / f"image_0{c}").mkdir(parents=True, exist_ok=True)
        (truth / "moving" / f"image_0{c}").mkdir(parents=True, exist_ok=True)
    (truth / "lidar").mkdir(parents=True, exist_ok=True)
    calib = world.calib
    T_cam2_velo = calib.T_cam_velo(2)
    with open(truth / "poses_cam02.txt", "w") as fh:
        for T_world_velo in world.T_world_velo(tl.velo_mid):
            T = T_world_velo @ invert_rigid(T_cam2_velo)
            fh.write(" ".join(f"{v:.9e}" for v in T[:3].ravel()) + "\n")
    vehicles = world.traffic.vehicles
    poses = np.stack([world.traffic.poses(k, tl.velo_mid) for k in range(len(vehicles))], 1) if vehicles else np.zeros((cfg.frames, 0, 4, 4))
    np.savez_compressed(truth / "vehicles.npz", kind=np.array([v.kind for v in vehicles], dtype="<U9"),
                        size=np.array([[v.length, v.width, m.vertices[:, 2].max()] for v, m in zip(vehicles, world.traffic.meshes)]).reshape(-1, 3), T_world_vehicle=poses)


def _chunks(frames: int, size: int) -> Iterator[list[int]]:
    for a in range(0, frames, size):
        yield list(range(a, min(frames, a + size)))


def generate(cfg: SynthConfig, progress: bool = True) -> dict:
    """Generate the drive described by ``cfg`` and return a summary dict."""
    t0 = time.perf_counter()
    drive_dir = cfg.out / "raw" / cfg.date / cfg.drive_name
    truth_dir = cfg.out / "truth" / cfg.drive_name
    annot_dir = cfg.out / "data_depth_annotated" / "train" / cfg.drive_name
    existing = [p for p in (drive_dir, truth_dir, annot_dir) if p.exists()]
    if existing and not cfg.overwrite:
        raise FileExistsError(f"{existing[0]}: drive already exists (use --overwrite to replace it)")
    for p in existing:
        shutil.rmtree(p)
    world = _world(cfg)
    _write_static(cfg, world)
    chunk = int(np.clip(-(-cfg.frames // cfg.n_jobs), MIN_CHUNK, MAX_CHUNK))
    chunks = list(_chunks(cfg.frames, chunk))
    jobs = min(cfg.n_jobs, len(chunks))
    results = Parallel(n_jobs=jobs, return_as="generator_unordered")(delayed(_render_chunk)(cfg, ch) for ch in chunks)
    stats: list[FrameStats] = []
    with tqdm(total=cfg.frames, desc="synth", unit="frame", disable=not progress) as bar:
        for part in results:
            stats.extend(part)
            bar.update(len(part))
    stats.sort(key=lambda s: s.frame)
    densities = [d for s in stats for d in s.annotated_density]
    summary = {
        "drive": str(drive_dir),
        "frames": cfg.frames,
        "seconds": round(time.perf_counter() - t0, 2),
        "points_per_scan": float(np.mean([s.n_points for s in stats])),
        "annotated_frames": sum(1 for s in stats if s.annotated_density),
        "annotated_density": float(np.mean(densities)) if densities else 0.0,
        "occluded_fraction": float(np.mean([o for s in stats for o in s.occluded_fraction])),
        "moving_fraction": float(np.mean([s.moving_fraction for s in stats])),
        "moving_vehicles": len(world.traffic.vehicles),
    }
    # No timing in meta.json: the same seed must give the same bytes.
    meta = {"generator": "kittiprep synth", "version": __version__, "seed": cfg.seed, "frames": cfg.frames, "drive": cfg.drive_name,
            "moving_vehicles": cfg.moving_vehicles, "stereo_check": cfg.stereo_check,
            "visibility_codes": {"outside": OUTSIDE, "visible": VISIBLE, "occluded": OCCLUDED},
            "summary": {k: v for k, v in summary.items() if k not in ("seconds", "drive")}}
    (truth_dir / "meta.json").write_text(json.dumps(meta, indent=2) + "\n")
    return summary
