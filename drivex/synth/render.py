"""Rasterise a :class:`~drivex.synth.world.ClipWorld` into dashcam frames with OpenCV primitives.

Speed comes from doing the geometry once per clip: every part of every object is projected for all T
frames in one NumPy call, face visibility and lit/fogged face colours are precomputed, and the static
background (sky, verge, pavement, road, solid lines, fog, headlight pool) is pre-rendered on a canvas a
little larger than the frame, so a shaken frame is just a crop. Per frame only ``fillConvexPoly`` /
``fillPoly`` / ``circle`` calls remain, painter's order back to front.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from drivex.synth.atmosphere import Atmosphere, make_atmosphere
from drivex.synth.camera import FACES, NEAR_Z, Camera, box_corners
from drivex.synth.shapes import HEAD, SHAPES, TAIL, Part
from drivex.synth.world import LANE_WIDTH, ClipWorld

FAR_Z = 140.0
"""Objects farther than this (m) are not drawn (they would be a pixel or two, and fogged)."""
FACE_NAMES = tuple(FACES)
FACE_INDEX = np.array([FACES[n][0] for n in FACE_NAMES])  # (5, 4) corner indices
FACE_NORMALS = np.array([FACES[n][1] for n in FACE_NAMES], float)  # (5, 3) in box coordinates
FACE_SHADE = np.array([1.0, 1.0, 0.78, 0.78, 1.12])  # back, front, left, right, top: sun from above
DASH_PERIOD, DASH_LENGTH = 12.0, 3.0  # metres, lane-marking rhythm
FACE_SETS = [[f for f in range(5) if code >> f & 1] for code in range(32)]  # visibility bits -> face list
MIN_EXTENT = {"shadow": 3, "tail": 3, "head": 3, "glass": 3}  # px: smaller details of far objects are skipped


def camera_offsets(world: ClipWorld, camera: Camera) -> np.ndarray:
    """(T, 2) integer shake offsets in pixels, shared by the renderer and the annotations."""
    return np.round(world.shake * camera.px_scale).astype(np.int64)


@dataclass
class _Track:
    """One part of one object over the whole clip."""

    style: str
    polys: np.ndarray  # (T, 5, 4, 2) int32 face quads in pixels
    visible: np.ndarray  # (T, 5) bool, face turned to the camera
    colours: np.ndarray  # (T, 5, 3) BGR per face
    shown: np.ndarray  # (T,) bool, in front of the camera and not too far
    centre: np.ndarray  # (T, 2) int pixel centre (crowns, glows)
    radius: np.ndarray  # (T,) int pixel radius of a crown / glow
    faces: list[list[int]]  # [T] indices of the visible faces
    detail: tuple[np.ndarray, np.ndarray] | None  # (T, 4, K, 4, 2) insets on side faces, (T, 4) use mask

    def insets(self, t: int) -> np.ndarray | None:
        """(K, 4, 2) int32 window quads on the side faces seen in frame t (None if there are none)."""
        if self.detail is None or not self.detail[1][t].any():
            return None
        bands, use = self.detail
        return bands[t, use[t]].reshape(-1, 4, 2)


@dataclass
class _Object:
    depth: np.ndarray  # (T,) distance from the camera, for painter's order
    tracks: list[_Track]


class Renderer:
    """Draws the frames of one clip. ``frame(t)`` returns a (H, W, 3) uint8 BGR image."""

    def __init__(self, world: ClipWorld, camera: Camera, rng: np.random.Generator):
        self.world, self.camera = world, camera
        self.atm: Atmosphere = make_atmosphere(world.weather, world.light, rng)
        self._palette()
        self.offsets = camera_offsets(world, camera)
        self.margin = int(np.abs(self.offsets).max()) + 2
        self.background = self._background()
        self.dashes = self._dashes()
        self.crossing = self._crossing()
        self.buildings, self.objects = self._objects()
        self.precipitation = self._precipitation(rng)
        self.hood = self._hood()

    # ----------------------------------------------------------------------------------------- per frame
    def frame(self, t: int) -> np.ndarray:
        """(H, W, 3) uint8 frame t."""
        W, H, m = self.camera.width, self.camera.height_px, self.margin
        ox, oy = self.offsets[t]
        img = self.background[m - oy:m - oy + H, m - ox:m - ox + W].copy()
        if self.crossing is not None:
            cv2.fillPoly(img, self.crossing[0][t], self.crossing[1])
        cv2.fillPoly(img, self.dashes[0][t], self.dashes[1])
        for group in (self.buildings, self.objects):
            self._draw_objects(img, group, t)
        cv2.fillPoly(img, [self.hood[0]], self.hood[1])
        self._draw_weather(img, t)
        return img

    def _draw_objects(self, img: np.ndarray, group: list[_Object], t: int) -> None:
        live = [o for o in group if o.depth[t] < FAR_Z]
        for obj in sorted(live, key=lambda o: -o.depth[t]):
            for track in obj.tracks:
                if track.shown[t]:
                    STYLES[track.style](self, img, track, t)

    def _draw_weather(self, img: np.ndarray, t: int) -> None:
        if self.precipitation is None:
            return
        layer, speed = self.precipitation
        H = self.camera.height_px
        off = int(t * speed) % H
        cv2.add(img, layer[H - off:2 * H - off], dst=img)

    # ---------------------------------------------------------------------------------------- pre-render
    def _background(self) -> np.ndarray:
        """Sky gradient, verge, pavements, road and solid lines, lit and fogged, with a shake margin."""
        cam, atm, road, m = self.camera, self.atm, self.world.road, self.margin
        W, H = cam.width + 2 * m, cam.height_px + 2 * m
        horizon = cam.cy + m
        rows = np.arange(H, dtype=float)[:, None]
        a = np.clip(rows / max(horizon, 1), 0, 1)[..., None]
        canvas = (np.asarray(atm.sky_top) * (1 - a) + np.asarray(atm.sky_horizon) * a) * np.ones((1, W, 1))
        ground = rows[:, 0] > horizon
        canvas[ground] = atm.verge
        img = canvas.astype(np.uint8)
        off = (m, m)
        sw = 3.5  # pavement width (m)
        self._ground_quad(img, road.left_x - sw, road.left_x, atm.pavement, off)
        self._ground_quad(img, road.right_x, road.right_x + sw, atm.pavement, off)
        self._ground_quad(img, road.left_x, road.right_x, atm.road, off)
        white, yellow = (225, 225, 225), (40, 190, 225)
        for edge in (road.left_x + 0.3, road.right_x - 0.3):
            self._ground_quad(img, edge - 0.08, edge + 0.08, white, off)
        if road.oncoming:
            centre = road.lane_x(road.oncoming) - LANE_WIDTH / 2
            for dx in (-0.15, 0.15):
                self._ground_quad(img, centre + dx - 0.06, centre + dx + 0.06, yellow, off)
        return self._light_and_fog(img, horizon)

    def _ground_quad(self, img: np.ndarray, x0: float, x1: float, colour, off, z0: float = 1.0,
                     z1: float = 2000.0) -> None:
        quad = np.array([[x0, 0, z0], [x1, 0, z0], [x1, 0, z1], [x0, 0, z1]])
        cv2.fillConvexPoly(img, np.round(self.camera.project(quad, off)).astype(np.int32), colour)

    def _light_and_fog(self, img: np.ndarray, horizon: float) -> np.ndarray:
        """Apply night light and fog to the ground rows; the sky keeps its gradient."""
        cam, atm = self.camera, self.atm
        H, W = img.shape[:2]
        first = int(np.floor(horizon + 0.5)) + 1  # first ground row
        v = np.arange(first, H, dtype=np.float32)[:, None]
        z = cam.f * cam.height / np.maximum(v - horizon, 1e-3)  # (R, 1) distance of each ground row
        ground = img[first:].astype(np.float32)
        if atm.headlights:
            x = (np.arange(W, dtype=np.float32)[None, :] - cam.cx - self.margin) * z / cam.f
            ground *= atm.light(x, np.broadcast_to(z, x.shape)).astype(np.float32)[..., None]
        else:
            ground *= np.float32(atm.ambient)
        haze = atm.haze(z).astype(np.float32)[..., None]  # (R, 1, 1)
        ground = ground * (1 - haze) + np.asarray(atm.fog, np.float32) * haze
        out = img.copy()
        out[first:] = np.clip(ground, 0, 255).astype(np.uint8)
        return out

    def _ground_strips(self, xs: np.ndarray, z0: np.ndarray, z1: np.ndarray) -> np.ndarray:
        """(T, N) strips [xs0, xs1] x [z0, z1] on the road -> (T, N, 4, 2) int32 quads (z clipped to >= 1 m)."""
        z0, z1 = np.maximum(z0, 1.0), np.maximum(z1, 1.0)
        x0, x1 = xs
        quad = np.stack([np.stack([x0, 0 * z0, z0], -1), np.stack([x1, 0 * z0, z0], -1),
                         np.stack([x1, 0 * z1, z1], -1), np.stack([x0, 0 * z1, z1], -1)], axis=-2)
        uv = self.camera.project(quad, self.offsets[:, None, None, :])
        return np.round(uv).astype(np.int32)

    def _dashes(self) -> tuple[np.ndarray, tuple]:
        """Dashed lane boundaries that flow with the ego distance travelled."""
        road, s = self.world.road, self.world.ego_s
        bounds = [road.lane_x(i) - LANE_WIDTH / 2 for i in range(1, road.lanes) if i != road.oncoming]
        if not bounds:
            return np.zeros((len(s), 0, 4, 2), np.int32), (0, 0, 0)
        k = np.arange(int(80 / DASH_PERIOD) + 2)
        z0 = k[None, :] * DASH_PERIOD - (s[:, None] % DASH_PERIOD)  # (T, K)
        z0 = np.repeat(z0, len(bounds), axis=1)
        xb = np.tile(np.asarray(bounds), len(k))[None, :] + 0 * z0
        quads = self._ground_strips((xb - 0.07, xb + 0.07), z0, z0 + DASH_LENGTH)
        return quads, self._tinted((215, 215, 215), 25.0)

    def _crossing(self) -> tuple[np.ndarray, tuple] | None:
        """A side road band (junction) or zebra stripes at the crossing's world distance."""
        road, s = self.world.road, self.world.ego_s
        if road.crossing_z is None:
            return None
        zc = road.crossing_z - s[:, None]
        if road.crossing_kind == "junction":
            xs = (np.full_like(zc, -80.0), np.full_like(zc, 80.0))
            quads = self._ground_strips(xs, zc - 4.5, zc + 4.5)
            return quads, self._tinted(self.atm.road, 20.0)
        stripes = np.arange(road.left_x + 0.5, road.right_x - 0.5, 1.0)
        x0 = np.broadcast_to(stripes[None, :], (len(s), len(stripes)))
        zz = np.broadcast_to(zc, x0.shape)
        quads = self._ground_strips((x0, x0 + 0.5), zz - 1.5, zz + 1.5)
        return quads, self._tinted((225, 225, 225), 20.0)

    def _tinted(self, colour, z: float) -> tuple:
        return tuple(float(c) for c in self.atm.tint(np.asarray(colour, float), np.array(0.0), np.array(z)))

    def _objects(self) -> tuple[list[_Object], list[_Object]]:
        """Buildings (never in front of the road) form their own back layer; the rest is sorted per frame."""
        w, T = self.world, self.world.frames
        buildings, others = [], []
        for p in w.props:
            x, z = np.full(T, p.x), p.zw - w.ego_s
            obj = self._object(SHAPES[p.kind](*p.size, p.colour), x, z, np.zeros(T), np.zeros(T, bool))
            (buildings if p.kind == "building" else others).append(obj)
        for a in w.actors:
            others.append(self._object(SHAPES[a.kind](*a.size, a.colour), a.x, a.z, a.yaw, a.braking))
        return buildings, others

    def _object(self, parts: list[Part], x, z, yaw, braking) -> _Object:
        tracks = [self._track(p, x, z, yaw, braking) for p in parts]
        return _Object(np.hypot(x, z), tracks)

    def _track(self, part: Part, x, z, yaw, braking) -> _Track:
        """Project one part for all frames: face quads, which faces are seen, colours, when it is drawn."""
        cam = self.camera
        c, s = np.cos(yaw), np.sin(yaw)
        px = x + part.dx * c + part.dz * s
        pz = z - part.dx * s + part.dz * c
        corners = box_corners(px, pz, yaw, (part.width, part.y1, part.length), part.y0, part.y1)  # (T, 8, 3)
        uv = np.round(cam.project(corners, self.offsets[:, None, :])).astype(np.int32)
        polys = np.ascontiguousarray(uv[:, FACE_INDEX])  # (T, 5, 4, 2)
        centres = corners[:, FACE_INDEX].mean(axis=2)  # (T, 5, 3)
        normals = np.stack([FACE_NORMALS[:, 0, None] * c + FACE_NORMALS[:, 2, None] * s,
                            np.broadcast_to(FACE_NORMALS[:, 1, None], (5, len(c))),
                            -FACE_NORMALS[:, 0, None] * s + FACE_NORMALS[:, 2, None] * c], -1)  # (5, T, 3)
        eye = np.array([0.0, cam.height, 0.0])
        visible = np.einsum("ftk,tfk->tf", normals, centres - eye) < 0
        colours = self._face_colours(part, px, pz, braking)
        mid = np.stack([px, np.full_like(px, (part.y0 + part.y1) / 2), pz], -1)
        centre = np.round(cam.project(mid, self.offsets)).astype(np.int64)
        radius = np.round(cam.f * (part.y1 - part.y0) / 2 / np.maximum(pz, NEAR_Z)).astype(np.int64)
        extent = np.ptp(uv[..., 1], axis=1)
        min_extent = 1 if self.atm.headlights else MIN_EXTENT.get(part.style, 1)
        shown = (corners[..., 2].min(axis=1) > NEAR_Z) & (pz < FAR_Z) & (extent >= min_extent)
        shown &= (uv[..., 0].max(axis=1) >= 0) & (uv[..., 0].min(axis=1) < cam.width)
        faces = [FACE_SETS[code] for code in (visible @ (1 << np.arange(5))).tolist()]
        detail = DETAILS[part.style](self, polys, visible) if part.style in DETAILS else None
        return _Track(part.style, polys, visible, colours, shown, centre, radius, faces, detail)

    def _face_colours(self, part: Part, px, pz, braking) -> np.ndarray:
        """(T, 5, 3) lit and fogged colours per face; lamps glow at night and brake lights when braking."""
        base = np.asarray(part.colour, float)
        if part.style in ("tail", "head", "lamp"):
            on = self.atm.headlights or part.style == "lamp" and self.world.light != "day"
            glow = {"tail": np.where(braking | on, 1.0, 0.5)[:, None] * (np.asarray(TAIL) + [40, 40, 55]),
                    "head": np.where(on, 1.0, 0.55) * np.ones((len(px), 1)) * np.asarray(HEAD),
                    "lamp": np.ones((len(px), 1)) * base * (1.0 if on else 0.6)}[part.style]
            cols = self.atm.tint(glow, px, pz, emissive=True)
            return np.repeat(cols[:, None, :], 5, axis=1)
        cols = base[None, :] * FACE_SHADE[:, None]  # (5, 3)
        return self.atm.tint(cols[None, :, :], px[:, None], pz[:, None])

    def _precipitation(self, rng: np.random.Generator) -> tuple[np.ndarray, float] | None:
        """A (2H, W, 3) additive layer of rain streaks or snow flakes, scrolled down per frame."""
        kind = self.atm.precipitation
        if kind is None:
            return None
        W, H, k = self.camera.width, self.camera.height_px, self.camera.px_scale
        layer = np.zeros((2 * H, W, 3), np.uint8)
        n = int(W * H * 2 / (800 if kind == "rain" else 500))
        xy = rng.uniform([0, 0], [W, 2 * H], (n, 2)).astype(np.int32)
        dim = 0.5 if self.world.light == "night" else 1.0
        if kind == "rain":
            length = rng.uniform(8, 22, n) * k
            ends = np.stack([xy[:, 0] - 0.25 * length, xy[:, 1] + length], 1).astype(np.int32)
            lines = np.stack([xy, ends], 1)
            cv2.polylines(layer, list(lines), False, (int(70 * dim),) * 3, 1)
            return layer, H * 2.2 / self.world.fps * 10
        for (x, y), r in zip(xy, rng.integers(1, 3, n) * max(1, int(round(k))), strict=True):
            cv2.circle(layer, (int(x), int(y)), int(r), (int(170 * dim),) * 3, -1)
        return layer, H * 0.35 / self.world.fps * 3

    def _palette(self) -> None:
        """Fixed colours of glass, shadows and windows for this clip's light."""
        atm = self.atm
        self._glass_colour = self._tinted((75, 60, 50), 15.0)
        self._shadow_colour = self._tinted(np.asarray(atm.road) * 0.45, 15.0)
        lit_windows = atm.headlights or self.world.light == "dusk"
        self._window_colour = (60.0, 120.0, 150.0) if lit_windows else self._tinted((95, 75, 60), 40.0)

    def _hood(self) -> tuple[np.ndarray, tuple]:
        """The ego car's bonnet along the bottom edge (fixed to the camera, so it does not shake)."""
        W, H = self.camera.width, self.camera.height_px
        u = np.linspace(0, W - 1, 24)
        top = H - 0.055 * H * (1 - ((u - W / 2) / (0.75 * W)) ** 2)
        pts = np.vstack([np.stack([u, top], 1), [[W - 1, H - 1], [0, H - 1]]])
        shade = 0.45 * self.atm.ambient + 0.05
        return np.round(pts).astype(np.int32), tuple(float(c) * shade for c in (70, 70, 75))


