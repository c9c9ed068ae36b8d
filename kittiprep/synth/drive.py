"""Write one synthetic drive into a root: KITTI raw layout, depth-benchmark layout, ground truth.

Output under ``out`` (:class:`kittiprep.io.layout.SynthRoot`; other drives and dates in it stay)::

    raw/<date>/calib_{cam_to_cam,velo_to_cam,imu_to_velo}.txt   the day's (written once per date, then checked)
    raw/<date>/<drive>/image_0{0..3}/data/%010d.png, image_0X/timestamps.txt   (0, 1: unless gray_cameras is off)
    raw/<date>/<drive>/velodyne_points/data/%010d.bin, timestamps{,_start,_end}.txt
    raw/<date>/<drive>/oxts/data/%010d.txt, timestamps.txt, dataformat.txt
    data_depth_annotated/{train,val}/<drive>/proj_depth/groundtruth/image_0{2,3}/%010d.png
    truth/<drive>/depth/image_0{2,3}/%010d.png      dense true depth (uint16, depth*256, 0 = sky)
    (the images are exposed at mid-sweep, ``velodyne_points/timestamps.txt``; see timeline.py)
    truth/<drive>/lidar/%010d.npz                   per scan point: visibility, time, deskewed, vehicle
    truth/<drive>/vehicles.npz                      the moving vehicles: kind, size, pose at each exposure
    truth/<drive>/moving/image_0{2,3}/%010d.npz     "vehicle" (H, W) int16: index into vehicles.npz, -1: none
    truth/<drive>/poses_cam02.txt                   T_world_cam2 per frame, 12 values row-major
    truth/<drive>/meta.json
"""

from __future__ import annotations

import json
import shutil
import time
from dataclasses import dataclass
from functools import partial
from pathlib import Path

import numpy as np

from kitbase.atomic import write_bytes_atomic
from kittiprep import __version__
from kittiprep.calibration import invert_rigid, load_calibration
from kittiprep.io.images import save_npz, write_depth_png, write_gray, write_rgb
from kittiprep.io.layout import CALIB_FILES, COLOR_CAMS, DEPTH_SUBSETS, OCCLUDED, OUTSIDE, VISIBLE
from kittiprep.io.oxts import DATAFORMAT, write_oxts
from kittiprep.io.timestamps import write_timestamps
from kittiprep.io.velodyne import write_scan
from kittiprep.stage_runner import run_chunks
from kittiprep.synth.annotate import annotated_depth, misregister
from kittiprep.synth.camera import RectifiedCamera, rect0_pose, render, visible_from
from kittiprep.synth.config import SynthConfig
from kittiprep.synth.lidar import Sweep, simulate_sweep
from kittiprep.synth.oxts_sim import oxts_packets
from kittiprep.synth.stereo import grey, matchable
from kittiprep.synth.textures import to_display
from kittiprep.synth.timeline import with_earlier_frames
from kittiprep.synth.world import World, builtin_calibration

# Frames per task: each task also simulates the +-map_window neighbouring sweeps its first and last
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
    key = (cfg.seed, cfg.frames, cfg.moving_vehicles, cfg.date)
    if key not in _cache:
        _cache.clear()
        _cache[key] = World(cfg.seed, cfg.frames, cfg.moving_vehicles, cfg.date)
    return _cache[key]


def _sweep(world: World, cfg: SynthConfig, frame: int) -> Sweep:
    t0, t1 = float(world.timeline.velo_start[frame]), float(world.timeline.velo_end[frame])
    return simulate_sweep(world, t0, t1, np.random.default_rng([cfg.seed, frame, 2]))


def _visibility(world: World, sweep: Sweep, T_world_cam: np.ndarray, camera: RectifiedCamera, time: float):
    """(N,) uint8 visibility code of each scan point in ``camera``."""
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


