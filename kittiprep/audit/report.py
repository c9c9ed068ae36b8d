"""Writing the audit report: ``report.json``, ``report.csv``, ``summary.txt``, figures (:mod:`kittiprep.io.layout`)."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np

from kitbase.metrics import METRIC_NAMES
from kittiprep import __version__
from kittiprep.audit.config import AuditConfig
from kittiprep.audit.summary import distance_bins, summarize
from kittiprep.io.layout import AUDIT_DISTANCE_FIGURE, AUDIT_FIGURES, AUDIT_REPORT, AUDIT_SUMMARY, AUDIT_TABLE
from kittiprep.raw_drive import render_missing

PAPER_RAW_ROW = {"overlap_fraction": 0.5489, "abs_rel": 0.010, "sq_rel": 0.126, "rmse": 1.209, "rmse_log": 0.054}
PAPER_RAW_ROW |= {"a1": 0.993, "a2": 0.996, "a3": 0.998}


BY_DISTANCE = ("overlap_by_distance", "artifacts_by_distance")


def _clean(value):
    return None if isinstance(value, float) and math.isnan(value) else value


def write_report(folder: Path, cfg: AuditConfig, drive: Path, result, projection: dict | None = None) -> None:
    """Write every report file into ``folder`` (the caller renames it into place); ``projection``:
    the settings of the maps audited (the flags' ``meta.json`` has them too)."""
    from kittiprep.audit.figures import artifact_by_distance_plot

    rows = [e.row() for e in result.entries]
    summary = summarize(result.entries)
    config = {"threshold": cfg.threshold, "min_depth": cfg.min_depth, "max_depth": cfg.max_depth}
    config |= {"cams": list(cfg.cams), "projected": str(cfg.projected) if cfg.projected else None}
    doc = {
        "generator": "kittiprep audit-occlusions",
        "version": __version__,
        "drive": str(drive),
        "config": config | {"projection": projection},
        "definitions": {
            "n_points": "raw LiDAR points (filled pixels of the z-buffered map) within the depth range",
            "overlap_fraction": "raw points with an annotation at their pixel / n_points",
            "metrics": "raw LiDAR against the annotated map over the overlap (per frame; summary = mean over frames)",
            "artifact_fraction": "raw points farther than the annotation by more than threshold / overlapping points",
        },
        "paper_raw_lidar_row": PAPER_RAW_ROW,
        "frames_without_annotation": {str(c): f for c, f in result.frames_without_annotation.items()},
        "skipped_frames": {str(f): r for f, r in result.skipped.items()},
        "notice": result.notice or None,
        "entries": [{k: _clean(v) for k, v in r.items()} for r in rows],
        "summary": [{k: _clean(v) for k, v in g.items()} for g in summary["groups"]],
    }
    (folder / AUDIT_REPORT).write_text(json.dumps(doc, indent=1) + "\n")
    empty = ["frame", "cam", "deskew", "n_points", "overlap_fraction", *METRIC_NAMES, "artifact_fraction"]
    fields = list(rows[0]) if rows else empty
    with open(folder / AUDIT_TABLE, "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=fields, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)
        for g in summary["groups"]:
            writer.writerow({k: g.get(k, "") for k in fields})
    text = render_summary(summary["groups"], result.frames_without_annotation, result.skipped, result.notice)
    (folder / AUDIT_SUMMARY).write_text(text + "\n")
    series = {}
    for deskew in result.deskew_variants:
        for cam in cfg.cams:
            sel = [e for e in result.entries if e.cam == cam and e.deskew == deskew]
            if sel:
                overlap, artifacts = (np.sum([getattr(e, k) for e in sel], 0) for k in BY_DISTANCE)
                series[f"cam {cam}, deskew {deskew}"] = (overlap, artifacts)
    if series:
        path, title = folder / AUDIT_FIGURES / AUDIT_DISTANCE_FIGURE, f"{drive.name}: occlusion artifacts by distance"
        artifact_by_distance_plot(path, distance_bins(cfg.max_depth), series, title)


def render_summary(groups: list[dict], without: dict[int, list[int]], skipped: dict | None = None, notice: str = ""):
    """A table a person reads: one line per camera and motion compensation, and the paper's row."""
    metrics = " ".join(f"{m:>8}" for m in METRIC_NAMES)
    lines = [f"{'cam':>3} {'deskew':>6} {'frames':>6} {'points':>9} {'overlap':>8} {metrics} {'artifacts':>9}"]
    for g in groups:
        scores = " ".join(f"{g[m]:>8.4f}" for m in METRIC_NAMES)
        row = f"{g['cam']:>3} {str(g['deskew']):>6} {g['frames']:>6} {g['n_points']:>9}"
        lines.append(f"{row} {100 * g['overlap_fraction']:>7.2f}% {scores} {100 * g['artifact_fraction']:>8.2f}%")
    p = PAPER_RAW_ROW
    paper = " ".join(f"{p[m]:>8.4f}" for m in METRIC_NAMES)
    lines.append(f"{'paper (Eigen, raw LiDAR)':>25} {'':>9} {100 * p['overlap_fraction']:>7.2f}% {paper}")
    for cam, frames in without.items():
        some = f" ({frames[:5]}{' ...' if len(frames) > 5 else ''})" if frames else ""
        lines.append(f"camera {cam}: {len(frames)} frames without an annotated map{some}")
    if skipped:
        some = sorted(skipped)
        first = f"{some[:5]}{' ...' if len(some) > 5 else ''}; all in report.json skipped_frames"
        lines.append(
            f"{len(skipped)} annotated frames skipped, inputs missing: {render_missing(skipped.items())} ({first})"
        )
    if notice:
        lines.append(f"notice: {notice}")
    return "\n".join(lines)
