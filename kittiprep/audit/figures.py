"""Pictures of the audit: Figure-3-like overlays and artifact fraction by distance."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from kitbase.protocol import MAX_DEPTH_M
from kittiprep.agreement import FARTHER, NEARER, UNSUPPORTED
from kittiprep.io.images import read_rgb, write_rgb


def depth_colors(depth: np.ndarray) -> np.ndarray:
    """(N,) depths -> (N, 3) uint8 RGB, near = red, far = blue (inverse-depth scale)."""
    inv = np.clip(1.0 / np.maximum(depth, 1e-3) / (1.0 / 3.0), 0, 1)  # 3 m and nearer = full
    lut = cv2.applyColorMap(np.arange(256, dtype=np.uint8)[:, None], cv2.COLORMAP_JET)[:, 0, ::-1]
    return lut[np.rint(inv * 255).astype(int)]


ARTIFACT_COLOUR, NEARER_COLOUR = (255, 0, 255), (255, 255, 255)
DIM = 0.45  # brightness of the points the annotation does not cover
# What the overlay draws, each mark with the words its legend gives it (every mark drawn is listed).
LEGEND = (
    ("depth", "LiDAR point by depth: red near (3 m), blue far"),
    (UNSUPPORTED, "dimmed: no annotated depth to compare"),
    (FARTHER, "magenta x: occlusion artifact (farther than the annotation)"),
    (NEARER, "white ring: nearer than the annotation"),
)
LEGEND_ROW = 18  # pixels per legend line


def _mark(canvas: np.ndarray, kind: object, r: int, c: int) -> None:
    if kind == FARTHER:
        cv2.drawMarker(canvas, (c, r), ARTIFACT_COLOUR, cv2.MARKER_TILTED_CROSS, 7, 1)
    elif kind == NEARER:
        cv2.circle(canvas, (c, r), 3, NEARER_COLOUR, 1)


def _legend(width: int) -> np.ndarray:
    """A band with each of :data:`LEGEND`'s marks drawn as in the picture, and its words."""
    band = np.zeros((LEGEND_ROW * len(LEGEND) + 4, width, 3), np.uint8)
    ramp = depth_colors(np.geomspace(3.0, MAX_DEPTH_M, 24))
    for i, (kind, words) in enumerate(LEGEND):
        r = LEGEND_ROW * i + LEGEND_ROW // 2 + 2
        if kind in ("depth", UNSUPPORTED):
            colours = ramp if kind == "depth" else (ramp * DIM).astype(np.uint8)
            band[r - 2 : r + 2, 8 : 8 + len(ramp)] = colours[None]
        else:
            _mark(band, kind, r, 20)
        cv2.putText(band, words, (40, r + 5), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 255), 1, cv2.LINE_AA)
    return band


def overlay_figure(path: Path, image_path: Path, raw: np.ndarray, classes: np.ndarray, title: str) -> None:
    """The image with the LiDAR points marked as :data:`LEGEND` says, and that legend under it."""
    image = read_rgb(image_path)
    canvas = (image * 0.55).astype(np.uint8)
    rows, cols = np.nonzero(raw > 0)
    colors = depth_colors(raw[rows, cols])
    dim = classes[rows, cols] == UNSUPPORTED
    colors[dim] = (colors[dim] * DIM).astype(np.uint8)
    canvas[rows, cols] = colors
    for kind in (FARTHER, NEARER):
        for r, c in zip(*np.nonzero(classes == kind)):
            _mark(canvas, kind, int(r), int(c))
    cv2.putText(canvas, title, (8, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1, cv2.LINE_AA)
    write_rgb(path, np.concatenate([canvas, _legend(canvas.shape[1])]))


def artifact_by_distance_plot(path: Path, bins: np.ndarray, series: dict[str, tuple], title: str) -> None:
    """Line plot of artifacts / overlap per distance bin, one line per series label."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    centers = 0.5 * (bins[1:] + bins[:-1])
    fig, ax = plt.subplots(figsize=(7, 4), dpi=110)
    for label, (overlap, artifacts) in series.items():
        with np.errstate(invalid="ignore", divide="ignore"):
            frac = np.where(overlap > 0, artifacts / np.maximum(overlap, 1), np.nan)
        ax.plot(centers, 100 * frac, marker="o", label=label)
    ax.set(xlabel="annotated depth (m)", ylabel="occlusion artifacts (% of overlapping points)", title=title)
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
