"""Precision/recall of annotation-free occlusion filters (prints the table; picks defaults).

Scored against (1) the true visibility of every LiDAR point in a synthetic drive and
(2) the artifacts that the annotated map reveals on the real sample frame. The default
of ``kittiprep.geometry.occlusion`` is the candidate with the best worst case of the
four figures (precision and recall on both): the scan method's default
(``filter_occluded_scan_maps``) is the best candidate overall, the window method's
(``filter_occluded``, map only) the best window. ``R real>20%`` is the recall over
the real artifacts more than 20% farther than the annotation (the clear ones). The
cost of the default scan method is timed on the real frame.

Usage: python bench/studies/occlusion_filter.py [--synth DIR] [--sample ../shared/kitti_sample] [--top N]
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from collections.abc import Callable, Iterable
from pathlib import Path

import numpy as np

from kittiprep.audit.filter_eval import LabelledMap, clear_recall, real_maps, score, synthetic_maps
from kittiprep.geometry import occlusion
from kittiprep.geometry.occlusion import flag_occluded, scan_occlusion_maps
from kittiprep.geometry.scan_mesh import MeshParams
from kittiprep.io.layout import GROUNDTRUTH, DrivePaths, depth_maps
from kittiprep.lidar_maps import project_frame
from kittiprep.synth.config import SynthConfig
from kittiprep.synth.drive import generate

REPO = Path(__file__).resolve().parents[2]


def hpr_flags(depth: np.ndarray, K: np.ndarray, radius_factor: float) -> np.ndarray:
    """Pixels whose points open3d's hidden point removal finds hidden from the camera."""
    import open3d as o3d

    rows, cols = np.nonzero(depth > 0)
    z = depth[rows, cols].astype(np.float64)
    xyz = np.stack([(cols - K[0, 2]) * z / K[0, 0], (rows - K[1, 2]) * z / K[1, 1], z], 1)
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(xyz))
    extent = float(np.linalg.norm(xyz.max(0) - xyz.min(0)))
    _, visible = cloud.hidden_point_removal([0.0, 0.0, 0.0], extent * radius_factor)
    hidden = np.ones(len(z), dtype=bool)
    hidden[np.asarray(visible)] = False
    flags = np.zeros(depth.shape, dtype=bool)
    flags[rows[hidden], cols[hidden]] = True
    return flags


class SurfaceFlags:
    """Memo of the scan method's flags: every surface of ``params`` for a map, computed in one pass."""

    def __init__(self, params: Iterable[MeshParams]):
        self.params = tuple(dict.fromkeys(params))
        self._done: dict[int, tuple[LabelledMap, dict[MeshParams, np.ndarray]]] = {}

    def __call__(self, m: LabelledMap, params: MeshParams) -> np.ndarray:
        """(H, W) bool: the pixels of ``m`` whose points the surface built with ``params`` hides."""
        if m.scan is None or m.calib is None:
            raise ValueError("the scan method needs the map's scan and calibration (LabelledMap.scan, .calib)")
        if id(m) not in self._done:  # the map is kept with its flags, so its id is not reused
            _, hidden = scan_occlusion_maps(m.scan, m.calib, (m.cam,), m.motion, self.params)[m.cam]
            self._done[id(m)] = (m, dict(zip(self.params, hidden)))
        return self._done[id(m)][1][params]


def mesh_name(p: MeshParams) -> str:
    return f"mesh e={p.edge_ratio:g} s={p.skirt:g}"


def candidates() -> dict[str, Callable[[LabelledMap], np.ndarray]]:
    """The filters scored, by name."""
    out: dict[str, Callable[[LabelledMap], np.ndarray]] = {}
    for k in (3, 5, 7, 9):
        for t in (0.1, 0.3, 0.5, 1.0):
            for r in (0.0, 0.02, 0.05, 0.1):
                out[f"window k={k} t={t} r={r}"] = lambda m, k=k, t=t, r=r: flag_occluded(m.depth, k, t, r)
    for f in (100.0, 1000.0, 3000.0, 10000.0):
        out[f"hpr radius={f:g}x"] = lambda m, f=f: hpr_flags(m.depth, m.K, f)
    surfaces = [MeshParams(edge_ratio=e, skirt=s) for e in (0.05, 0.1) for s in (0.0, 0.5, 0.6, 0.75, 0.9, 1.0)]
    flags = SurfaceFlags(surfaces)
    for p in surfaces:
        out[mesh_name(p)] = lambda m, p=p: flags(m, p)
    for e in (0.05, 0.1):
        for t in (0.3, 0.5):
            for r in (0.02, 0.05):
                for veto in (0.9, 1.0):
                    for sure in (0.0, 0.5):
                        pv, ps = MeshParams(edge_ratio=e, skirt=veto), MeshParams(edge_ratio=e, skirt=sure)
                        name = f"window k=5 t={t} r={r} & {mesh_name(pv)} | s={sure:g}"
                        out[name] = lambda m, t=t, r=r, pv=pv, ps=ps: (
                            (flag_occluded(m.depth, 5, t, r) & flags(m, pv)) | flags(m, ps)
                        )
    return out