# ------------------------------------------------------------------------------------------- part styles
def _solid(r: Renderer, img: np.ndarray, tr: _Track, t: int) -> None:
    polys, cols = tr.polys[t], tr.colours[t].tolist()
    for f in tr.faces[t]:
        cv2.fillConvexPoly(img, polys[f], cols[f])


def _glass(r: Renderer, img: np.ndarray, tr: _Track, t: int) -> None:
    """Cabin: painted faces with a window inset on each side face."""
    _solid(r, img, tr, t)
    insets = tr.insets(t)
    if insets is not None:
        cv2.fillPoly(img, insets, r._glass_colour)


def _shadow(r: Renderer, img: np.ndarray, tr: _Track, t: int) -> None:
    cv2.fillConvexPoly(img, tr.polys[t, 4], r._shadow_colour)


def _lamp(r: Renderer, img: np.ndarray, tr: _Track, t: int) -> None:
    """Lamps get a halo at night so headlights and tail lights read from afar."""
    if r.atm.headlights or r.world.light == "dusk" and tr.style == "lamp":
        if tr.faces[t] or tr.style == "lamp":
            rad = int(min(tr.radius[t] * 2.5 + 2, 60))
            c = tr.colours[t, 0].tolist()
            cv2.circle(img, (int(tr.centre[t, 0]), int(tr.centre[t, 1])), rad, [0.45 * v for v in c], -1)
    _solid(r, img, tr, t)


