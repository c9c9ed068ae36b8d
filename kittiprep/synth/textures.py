"""Band-limited procedural textures and shading for the synthetic cameras.

Textures are sums of octaves of one seamless noise tile sampled at world coordinates; an octave
fades out where its features are smaller than about two pixels, so the two stereo views see the
same (not aliased) texture, which the photometric losses need.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from kittiprep.synth.scene import Material

TILE = 256
# Feature sizes of the octaves in metres (noise features are ~8 texels wide).
OCTAVES = (0.03, 0.12, 0.5, 2.0)


def make_noise_tile(rng: np.random.Generator, size: int = TILE, cell: int = 8) -> np.ndarray:
    """Seamless smooth noise tile (size, size) float32 in [0, 1]."""
    n = size // cell
    lattice = rng.random((n, n)).astype(np.float32)
    big = cv2.resize(np.tile(lattice, (3, 3)), (3 * size, 3 * size), interpolation=cv2.INTER_CUBIC)
    tile = big[size : 2 * size, size : 2 * size]
    tile = (tile - tile.min()) / (tile.max() - tile.min())
    return np.ascontiguousarray(tile)


def sample_tile(tile: np.ndarray, a: np.ndarray, b: np.ndarray, texel: float) -> np.ndarray:
    """Bilinear, wrapping lookup of ``tile`` at world coordinates (a, b) / texel -> (N,) float32."""
    size, n = tile.shape[0], a.size
    # remap wants a 2D map with sides < 32767: lay the points out in rows of 1024.
    rows = -(-n // 1024)
    u, v = np.zeros((2, rows * 1024), dtype=np.float32)
    u[:n], v[:n] = np.mod(a / texel, size), np.mod(b / texel, size)
    out = cv2.remap(tile, u.reshape(rows, 1024), v.reshape(rows, 1024), cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP)
    return out.reshape(-1)[:n]


def fractal(tile: np.ndarray, a: np.ndarray, b: np.ndarray, footprint: np.ndarray, amps: tuple[float, ...]):
    """Sum of octaves, centred on 0, each faded by the pixel footprint (m) -> (N,)."""
    out = np.zeros(a.shape, dtype=np.float32)
    inv_footprint = (0.5 / footprint).astype(np.float32)
    for k, (feature, amp) in enumerate(zip(OCTAVES, amps)):
        if amp == 0:
            continue
        fade = np.clip(feature * inv_footprint - 1.0, 0.0, 1.0)
        # Decorrelate octaves by offsetting them.
        out += amp * fade * (sample_tile(tile, a + 37.1 * k, b + 11.3 * k, feature / 8.0) - 0.5)
    return out


def surface_coords(points: np.ndarray, normals: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(a, b, vertical)`` (N,): texture coordinates, (x, y) on horizontal faces, (along, z) on vertical ones."""
    vertical = np.abs(normals[:, 2]) < 0.7
    tangent = np.stack([-normals[:, 1], normals[:, 0]], 1)
    tangent /= np.maximum(np.linalg.norm(tangent, axis=1, keepdims=True), 1e-9)
    along = points[:, 0] * tangent[:, 0] + points[:, 1] * tangent[:, 1]
    a = np.where(vertical, along, points[:, 0])
    b = np.where(vertical, points[:, 2], points[:, 1])
    return a, b, vertical


# Per-material octave amplitudes (fine -> coarse).
AMPLITUDES = {
    Material.ROAD: (0.5, 0.35, 0.25, 0.15),
    Material.SIDEWALK: (0.35, 0.35, 0.2, 0.1),
    Material.MARKING: (0.15, 0.1, 0.1, 0.0),
    Material.BUILDING: (0.25, 0.35, 0.3, 0.2),
    Material.CAR: (0.05, 0.1, 0.1, 0.0),
    Material.GLASS: (0.1, 0.3, 0.6, 0.4),
    Material.POLE: (0.2, 0.3, 0.1, 0.0),
    Material.TRUNK: (0.6, 0.4, 0.2, 0.0),
    Material.FOLIAGE: (0.9, 0.8, 0.5, 0.2),
    Material.FAR: (0.2, 0.3, 0.4, 0.4),
    Material.GRASS: (0.7, 0.5, 0.4, 0.3),
    Material.SIGN: (0.05, 0.05, 0.0, 0.0),
}