def default_name() -> str:
    """The candidate name of the library's default scan method."""
    window = f"window k={occlusion.SCAN_KERNEL} t={occlusion.SCAN_THRESHOLD} r={occlusion.SCAN_RELATIVE}"
    return f"{window} & {mesh_name(occlusion.DEFAULT_VETO)} | s={occlusion.DEFAULT_SURE.skirt:g}"


def time_default(real, repeats: int = 5) -> tuple[float, float]:
    """Milliseconds per frame of ``project_frame`` and of the default scan filter (same cameras)."""
    m = real[0]
    cams = tuple(x.cam for x in real)
    out = []
    for fn in (
        lambda: project_frame(m.scan, m.calib, cams, m.motion),
        lambda: occlusion.filter_occluded_scan_maps(m.scan, m.calib, cams, m.motion),
    ):
        fn()
        t0 = time.perf_counter()
        for _ in range(repeats):
            fn()
        out.append((time.perf_counter() - t0) / repeats * 1e3)
    return out[0], out[1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--synth", type=Path, default=REPO / "data" / "bench" / "synth50")
    parser.add_argument("--sample", type=Path, default=REPO.parent / "shared" / "kitti_sample")
    parser.add_argument("--top", type=int, default=30, help="rows of the table to print (0: all)")
    args = parser.parse_args()
    cfg = SynthConfig(out=args.synth, frames=50, seed=0)
    drive = cfg.root.raw / cfg.date / cfg.drive_name
    if not DrivePaths(drive).scan(49).exists():
        print("generating the 50-frame synthetic drive (once) ...")
        generate(dataclasses.replace(cfg, overwrite=True), progress=False)
    synth = synthetic_maps(drive, cfg.root.truth_drive(cfg.drive_name).folder, range(5, 45, 4))
    sample_drive = args.sample / "raw/2011_09_26/2011_09_26_drive_0001_sync"
    real = (
        real_maps(
            sample_drive,
            depth_maps(args.sample / "data_depth_annotated", sample_drive.name, GROUNDTRUTH, "train").folder,
            5,
        )
        if sample_drive.is_dir()
        else []
    )
    rows = []
    for name, fn in candidates().items():
        ps, rs, ns = score(fn, synth)
        pr, rr, nr = score(fn, real) if real else (float("nan"),) * 2 + (0,)
        rows.append((name, ps, rs, pr, rr, clear_recall(fn, real) if real else float("nan")))
    nc = sum(int((m.clear & m.scored).sum()) for m in real)
    print(
        f"labels: synthetic {ns} occluded points in {len(synth)} maps; real {nr} artifacts ({nc} clear) in {len(real)} maps"
    )
    worst = lambda r: min(v for v in r[1:5] if v == v)  # noqa: E731
    rows.sort(key=lambda r: -worst(r))
    print(f"{'filter':<52} {'P synth':>8} {'R synth':>8} {'P real':>8} {'R real':>8} {'R real>20%':>11} {'worst':>7}")
    for row in rows[: args.top or None]:
        name, *values = row
        print(f"{name:<52} " + " ".join(f"{v:>8.3f}" for v in values[:4]) + f" {values[4]:>11.3f} {worst(row):>7.3f}")
    synth_worst = lambda r: min(r[1], r[2])  # noqa: E731
    print("best on the synthetic truth alone (worst of P synth, R synth):")
    for row in sorted(rows, key=lambda r: -synth_worst(r))[:5]:
        name, *values = row
        print(f"{name:<52} " + " ".join(f"{v:>8.3f}" for v in values[:4]) + f" {values[4]:>11.3f} {worst(row):>7.3f}")
    current = default_name()
    mine = next((r for r in rows if r[0] == current), None)
    print(
        f"best worst-case: {rows[0][0]}; library default (scan method): {current}"
        + (f", worst {worst(mine):.3f}" if mine else " (not a candidate)")
    )
    window = f"window k={occlusion.DEFAULT_KERNEL} t={occlusion.DEFAULT_THRESHOLD} r={occlusion.DEFAULT_RELATIVE}"
    print(f"library default (window method, map only): {window}")
    if real:
        t_project, t_filter = time_default(real)
        n = len(real)
        print(
            f"cost on the real frame ({n} cameras): project_frame {t_project:.0f} ms, filter_occluded_scan_maps {t_filter:.0f} ms "
            f"({t_filter / n:.0f} ms per camera, {(t_filter - t_project) / n:.0f} ms per camera over the projection)"
        )


if __name__ == "__main__":
    main()