def _render_chunk(cfg: SynthConfig, frames: list[int]) -> list[FrameStats]:
    world = _world(cfg)
    calib, tl = world.calib, world.timeline
    paths = cfg.root.drive(cfg.date, cfg.drive_name)
    truth = cfg.root.truth_drive(cfg.drive_name)
    annotated_maps = cfg.root.annotated_maps(cfg.drive_name, cfg.subset)
    window, first = cfg.map_window, cfg.first_frame
    cameras = {c: RectifiedCamera.from_calibration(calib, c) for c in range(4)}
    directions = cameras[2].pixel_directions()  # identical for all four (same K)
    sweeps: dict[int, Sweep] = {}
    stats = []
    for frame in frames:
        # ``frame`` counts from the drive's first frame; its files are named first + frame.
        has_annotation = frame - window >= 0 and frame + window < cfg.frames
        needed = range(frame - window, frame + window + 1) if has_annotation else [frame]
        sweeps = {k: sweeps.get(k) or _sweep(world, cfg, k) for k in needed}
        sweep = sweeps[frame]
        write_scan(paths.scan(first + frame), sweep.scan)

        exposure = float(tl.velo_mid[frame])
        T_world_velo = world.T_world_velo(np.array([exposure]))[0]
        T_world_rect0 = rect0_pose(T_world_velo, calib)
        poses, images, depths = {}, {}, {}
        for c in cfg.cameras:
            poses[c] = cameras[c].T_world_cam(T_world_rect0)
            linear, depths[c], seen = render(world, cameras[c], poses[c], exposure, directions)
            noise_rng = np.random.default_rng([cfg.seed, frame, 10 + c])
            if c in COLOR_CAMS:
                images[c] = to_display(linear, noise_rng)
                write_rgb(paths.image(c, first + frame), images[c])
                write_depth_png(truth.depth(c, first + frame), depths[c])
                save_npz(truth.moving(c, first + frame), vehicle=seen)
            else:
                write_gray(paths.image(c, first + frame), to_display(grey(linear), noise_rng))
        if has_annotation:
            rngs, at = {k: np.random.default_rng([cfg.seed, frame, k, 3]) for k in needed}, T_world_velo[:3, 3]
            measured = [misregister(sweeps[k].world_measured, at, abs(k - frame), rngs[k]) for k in needed]
            accumulated = np.concatenate(measured)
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
                write_depth_png(annotated_maps.path(c, first + frame), annotated)
                density.append(float(np.count_nonzero(annotated) / annotated.size))
        T_velo_world = invert_rigid(T_world_velo)
        deskewed = sweep.world_measured @ T_velo_world[:3, :3].T + T_velo_world[:3, 3]
        lidar = {"visibility": np.stack(visibility, 1), "time": sweep.time - tl.velo_mid[frame]}
        save_npz(truth.lidar(first + frame), **lidar, deskewed=deskewed.astype(np.float32), vehicle=sweep.vehicle)
        moving = float(np.count_nonzero(sweep.vehicle >= 0) / max(len(sweep.vehicle), 1))
        stats.append(FrameStats(first + frame, len(sweep.scan), tuple(density), tuple(occluded), moving))
    return stats


def ensure_calibration(date_dir: Path, date: str) -> None:
    """Write the day's calibration files where they are missing; ValueError if those already
    there hold another calibration (a synthetic drive beside them would not match them)."""
    from kittiprep.synth.kitti_calib import write_kitti_calibration

    if not any((date_dir / name).exists() for name in CALIB_FILES):
        write_kitti_calibration(date_dir, date)
        return
    theirs, ours = load_calibration(date_dir), builtin_calibration(date)
    pairs = [(theirs.T_cam0_velo, ours.T_cam0_velo), (theirs.R_rect_00, ours.R_rect_00)]
    pairs += [(theirs.P_rect[c], ours.P_rect[c]) for c in ours.P_rect]
    if theirs.image_size != ours.image_size or not all(np.allclose(a, b, rtol=1e-6, atol=1e-9) for a, b in pairs):
        raise ValueError(
            f"{date_dir}: its calibration files are not the {date} calibration kittiprep synth uses "
            f"(image size {theirs.image_size[0]}x{theirs.image_size[1]}, fx {theirs.focal_length:g}); "
            "a synthetic drive there would not match them"
        )


