"""Procedural textures of the synthetic street: asphalt, markings, sidewalks, facades, sky, road users.

Every texture is linear reflectance (albedo, float32 RGB in [0, 1]) plus an emissive layer (lights that shine at
night); the generator bakes `albedo * illumination + emissive` once per sequence. Band-limited noise keeps the
far ground from shimmering into false events.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

LUMA = np.array([0.299, 0.587, 0.114], np.float32)
POOL_SIGMA_M = 3.0  # a street lamp's pool of light at night: a Gaussian of this width on the ground
POOL_REACH_M = 45.0  # exp(-d^2 / (2 sigma^2)) is below float32's smallest subnormal from 43.3 m on


@dataclass(frozen=True)
class Texture:
    """A planar texture: albedo RGB (H, W, 3), emissive RGB (same) and alpha (H, W) for silhouettes."""

    albedo: NDArray[np.float32]
    emissive: NDArray[np.float32]
    alpha: NDArray[np.float32]
    texel_m: float  # metres per texel

    def baked(self, illumination: float) -> NDArray[np.float32]:
        """Linear radiance RGB under the given ambient illumination, lights included."""
        return (self.albedo * np.float32(illumination) + self.emissive).astype(np.float32)


def noise(
    rng: np.random.Generator, shape: tuple[int, int], scales: tuple[float, ...], weights: tuple[float, ...]
) -> np.ndarray:
    """Zero-mean multi-octave noise: white noise blurred at each scale (texels), weighted and summed."""
    out = np.zeros(shape, np.float32)
    for scale, weight in zip(scales, weights):
        layer = cv2.GaussianBlur(rng.standard_normal(shape).astype(np.float32), (0, 0), scale)
        out += weight * layer / (layer.std() + 1e-6)
    return out


def ground_texture(
    rng: np.random.Generator, length_m: float, half_width_m: float, texel_m: float, night: bool
) -> Texture:
    """Road along +Z: rows are Z (from 0), columns X (from -half_width). Asphalt, lanes, curbs, sidewalks,
    crosswalks and, at night, pools of street light."""
    rows, cols = int(length_m / texel_m), int(2 * half_width_m / texel_m)
    x = (np.arange(cols, dtype=np.float32) + 0.5) * texel_m - half_width_m
    z = (np.arange(rows, dtype=np.float32) + 0.5) * texel_m
    base = 0.12 + 0.006 * noise(rng, (rows, cols), (1.5, 4.0, 30.0), (0.3, 0.5, 0.9))
    road = np.abs(x) < 5.5
    sidewalk = ~road
    gray = np.where(road[None, :], base, 0.28 + 0.01 * noise(rng, (rows, cols), (1.5, 6.0), (0.5, 0.7)))
    # paving joints on the sidewalks every 0.5 m
    joints = ((np.mod(z, 0.5) < texel_m)[:, None] | (np.mod(x, 0.5) < texel_m)[None, :]) & sidewalk[None, :]
    gray = np.where(joints, gray * 0.7, gray)
    # curbs, solid edge lines, dashed centre line (3 m on, 6 m off), lane lines
    curb = (np.abs(np.abs(x) - 5.6) < 0.12)[None, :]
    gray = np.where(curb, 0.45, gray)
    edge = (np.abs(np.abs(x) - 5.2) < 0.08)[None, :]
    centre = (np.abs(x) < 0.07)[None, :] & (np.mod(z, 9.0) < 3.0)[:, None]
    gray = np.where(edge | centre, 0.75, gray)
    # crosswalks: 3 m deep bands of stripes at random places
    for zc in np.cumsum(rng.uniform(60, 140, size=int(length_m / 60) + 2)):
        band = (np.abs(z - zc) < 1.5)[:, None] & road[None, :] & (np.mod(x + 5.5, 1.0) < 0.5)[None, :]
        gray = np.where(band, 0.8, gray)
    gray = np.clip(gray, 0.02, 0.95)
    tint = np.array([1.0, 1.0, 1.02], np.float32)
    albedo = np.clip(gray[..., None] * tint, 0, 1).astype(np.float32)
    emissive = np.zeros_like(albedo)
    if night:  # warm pools of light under street lamps every 30 m on both sides
        for side in (-6.0, 6.0):
            for zc in np.arange(rng.uniform(5, 30), length_m, 30.0):
                # only the rows the pool reaches: beyond POOL_REACH_M it is exactly 0 in float32, adding nothing
                r0, r1 = np.searchsorted(z, [zc - POOL_REACH_M, zc + POOL_REACH_M])
                d2 = (x[None, :] - side) ** 2 + (z[r0:r1, None] - zc) ** 2
                pool = np.exp(-d2 / (2 * POOL_SIGMA_M**2)).astype(np.float32)
                emissive[r0:r1] += pool[..., None] * albedo[r0:r1] * np.array([0.25, 0.2, 0.11], np.float32)
    return Texture(albedo=albedo, emissive=emissive, alpha=np.ones((rows, cols), np.float32), texel_m=texel_m)


def facade_texture(rng: np.random.Generator, length_m: float, height_m: float, texel_m: float, night: bool) -> Texture:
    """Building fronts along +Z: rows are Z, columns height (from the ground up). Buildings of random width and
    colour, window grids, doors, dark alleys between blocks; lit windows at night."""
    rows, cols = int(length_m / texel_m), int(height_m / texel_m)
    albedo = np.zeros((rows, cols, 3), np.float32)
    emissive = np.zeros_like(albedo)
    z = 0.0
    while z < length_m:
        width = rng.uniform(8, 25)
        r0, r1 = int(z / texel_m), min(rows, int((z + width) / texel_m))
        if rng.random() < 0.12:  # an alley or side street: dark, deep
            albedo[r0:r1] = 0.04
            z += width * 0.5
            continue
        if r1 == r0:  # the street ends within this texel: no room for another building
            break
        colour = rng.uniform(0.25, 0.7, 3).astype(np.float32) * rng.uniform(0.7, 1.0)
        block = np.broadcast_to(colour, (r1 - r0, cols, 3)).copy()
        block *= (1 + 0.03 * noise(rng, (r1 - r0, cols), (1.5, 5.0), (0.5, 0.5)))[..., None]
        floor_h, win_w, win_h = rng.uniform(2.8, 3.5), rng.uniform(1.0, 1.6), rng.uniform(1.2, 1.8)
        spacing = win_w + rng.uniform(0.8, 1.6)
        zz = (np.arange(r1 - r0) + 0.5) * texel_m
        hh = (np.arange(cols) + 0.5) * texel_m
        in_win_z = np.mod(zz, spacing) < win_w
        in_win_h = (np.mod(hh, floor_h) > 0.9) & (np.mod(hh, floor_h) < 0.9 + win_h) & (hh > floor_h)
        window = in_win_z[:, None] & in_win_h[None, :]
        roof = hh > rng.uniform(12, height_m)
        block[window] = 0.06
        block[:, roof] = 0.0
        door = (np.abs(zz - rng.uniform(1, width - 1)) < 0.8)[:, None] & (hh < 2.2)[None, :]
        block[door] = 0.1
        albedo[r0:r1] = block
        if night:  # a fifth of the windows are lit, each one whole
            cell_z = (zz // spacing).astype(np.int64)
            cell_h = (hh // floor_h).astype(np.int64)
            lit_cells = rng.random((cell_z.max() + 1, cell_h.max() + 1)) < 0.2
            lit = window & lit_cells[cell_z[:, None], cell_h[None, :]]
            emissive[r0:r1][lit] = np.array([0.12, 0.1, 0.06], np.float32) * rng.uniform(0.4, 1.0)
        z += width
    alpha = (albedo.sum(axis=2) > 0).astype(np.float32)
    albedo[alpha == 0] = 0.0  # above the roofs the sky shows through (the renderer keeps the sky there)
    return Texture(albedo=albedo, emissive=emissive, alpha=alpha, texel_m=texel_m)


def sky_texture(rng: np.random.Generator, width_m: float, height_m: float, texel_m: float, horizon_m: float) -> Texture:
    """A far vertical backdrop: sky gradient with soft clouds above a distant skyline and haze below it.
    Rows are height (top first), columns X."""
    rows, cols = int(height_m / texel_m), int(width_m / texel_m)
    h = height_m - (np.arange(rows, dtype=np.float32) + 0.5) * texel_m - horizon_m  # height above the ground
    sky = 0.55 + 0.35 * np.clip(h / (0.5 * height_m), 0, 1)
    gray = np.broadcast_to(sky[:, None], (rows, cols)).astype(np.float32)
    clouds = np.clip(noise(rng, (rows, cols), (4.0, 12.0), (0.4, 0.8)), 0, None) * 0.08
    gray = gray + clouds * (h[:, None] > 0)
    skyline = 20 + 60 * np.abs(noise(rng, (1, cols), (30.0,), (1.0,))[0]).astype(np.float32)
    below = h[:, None] < skyline[None, :] * texel_m
    gray = np.where(below, 0.3 + 0.03 * noise(rng, (rows, cols), (2.0,), (1.0,)), gray)
    gray = np.where(h[:, None] < 0, 0.2, gray)
    blue = np.array([0.85, 0.95, 1.1], np.float32)
    albedo = np.clip(gray[..., None] * np.where(below[..., None], np.float32(1.0), blue), 0, 1).astype(np.float32)
    return Texture(
        albedo=albedo, emissive=np.zeros_like(albedo), alpha=np.ones((rows, cols), np.float32), texel_m=texel_m
    )


def road_user_texture(
    rng: np.random.Generator,
    kind: str,
    width_m: float,
    height_m: float,
    facing: str,
    night: bool,
    texel_m: float = 0.04,
) -> Texture:
    """Silhouette and paint of one road user seen from `facing` ('front', 'back' or 'side'): body, glass,
    wheels, lights; people as head, torso and legs."""
    rows, cols = max(4, int(height_m / texel_m)), max(4, int(width_m / texel_m))
    v = (np.arange(rows, dtype=np.float32) + 0.5) / rows  # 0 at the top, 1 at the ground
    u = (np.arange(cols, dtype=np.float32) + 0.5) / cols
    V, U = np.meshgrid(v, u, indexing="ij")
    colour = rng.uniform(0.05, 0.8, 3).astype(np.float32)
    albedo = np.broadcast_to(colour, (rows, cols, 3)).copy()
    emissive = np.zeros_like(albedo)
    alpha = np.ones((rows, cols), np.float32)
    if kind in ("pedestrian", "cyclist", "motorcyclist", "others"):
        person = (np.abs(U - 0.5) < 0.22) & (V > 0.12) & (V < 0.62)  # torso
        person |= ((U - 0.5) ** 2 / 0.02 + (V - 0.07) ** 2 / 0.005) < 1.0  # head
        legs = (V >= 0.62) & ((np.abs(U - 0.38) < 0.08) | (np.abs(U - 0.62) < 0.08))
        if kind == "pedestrian":
            alpha = (person | legs).astype(np.float32)
            albedo[V >= 0.62] = rng.uniform(0.05, 0.3)
        else:  # a rider on two wheels (or a scooter for 'others')
            wheel_v = 0.82
            wheels = (
                ((U - 0.5) ** 2 / 0.06 + (V - wheel_v) ** 2 / 0.03) < 1.0
                if facing == "side"
                else ((np.abs(U - 0.5) < 0.08) & (V > 0.65))
            )
            frame = (np.abs(U - 0.5) < 0.3) & (np.abs(V - 0.66) < 0.04)
            alpha = ((person & (V < 0.6)) | wheels | frame).astype(np.float32)
            albedo[wheels] = 0.03
        albedo[(V < 0.12)] = albedo[(V < 0.12)] * 0.5 + 0.25
    else:  # vehicles: car, truck, bus, train
        body_top = {"car": 0.05, "truck": 0.0, "bus": 0.0, "train": 0.0}[kind]
        alpha = (V >= body_top).astype(np.float32)
        if kind == "car":
            cabin = V < 0.45
            alpha = np.where(cabin & (np.abs(U - 0.5) > (0.42 if facing != "side" else 0.35)), 0.0, alpha)
        glass = (V > body_top + 0.06) & (V < 0.42) & (np.abs(U - 0.5) < 0.4)
        if facing == "side":
            glass &= np.mod(U * (8 if kind in ("bus", "train") else 3), 1.0) < 0.8
        albedo[glass] = 0.05
        wheels = (V > 0.85) & (
            ((np.abs(U - 0.15) < 0.08) | (np.abs(U - 0.85) < 0.08))
            if facing == "side"
            else ((np.abs(U - 0.12) < 0.08) | (np.abs(U - 0.88) < 0.08))
        )
        albedo[wheels] = 0.02
        if facing in ("front", "back"):
            lamps = (np.abs(V - 0.62) < 0.04) & (np.abs(np.abs(U - 0.5) - 0.38) < 0.06)
            light = np.array([1.0, 0.95, 0.85] if facing == "front" else [0.9, 0.05, 0.03], np.float32)
            albedo[lamps] = 0.7 * light
            emissive[lamps] = light * (3.0 if night else 0.3) * (1.0 if facing == "front" else 0.6)
    albedo *= (1 + 0.12 * noise(rng, (rows, cols), (1.0, 3.0), (0.6, 0.6)))[..., None]
    albedo = np.clip(albedo, 0, 1).astype(np.float32)
    return Texture(albedo=albedo, emissive=emissive * alpha[..., None], alpha=alpha, texel_m=texel_m)


def mip_levels(image: np.ndarray, levels: int) -> list[np.ndarray]:
    """Image pyramid (level 0 = full size), each level halving both sizes with area averaging."""
    out = [image]
    for _ in range(levels - 1):
        out.append(
            cv2.resize(
                out[-1], (max(1, out[-1].shape[1] // 2), max(1, out[-1].shape[0] // 2)), interpolation=cv2.INTER_AREA
            )
        )
    return out
