"""Rendering the synthetic street through a pinhole camera, one homography per textured plane.

A planar texture seen by a pinhole camera is a homography of it, so every surface (sky backdrop, facades, ground,
road users as billboards) is drawn with `cv2.warpPerspective`, far to near. Ground and facades are split into
depth bands, each drawn from the mip level whose texel is about one pixel there, so distant texture does not alias
into false events; each band touches only the image rows it covers. Facade texels above the roofs are NaN and let
the sky show through.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import cv2
import numpy as np
from numpy.typing import NDArray

from dsecmod.synth.linalg import matmul
from dsecmod.synth.textures import LUMA, Texture, mip_levels
from dsecmod.synth.world import STREET_HALF_WIDTH_M, EgoTrajectory, RoadUser

NEAR_M = 2.0
FAR_M = 160.0
SKY_DISTANCE_M = 2000.0


@dataclass(frozen=True)
class View:
    """A pinhole camera at one instant: X_cam = R X_world + t, pixels = K X_cam."""

    K: NDArray[np.float64]
    width: int
    height: int
    R: NDArray[np.float64]
    t: NDArray[np.float64]

    @property
    def centre(self) -> NDArray[np.float64]:
        return -matmul(self.R.T, self.t)

    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pixel coordinates (N, 2) and depths (N,) of world points (N, 3)."""
        cam = matmul(points, self.R.T) + self.t
        depth = cam[:, 2]
        pix = matmul(cam, self.K.T)
        return pix[:, :2] / pix[:, 2:3], depth


