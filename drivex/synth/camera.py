"""Pinhole dashcam camera on the ego car, and projection of 3D boxes to the image.

Camera frame = world frame of :mod:`drivex.synth.world` (x right, y up, z forward), camera at height
``height`` above the road looking straight ahead, so the horizon is a fixed image row. Shake moves the
principal point only (a pure image translation), which lets the renderer pre-render the static
background once and crop it per frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

NEAR_Z = 0.4
"""Boxes with a corner closer than this (m) are not drawn (they are beside or behind the camera)."""

# Unit box corners in (x, y, z) with y from 0 (bottom) to 1 (top); faces index into them.
UNIT_CORNERS = np.array([[-0.5, 0, -0.5], [0.5, 0, -0.5], [0.5, 1, -0.5], [-0.5, 1, -0.5],
                         [-0.5, 0, 0.5], [0.5, 0, 0.5], [0.5, 1, 0.5], [-0.5, 1, 0.5]])
# name -> (corner indices of the quad, outward normal in box coordinates)
FACES: dict[str, tuple[tuple[int, int, int, int], tuple[float, float, float]]] = {
    "back": ((0, 1, 2, 3), (0, 0, -1)),
    "front": ((5, 4, 7, 6), (0, 0, 1)),
    "left": ((4, 0, 3, 7), (-1, 0, 0)),
    "right": ((1, 5, 6, 2), (1, 0, 0)),
    "top": ((3, 2, 6, 7), (0, 1, 0)),
}


@dataclass(frozen=True)
class Camera:
    """Intrinsics of the dashcam for a given image size."""

    width: int
    """Image width (px)."""
    height_px: int
    """Image height (px)."""
    hfov_deg: float = 64.0
    """Horizontal field of view (degrees)."""
    horizon: float = 0.42
    """Horizon row as a fraction of the image height (the camera looks slightly down)."""
    height: float = 1.35
    """Camera height above the road (m)."""
    hood: float = 0.055
    """How far the ego car's bonnet reaches up the image at its centre, as a fraction of the height."""

    @property
    def f(self) -> float:
        """Focal length in pixels."""
        return self.width / 2 / np.tan(np.radians(self.hfov_deg) / 2)

    @property
    def cx(self) -> float:
        """Principal point column without shake."""
        return self.width / 2

    @property
    def cy(self) -> float:
        """Horizon row without shake."""
        return self.horizon * self.height_px

    @property
    def px_scale(self) -> float:
        """Pixel sizes in the code are given for a 792 px wide image; multiply by this."""
        return self.width / 792.0

    def project(self, p: np.ndarray, offset: np.ndarray | tuple[float, float] = (0.0, 0.0)) -> np.ndarray:
        """(..., 3) camera-frame points -> (..., 2) pixel coordinates; ``offset`` (..., 2) is the shake."""
        z = np.maximum(p[..., 2], 1e-3)
        u = self.cx + self.f * p[..., 0] / z
        v = self.cy + self.f * (self.height - p[..., 1]) / z
        return np.stack([u, v], axis=-1) + np.asarray(offset)


# Ranges of real dashcam mounts and lenses (DADA-2000 and DAD clips are wide crops of such cameras).
HFOV_DEG = (50.0, 100.0)
HORIZON = (0.36, 0.5)
MOUNT_HEIGHT = (1.15, 1.6)
HOOD = (0.0, 0.12)


def draw_camera(size: tuple[int, int], rng: np.random.Generator, vary: bool = True) -> Camera:
    """The dashcam of one clip: field of view, pitch (horizon row), mount height and how much bonnet it
    sees drawn from the ranges of real dashcams; ``vary`` False gives the fixed default camera."""
    if not vary:
        return Camera(*size)
    return Camera(size[0], size[1], float(rng.uniform(*HFOV_DEG)), float(rng.uniform(*HORIZON)),
                  float(rng.uniform(*MOUNT_HEIGHT)), float(rng.uniform(*HOOD)))


def box_corners(x: np.ndarray, z: np.ndarray, yaw: np.ndarray, size: tuple[float, float, float],
                y0: float = 0.0, y1: float | None = None) -> np.ndarray:
    """(T,) pose arrays -> (T, 8, 3) corners of a box of (width, height, length) from y0 to y1 (default top)."""
    w, h, l = size
    y1 = h if y1 is None else y1
    local = UNIT_CORNERS * np.array([w, 1.0, l])
    local = np.stack([local[:, 0], y0 + local[:, 1] * (y1 - y0), local[:, 2]], axis=1)
    c, s = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
    # yaw rotates the box's forward axis (z) towards +x: x' = x cos + z sin, z' = -x sin + z cos
    cx = local[None, :, 0] * c + local[None, :, 2] * s + np.asarray(x)[:, None]
    cz = -local[None, :, 0] * s + local[None, :, 2] * c + np.asarray(z)[:, None]
    cy = np.broadcast_to(local[None, :, 1], cx.shape)
    return np.stack([cx, cy, cz], axis=-1)


def screen_boxes(camera: Camera, corners: np.ndarray, shake: np.ndarray) -> np.ndarray:
    """(T, 8, 3) corners, (T, 2) shake -> (T, 4) [x1, y1, x2, y2] clipped to the image; NaN when not visible.

    Not visible = the whole box is behind the near plane, or it lies entirely outside the image.
    """
    # A box reaching past the near plane (a crash) is clamped there: it covers the view, clipped below.
    clamped = np.concatenate([corners[..., :2], np.maximum(corners[..., 2:], NEAR_Z)], axis=-1)
    uv = camera.project(clamped, shake[:, None, :])
    lo, hi = uv.min(axis=1), uv.max(axis=1)
    W, H = camera.width, camera.height_px
    boxes = np.concatenate([np.clip(lo, 0, [W - 1, H - 1]), np.clip(hi, 0, [W - 1, H - 1])], axis=1)
    hidden = (corners[..., 2].max(axis=1) < NEAR_Z) | (hi[:, 0] < 0) | (lo[:, 0] > W - 1) | (hi[:, 1] < 0) \
        | (lo[:, 1] > H - 1) | (boxes[:, 2] - boxes[:, 0] < 1) | (boxes[:, 3] - boxes[:, 1] < 1)
    boxes[hidden] = np.nan
    return boxes


def actor_boxes(world, camera: Camera) -> np.ndarray:
    """(N, T, 4) image boxes of all actors of a :class:`~drivex.synth.world.ClipWorld` (NaN = not visible)."""
    shake = world.camera_motion * camera.px_scale
    return np.stack([screen_boxes(camera, box_corners(a.x, a.z, a.yaw, a.size), shake) for a in world.actors])