def window_mask(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Regular window grid on facades (above the ground floor door height)."""
    fa = np.mod(a / 2.6, 1.0)
    fb = np.mod((b - 0.4) / 3.1, 1.0)
    return (fa > 0.22) & (fa < 0.78) & (fb > 0.35) & (fb < 0.85) & (b > 1.0)


def sky_color(directions: np.ndarray, tile: np.ndarray) -> np.ndarray:
    """(N, 3) world ray directions -> (N, 3) linear RGB: a gradient with soft clouds."""
    d = directions / np.linalg.norm(directions, axis=1, keepdims=True)
    up = np.clip(d[:, 2], 0.0, 1.0)[:, None]
    horizon, zenith = np.array([0.75, 0.82, 0.92]), np.array([0.3, 0.5, 0.85])
    color = horizon * (1 - up**0.5) + zenith * up**0.5
    cz = np.maximum(d[:, 2], 0.05)
    cloud = sample_tile(tile, d[:, 0] / cz * 300.0, d[:, 1] / cz * 300.0, 2.5)
    cloud = np.clip((cloud - 0.45) * 2.5, 0, 1)[:, None] * 0.6
    return color * (1 - cloud) + cloud * np.array([0.95, 0.95, 0.97])


# Mirror-like coats: the share of the reflected environment at normal incidence (Schlick's
# approximation raises it towards 1 at grazing angles). It depends on the viewpoint, so the two
# cameras see them differently, as on real car paint and windows, where stereo matching fails.
SPECULAR = {Material.GLASS: 0.45, Material.CAR: 0.2}
GROUND_REFLECTION = np.array([0.22, 0.22, 0.23])


def reflection(view: np.ndarray, normals: np.ndarray, tile: np.ndarray) -> np.ndarray:
    """(N, 3) linear RGB that a mirror with ``normals`` (facing the viewer) shows along ``view`` (N, 3) unit rays."""
    r = view - 2.0 * np.einsum("ij,ij->i", view, normals)[:, None] * normals
    env = np.tile(GROUND_REFLECTION, (len(r), 1)).astype(np.float32)
    up = r[:, 2] > 0.0
    if up.any():
        env[up] = sky_color(r[up], tile)
    return env


@dataclass(frozen=True)
class Surface:
    """N surface hits seen by a camera: ``points`` (N, 3) where the texture is looked up (world point,
    or a vehicle's own frame), ``normals`` (N, 3) world unit normals facing the viewer, ``view`` (N, 3)
    unit viewing rays, ``distance`` (N,) m from the camera (haze), ``footprint`` (N,) one pixel's size
    on the surface (m), ``material`` (N,) and ``base_color`` (N, 3)."""

    points: np.ndarray
    normals: np.ndarray
    view: np.ndarray
    distance: np.ndarray
    footprint: np.ndarray
    material: np.ndarray
    base_color: np.ndarray


def shade(s: Surface, tile: np.ndarray, sun: np.ndarray) -> np.ndarray:
    """(N, 3) float32 linear RGB of surface hits; ``sun``: (3,) unit direction towards the sun."""
    normals, view, material, footprint = s.normals, s.view, s.material, s.footprint
    a, b, vertical = surface_coords(s.points, normals)
    albedo = s.base_color.astype(np.float32).copy()
    variation = np.zeros(len(s.points), dtype=np.float32)
    for mat, amps in AMPLITUDES.items():
        sel = np.nonzero(material == mat)[0]
        if sel.size:
            variation[sel] = fractal(tile, a[sel], b[sel], footprint[sel], amps)
    albedo *= (1.0 + variation)[:, None]
    windows = np.nonzero((material == Material.BUILDING) & vertical & window_mask(a, b))[0]
    if windows.size:
        albedo[windows] = np.array([0.12, 0.15, 0.2]) * (1.0 + 1.5 * variation[windows])[:, None]
    light = 0.45 + 0.7 * np.clip(normals @ sun, 0.0, 1.0)
    color = albedo * light[:, None]
    for mat, f0 in SPECULAR.items():
        sel = np.nonzero(material == mat)[0]
        if sel.size:
            cos = np.clip(-np.einsum("ij,ij->i", view[sel], normals[sel]), 0.0, 1.0)
            w = (f0 + (1.0 - f0) * (1.0 - cos) ** 5)[:, None]
            color[sel] = (1.0 - w) * color[sel] + w * reflection(view[sel], normals[sel], tile)
    haze = (1.0 - np.exp(-s.distance / 350.0))[:, None]
    return (color * (1 - haze) + haze * np.array([0.75, 0.8, 0.88])).astype(np.float32)


def to_display(linear: np.ndarray, rng: np.random.Generator, noise: float = 1.5) -> np.ndarray:
    """Linear RGB/grey in [0, 1] -> uint8 with gamma and sensor noise."""
    img = 255.0 * np.sqrt(np.clip(linear, 0, 1))  # gamma 2
    img += rng.standard_normal(size=img.shape, dtype=np.float32) * np.float32(noise)
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)