def _crown(r: Renderer, img: np.ndarray, tr: _Track, t: int) -> None:
    (u, v), rad, col = tr.centre[t], int(tr.radius[t]), tr.colours[t, 2].tolist()
    cv2.circle(img, (int(u), int(v)), rad, col, -1)
    light = [min(255.0, 1.25 * c) for c in col]
    cv2.circle(img, (int(u - 0.3 * rad), int(v - 0.3 * rad)), max(1, int(0.55 * rad)), light, -1)


def _building(r: Renderer, img: np.ndarray, tr: _Track, t: int) -> None:
    """Block faces, then bands of windows (one per storey) in one fillPoly call."""
    _solid(r, img, tr, t)
    insets = tr.insets(t)
    if insets is not None:
        cv2.fillPoly(img, insets, r._window_colour)


def _insets(polys: np.ndarray, visible: np.ndarray, lo: np.ndarray, hi: np.ndarray, margin: float,
            min_height: float) -> tuple[np.ndarray, np.ndarray]:
    """(T, 5, 4, 2) face quads -> (T, 4, K, 4, 2) bands [lo_k, hi_k] (fractions of the face height) inset
    by ``margin`` at both sides, and the (T, 4) mask of side faces seen and at least ``min_height`` px tall."""
    q = polys[:, :4].astype(np.float32)[:, :, None]  # (T, 4, 1, 4, 2): bl, br, tr, tl
    bl, br, tr_, tl = (q[..., i, :] for i in range(4))
    bl, br = bl + (br - bl) * margin, br + (bl - br) * margin
    tl, tr_ = tl + (tr_ - tl) * margin, tr_ + (tl - tr_) * margin
    lo, hi = lo[None, None, :, None], hi[None, None, :, None]
    bands = np.stack([bl + (tl - bl) * lo, br + (tr_ - br) * lo, br + (tr_ - br) * hi, bl + (tl - bl) * hi], -2)
    bands = np.round(bands).astype(np.int32)  # (T, 4, K, 4, 2)
    tall = np.abs(q[:, :, 0, 3, 1] - q[:, :, 0, 0, 1]) >= min_height
    return bands, visible[:, :4] & tall


def _glass_detail(r: Renderer, polys: np.ndarray, visible: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return _insets(polys, visible, np.array([0.12]), np.array([0.88]), 0.1, 4)


def _window_detail(r: Renderer, polys: np.ndarray, visible: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    lo = np.arange(0.12, 0.92, 0.11)
    return _insets(polys, visible, lo, lo + 0.045, 0.04, 14)


DETAILS = {"glass": _glass_detail, "building": _window_detail}


STYLES = {"solid": _solid, "glass": _glass, "shadow": _shadow, "tail": _lamp, "head": _lamp, "lamp": _lamp,
          "crown": _crown, "building": _building}