def _write_static(cfg: SynthConfig, world: World) -> None:
    tl = world.timeline
    root, first = cfg.root, cfg.first_frame
    ensure_calibration(root.date_dir(cfg.date), cfg.date)
    paths = root.drive(cfg.date, cfg.drive_name)
    maps, truth = root.annotated_maps(cfg.drive_name, cfg.subset), root.truth_drive(cfg.drive_name)
    folders = [paths.scan_dir, paths.oxts_dir, truth.lidar(0).parent, *(paths.image_dir(c) for c in cfg.cameras)]
    folders += [d for c in COLOR_CAMS for d in (maps.cam_dir(c), truth.depth(c, 0).parent, truth.moving(c, 0).parent)]
    for folder in folders:
        folder.mkdir(parents=True, exist_ok=True)
    stamps = {paths.image_timestamps(c): tl.camera for c in cfg.cameras} | {paths.oxts_timestamps: tl.oxts}
    sweep_stamps = (("", tl.velo_mid), ("start", tl.velo_start), ("end", tl.velo_end))
    stamps |= {paths.scan_timestamps(which): times for which, times in sweep_stamps}
    for path, times in stamps.items():  # a line per frame index from 0
        write_timestamps(path, tl.base + with_earlier_frames(times, first))
    paths.oxts_dataformat.write_text(DATAFORMAT)
    for frame, packet in enumerate(oxts_packets(world, np.random.default_rng([cfg.seed, 99]))):
        write_oxts(paths.oxts(first + frame), packet)
    T_velo_cam2 = invert_rigid(world.calib.T_cam_velo(2))
    with open(truth.poses, "w") as fh:
        for T_world_velo in world.T_world_velo(tl.velo_mid):
            T = T_world_velo @ T_velo_cam2
            fh.write(" ".join(f"{v:.9e}" for v in T[:3].ravel()) + "\n")
    vehicles = world.traffic.vehicles
    poses = [world.traffic.poses(k, tl.velo_mid) for k in range(len(vehicles))]
    poses = np.stack(poses, 1) if poses else np.zeros((cfg.frames, 0, 4, 4))
    size = [[v.length, v.width, m.vertices[:, 2].max()] for v, m in zip(vehicles, world.traffic.meshes)]
    kind = np.array([v.kind for v in vehicles], dtype="<U9")
    np.savez_compressed(truth.vehicles, kind=kind, size=np.array(size).reshape(-1, 3), T_world_vehicle=poses)


def existing_drive(cfg: SynthConfig) -> list[Path]:
    """The folders of ``cfg``'s drive already in its root (raw, truth, annotated maps of either subset)."""
    root, name = cfg.root, cfg.drive_name
    folders = [root.drive(cfg.date, name).root, root.truth_drive(name).folder]
    folders += [root.annotated_maps(name, s).folder.parents[1] for s in DEPTH_SUBSETS]
    return [p for p in folders if p.exists()]


def generate(cfg: SynthConfig, progress: bool = True) -> dict:
    """Generate the drive described by ``cfg`` and return a summary dict."""
    t0 = time.perf_counter()
    drive_dir = cfg.root.drive(cfg.date, cfg.drive_name).root
    existing = existing_drive(cfg)
    if existing and not cfg.overwrite:
        raise FileExistsError(f"{existing[0]}: drive already exists (use --overwrite to replace it)")
    for p in existing:
        shutil.rmtree(p)
    try:  # not resumable: an interrupted or failed generation leaves no drive (a rerun starts afresh)
        return _generate(cfg, t0, drive_dir, progress)
    except BaseException:
        for p in existing_drive(cfg):
            shutil.rmtree(p, ignore_errors=True)
        raise


def _generate(cfg: SynthConfig, t0: float, drive_dir: Path, progress: bool) -> dict:
    world = _world(cfg)
    _write_static(cfg, world)
    chunk = int(np.clip(-(-cfg.frames // cfg.n_jobs), MIN_CHUNK, MAX_CHUNK))
    work = partial(_render_chunk, cfg)
    with run_chunks(work, range(cfg.frames), chunk=chunk, jobs=cfg.n_jobs, desc="synth", progress=progress) as results:
        stats = sorted((s for part in results for s in part), key=lambda s: s.frame)
    densities = [d for s in stats for d in s.annotated_density]
    summary = {"drive": str(drive_dir), "frames": cfg.frames, "seconds": round(time.perf_counter() - t0, 2)}
    summary["points_per_scan"] = float(np.mean([s.n_points for s in stats]))
    summary["annotated_frames"] = sum(1 for s in stats if s.annotated_density)
    summary["annotated_density"] = float(np.mean(densities)) if densities else 0.0
    summary["occluded_fraction"] = float(np.mean([o for s in stats for o in s.occluded_fraction]))
    summary["moving_fraction"] = float(np.mean([s.moving_fraction for s in stats]))
    summary |= {"moving_vehicles": len(world.traffic.vehicles), "image_size": list(world.calib.image_size)}
    # No timing in meta.json: the same seed must give the same bytes.
    meta = {"generator": "kittiprep synth", "version": __version__, "seed": cfg.seed, "frames": cfg.frames}
    meta["drive"] = cfg.drive_name
    copied = ("date", "first_frame", "subset", "map_window", "moving_vehicles", "stereo_check")
    meta |= {k: getattr(cfg, k) for k in copied}
    meta["cameras"] = list(cfg.cameras)
    meta["visibility_codes"] = {"outside": OUTSIDE, "visible": VISIBLE, "occluded": OCCLUDED}
    meta["summary"] = {k: v for k, v in summary.items() if k not in ("seconds", "drive")}
    meta_path = cfg.root.truth_drive(cfg.drive_name).meta
    write_bytes_atomic(meta_path, (json.dumps(meta, indent=2) + "\n").encode())  # written last: the drive is whole
    return summary