def plane_homography(
    view: View, corner: NDArray[np.float64], col_step: NDArray[np.float64], row_step: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Homography from texel (col, row) to pixels, texel centres at corner + (col+.5) col_step + (row+.5) row_step."""
    origin = corner + 0.5 * (col_step + row_step)
    columns = [matmul(view.R, col_step), matmul(view.R, row_step), matmul(view.R, origin) + view.t]
    return matmul(view.K, np.column_stack(columns))


@dataclass
class PlanarLayer:
    """A long textured plane along the road (ground or a facade): rows run along +Z from Z = 0."""

    levels: list[np.ndarray]  # mip pyramid, level 0 first; H x W (gray) or H x W x 3
    corner: np.ndarray  # world position of the texture's outer corner (texel edge)
    col_step: np.ndarray  # world step of one level-0 texel along the columns
    texel_m: float

    @property
    def row_step(self) -> np.ndarray:
        return np.array([0.0, 0.0, self.texel_m])

    def draw(self, canvas: np.ndarray, view: View, bands: list[tuple[float, float, int]]) -> None:
        z_cam = float(view.centre[2])
        for near, far, level in reversed(bands):  # far first; nearer bands overdraw the two-row overlap
            tex = self.levels[min(level, len(self.levels) - 1)]
            scale = 2.0 ** min(level, len(self.levels) - 1)
            step = self.texel_m * scale
            r0 = max(0, int(np.floor((z_cam + near) / step)))
            r1 = min(tex.shape[0], int(np.ceil((z_cam + far) / step)) + 2)
            if r1 - r0 < 2:
                continue
            col_step = self.col_step * scale
            row_step = self.row_step * scale
            corner = self.corner + r0 * row_step
            quad = np.array(
                [
                    corner,
                    corner + tex.shape[1] * col_step,
                    corner + (r1 - r0) * row_step,
                    corner + tex.shape[1] * col_step + (r1 - r0) * row_step,
                ]
            )
            pix, depth = view.project(quad)
            if np.any(depth <= 0.05):
                x0, y0, x1, y1 = 0, 0, view.width, view.height
            else:
                x0 = int(np.clip(np.floor(pix[:, 0].min()) - 1, 0, view.width))
                x1 = int(np.clip(np.ceil(pix[:, 0].max()) + 2, 0, view.width))
                y0 = int(np.clip(np.floor(pix[:, 1].min()) - 1, 0, view.height))
                y1 = int(np.clip(np.ceil(pix[:, 1].max()) + 2, 0, view.height))
            if y1 <= y0 or x1 <= x0:
                continue  # the band lies outside the image
            if x1 - x0 > 0.6 * view.width:  # wide: warp straight into the canvas rows (a contiguous view)
                x0, x1 = 0, view.width
            H = matmul(
                np.array([[1.0, 0, -x0], [0, 1.0, -y0], [0, 0, 1.0]]),
                plane_homography(view, corner, col_step, row_step),
            )
            if x1 - x0 == view.width:
                cv2.warpPerspective(
                    tex[r0:r1],
                    H,
                    (view.width, y1 - y0),
                    dst=canvas[y0:y1],
                    flags=cv2.INTER_LINEAR,
                    borderMode=cv2.BORDER_TRANSPARENT,
                )
            else:  # narrow: warp into a copy of the region and put it back
                region = np.ascontiguousarray(canvas[y0:y1, x0:x1])
                cv2.warpPerspective(
                    tex[r0:r1],
                    H,
                    (x1 - x0, y1 - y0),
                    dst=region,
                    flags=cv2.INTER_LINEAR,
                    borderMode=cv2.BORDER_TRANSPARENT,
                )
                canvas[y0:y1, x0:x1] = region


@cache
def depth_bands(focal_px: float, texel_m: float) -> list[tuple[float, float, int]]:
    """(near, far, mip level) bands: level L where one level-L texel is between 0.5 and 1 pixel wide.

    No band spans more than a factor of two in depth, so each covers few image rows and bands beside the
    image (a facade close to the camera) are skipped."""
    bands, near = [], NEAR_M
    while near < FAR_M:
        far = min(FAR_M, 2.0 * near)
        level = max(0, int(np.floor(np.log2(max(near, 1e-6) / (focal_px * texel_m)))) + 1)
        bands.append((near, far, level))
        near = far
    return bands


@dataclass
class Billboard:
    """A road user's texture pyramid (colour or gray, plus alpha) ready to warp."""

    user: RoadUser
    levels: list[np.ndarray]  # (h, w, C+1): channels then alpha
    texel_m: float


class StreetRenderer:
    """Draws the street for one kind of camera output: 'gray' (event camera) or 'rgb' (frame camera).

    Radiance is linear (albedo x illumination + lights), float32.
    """

    def __init__(
        self,
        mode: str,
        illumination: float,
        ground: Texture,
        facades: tuple[Texture, Texture],
        sky: Texture,
        users: list[tuple[RoadUser, Texture]],
        ego: EgoTrajectory,
    ) -> None:
        self.mode = mode
        self.ego = ego
        self.ground = PlanarLayer(
            levels=mip_levels(self._radiance(ground, illumination), 6),
            corner=np.array([-STREET_HALF_WIDTH_M, 0.0, 0.0]),
            col_step=np.array([ground.texel_m, 0.0, 0.0]),
            texel_m=ground.texel_m,
        )
        self.facades = [
            PlanarLayer(
                levels=mip_levels(self._radiance(tex, illumination, nan_outside=True), 6),
                corner=np.array([side * STREET_HALF_WIDTH_M, 0.0, 0.0]),
                col_step=np.array([0.0, -tex.texel_m, 0.0]),
                texel_m=tex.texel_m,
            )
            for side, tex in zip((-1.0, 1.0), facades)
        ]
        self.sky = self._radiance(sky, illumination)
        self.sky_texel_m = sky.texel_m
        self.billboards = [
            Billboard(user, mip_levels(self._with_alpha(tex, illumination), 5), tex.texel_m) for user, tex in users
        ]

    def _radiance(self, tex: Texture, illumination: float, nan_outside: bool = False) -> np.ndarray:
        rgb = tex.baked(illumination)
        out = matmul(rgb, LUMA) if self.mode == "gray" else rgb
        out = np.ascontiguousarray(out, dtype=np.float32)
        if nan_outside:
            out[tex.alpha < 0.5] = np.nan
        return out

    def _with_alpha(self, tex: Texture, illumination: float) -> np.ndarray:
        colour = self._radiance(tex, illumination)
        if colour.ndim == 2:
            colour = colour[..., None]
        return np.ascontiguousarray(np.concatenate([colour * tex.alpha[..., None], tex.alpha[..., None]], axis=2))

    def render(
        self, view: View, time_s: float, ids: np.ndarray | None = None, footprint: dict[int, int] | None = None
    ) -> np.ndarray:
        """Linear radiance image (H, W) or (H, W, 3) of the street at `time_s`.

        `ids`, if given (H, W) int32, is filled with the track id of the road user seen at each pixel (0 for the
        background); `footprint`, if given, receives each drawn user's pixel count before occlusion."""
        channels = () if self.mode == "gray" else (3,)
        canvas = np.empty((view.height, view.width, *channels), np.float32)
        self._draw_sky(canvas, view)
        sky = canvas.copy()
        focal = float(view.K[0, 0])
        for facade in self.facades:
            facade.draw(canvas, view, depth_bands(focal, facade.texel_m))
        np.copyto(canvas, sky, where=np.isnan(canvas))
        self.ground.draw(canvas, view, depth_bands(focal, self.ground.texel_m))
        if ids is not None:
            ids[:] = 0
        self._draw_users(canvas, view, time_s, ids, footprint)
        return canvas

    def _draw_sky(self, canvas: np.ndarray, view: View) -> None:
        centre = view.centre
        rows, cols = self.sky.shape[:2]
        step = self.sky_texel_m
        corner = np.array([centre[0] - cols * step / 2, -(rows * step) + 200.0, centre[2] + SKY_DISTANCE_M])
        H = plane_homography(view, corner, np.array([step, 0, 0]), np.array([0, step, 0]))
        # the ground covers everything below its far edge; the sky is needed only above it (plus a margin)
        far_edge = np.array([[centre[0] + dx, 0.0, centre[2] + FAR_M * 0.9] for dx in (-40.0, 40.0)])
        pix, depth = view.project(far_edge)
        rows = view.height if np.any(depth <= 0) else int(np.clip(np.ceil(pix[:, 1].max()) + 4, 1, view.height))
        cv2.warpPerspective(
            self.sky, H, (view.width, rows), dst=canvas[:rows], flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE
        )
        if rows < view.height:
            canvas[rows:] = canvas[rows - 1]

    def visible_users(self, view: View, time_s: float) -> list[tuple[Billboard, np.ndarray, float]]:
        """Road users in front of the camera at `time_s`, far to near: (billboard, pixel corners, depth)."""
        found = []
        for board in self.billboards:
            user = board.user
            if not user.active(time_s):
                continue
            x, _ = user.position(time_s, self.ego)
            if abs(x) > STREET_HALF_WIDTH_M - 0.2:
                continue
            pix, depth = view.project(user.corners(time_s, self.ego))
            if depth.min() < NEAR_M or depth.min() > FAR_M:
                continue
            x0, y0 = pix.min(axis=0)
            x1, y1 = pix.max(axis=0)
            if x1 < 0 or y1 < 0 or x0 >= view.width or y0 >= view.height:
                continue
            found.append((board, pix, float(depth.mean())))
        found.sort(key=lambda item: -item[2])
        return found

    def _draw_users(
        self, canvas: np.ndarray, view: View, time_s: float, ids: np.ndarray | None, footprint: dict[int, int] | None
    ) -> None:
        for board, pix, depth in self.visible_users(view, time_s):
            x0 = int(max(0, np.floor(pix[:, 0].min())))
            y0 = int(max(0, np.floor(pix[:, 1].min())))
            x1 = int(min(view.width, np.ceil(pix[:, 0].max()) + 1))
            y1 = int(min(view.height, np.ceil(pix[:, 1].max()) + 1))
            if x1 <= x0 or y1 <= y0:
                continue
            texel_px = float(view.K[0, 0]) * board.texel_m / depth
            level = int(np.clip(np.floor(-np.log2(max(texel_px, 1e-6))), 0, len(board.levels) - 1))
            tex = board.levels[level]
            h, w = tex.shape[:2]
            user = board.user
            corner = user.corners(time_s, self.ego)[0]
            col_step = np.array([user.width_m / w, 0.0, 0.0])
            row_step = np.array([0.0, user.height_m / h, 0.0])
            H = matmul(
                np.array([[1.0, 0, -x0], [0, 1.0, -y0], [0, 0, 1.0]]),
                plane_homography(view, corner, col_step, row_step),
            )
            patch = cv2.warpPerspective(
                tex, H, (x1 - x0, y1 - y0), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0
            )
            if patch.ndim == 2:
                patch = patch[..., None]
            alpha = patch[..., -1]
            region = canvas[y0:y1, x0:x1]
            if region.ndim == 2:
                region *= 1.0 - alpha
                region += patch[..., 0]
            else:
                region *= (1.0 - alpha)[..., None]
                region += patch[..., :-1]
            if ids is not None:
                solid = alpha > 0.5
                ids[y0:y1, x0:x1][solid] = user.track_id
                if footprint is not None:
                    footprint[user.track_id] = int(np.count_nonzero(solid))
