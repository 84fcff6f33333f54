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
from drivex.synth.camera import FACES, NEAR_Z, UNIT_CORNERS, Camera
from drivex.synth.sensor import SensorPipeline, make_sensor
from drivex.synth.shapes import HEAD, SHAPES, TAIL, Part
from drivex.synth.world import ACTOR_SIZES, LANE_WIDTH, ClipWorld

FAR_Z = 140.0
"""Objects farther than this (m) are not drawn (they would be a pixel or two, and fogged)."""
FACE_NAMES = tuple(FACES)
FACE_INDEX = np.array([FACES[n][0] for n in FACE_NAMES])  # (5, 4) corner indices
FACE_NORMALS = np.array([FACES[n][1] for n in FACE_NAMES], float)  # (5, 3) in box coordinates
FRONT, BACK = FACE_NAMES.index("front"), FACE_NAMES.index("back")
LAMPS = ("tail", "head", "lamp")
TOP = FACE_NAMES.index("top")
FACE_SHADE = np.array([1.0, 1.0, 0.78, 0.78, 1.12])  # back, front, left, right, top: sun from above
DASH_PERIOD, DASH_LENGTH = 12.0, 3.0  # metres, lane-marking rhythm
FACE_SETS = [[f for f in range(5) if code >> f & 1] for code in range(32)]  # visibility bits -> face list
MIN_EXTENT = {"shadow": 3, "tail": 3, "head": 3, "glass": 3, "solid": 2}  # px: smaller details of far objects
PARKED_FAR_Z = 45.0
"""Parked vehicles farther than this (m) are not drawn: rows of them hide each other and cost draw calls."""
MARK_Z = (1.5, 90.0)
"""Road marks (seams, cracks, patches) are drawn between these distances (m)."""
#: Moving ground texture (``Renderer(ground_rng=...)``): drawn up to this distance (m), its contrast halving
#: every ``GROUND_FADE`` metres (farther rows would alias it), in cells of ``GROUND_CELL`` metres.
GROUND_Z, GROUND_FADE, GROUND_CELL = 40.0, 12.0, 0.2
#: Standard deviation of its brightness gain where the ground texture starts to fade (it is 0.2 x 2^(-z/12)
#: at distance z: about 15 % at the bottom of a typical frame, 5 % at 25 m).
GROUND_CONTRAST = 0.2
#: Shade (``Renderer(shade=...)``): shadows and surface changes are drawn up to this distance (m), their
#: contrast fading to nothing over the last ``SHADE_FADE`` metres so that they never pop into view.
SHADE_Z, SHADE_FADE = 120.0, 30.0


def camera_offsets(world: ClipWorld, camera: Camera, dive: bool = True) -> np.ndarray:
    """(T, 2) integer offsets in pixels of the shake and (``dive``) the braking dip, shared by the renderer
    and the annotations."""
    return _pixels(world.camera_motion if dive else world.shake, camera)


def _pixels(motion: np.ndarray, camera: Camera) -> np.ndarray:
    """(T, 2) motion in pixels at 792 wide -> integer pixels of ``camera``'s picture."""
    return np.round(motion * camera.px_scale).astype(np.int64)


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
    detail: tuple[np.ndarray, np.ndarray] | None  # (T, F, K, 4, 2) insets on side faces, (T, F) use mask
    lit: bool = True  # lamps of a moving vehicle are on at night; a parked one's are off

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
    """Draws the frames of one clip. ``frame(t)`` returns a (H, W, 3) uint8 BGR image as the clip's camera
    records it (lens and sensor effects of strength ``sensor``, see :mod:`drivex.synth.sensor`)."""

    def __init__(self, world: ClipWorld, camera: Camera, rng: np.random.Generator, sensor: float = 0.0,
                 ground_rng: np.random.Generator | None = None,
                 shade: tuple[float, np.random.Generator] | None = None):
        """``ground_rng``: also lay a texture fixed to the ground that flows past as the car drives (drawn
        from this generator, so that the rest of the clip is the one without it); None keeps the ground's
        grain fixed in the image, as every benchmark before it. ``shade``: (features per 100 m, generator)
        of shadows cast across the road and changes of its surface (:meth:`_shades`), also drawn from their
        own generator; None draws none."""
        self.world, self.camera = world, camera
        self.atm: Atmosphere = make_atmosphere(world.weather, world.light, rng)
        self.sensor = SensorPipeline(make_sensor(world.light, world.frames, world.fps, sensor, rng),
                                     (camera.width, camera.height_px), rng)
        self.glare = sensor > 0 and world.light != "night" and world.weather == "clear" and rng.random() < 0.5
        self._palette()
        self.offsets = camera_offsets(world, camera, dive=False)  # the dip moves the finished picture
        # a braking clip draws its scenery with the margin of its cruise, so that it is its twin's
        self.margin = int(np.abs(_pixels(world.layout_shake, camera)).max()) + 2
        self.dive = None if world.dive is None else camera_offsets(world, camera) - self.offsets
        self.background = self._background(rng)
        self.dashes = self._dashes()
        self.crossing = self._crossing()
        self.marks = self._marks(rng)
        self.buildings, self.objects = self._objects()
        self.precipitation = self._precipitation(rng)
        self.hood = self._hood()
        self.ground = None if ground_rng is None else self._ground_texture(ground_rng)
        self.shades = [] if shade is None else self._shades(*shade)

    # ----------------------------------------------------------------------------------------- per frame
    def frame(self, t: int) -> np.ndarray:
        """(H, W, 3) uint8 frame t."""
        W, H, m = self.camera.width, self.camera.height_px, self.margin
        ox, oy = self.offsets[t]
        img = self.background[m - oy:m - oy + H, m - ox:m - ox + W].copy()
        if self.ground is not None:
            self._draw_ground(img, t)
        for quads, zs, colour in self.marks:
            near = (zs[t, :, 1] > MARK_Z[0]) & (zs[t, :, 0] < MARK_Z[1])
            if near.any():
                cv2.fillPoly(img, quads[t, near], colour)
        if self.crossing is not None:
            cv2.fillPoly(img, self.crossing[0][t], self.crossing[1])
        cv2.fillPoly(img, self.dashes[0][t], self.dashes[1])
        if self.shades:
            self._draw_shades(img, t)
        for group in (self.buildings, self.objects):
            self._draw_objects(img, group, t)
        img = self.dip(img, t)  # the world moves in the picture; the bonnet and the rain on the glass do not
        if self.camera.hood > 0.005:
            cv2.fillPoly(img, [self.hood[0]], self.hood[1])
        self._draw_weather(img, t)
        return self.sensor.apply(img, t)

    def dip(self, img: np.ndarray, t: int) -> np.ndarray:
        """``img`` moved by frame t's braking dip, or as it is. It is enlarged about its centre by just enough
        that the move uncovers no row (no edge to smear): a pitch of a few pixels, with a slight lurch."""
        if self.dive is None or not self.dive[t].any():
            return img
        h, w = img.shape[:2]
        dx, dy = (float(v) for v in self.dive[t])
        s = 1.0 + 2.0 * max(abs(dx) / w, abs(dy) / h)
        m = np.float32([[s, 0, (1 - s) * w / 2 + dx], [0, s, (1 - s) * h / 2 + dy]])
        return cv2.warpAffine(img, m, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)

    def draw_actors(self, img: np.ndarray, t: int) -> None:
        """Draw frame t's road users and props (not the buildings) into ``img`` in place, far to near, lit
        as the clip's light lights them: what :mod:`drivex.synth.backdrop` lays over real footage."""
        self._draw_objects(img, self.objects, t)

    def _draw_ground(self, img: np.ndarray, t: int) -> None:
        """Modulate the ground rows by the world-fixed texture at this frame's distance travelled: asphalt
        blotches, stains and grass that stream towards the camera, as real ground does (Farneback then sees
        the road's own flow, not only its marks'). Sampled at half resolution and shifted with the shake."""
        tex, map_x, map_z, rows, amp = self.ground
        ox, oy = (int(v) for v in self.offsets[t])
        r0, r1 = rows[0] + oy, min(img.shape[0], rows[-1] + 1 + oy)
        if r1 <= r0:
            return
        shift = np.float32(self.world.ego_s[t] / GROUND_CELL)
        half = cv2.remap(tex, map_x, map_z + shift, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
        m, W = self.margin, img.shape[1]
        gain = cv2.resize(half, (map_x.shape[1] * 2, len(rows)), interpolation=cv2.INTER_LINEAR)
        gain = gain[: r1 - r0, m - ox:m - ox + W] * amp[: r1 - r0, None] + np.float32(1.0)
        img[r0:r1] = cv2.multiply(img[r0:r1], cv2.merge([gain, gain, gain]), dtype=cv2.CV_8U)  # saturates

    def _draw_shades(self, img: np.ndarray, t: int) -> None:
        """Multiply the road under this frame's shadows and surface changes by their gains (lines, marks and
        grain alike, as a real shadow darkens everything it falls on; vehicles are drawn after it)."""
        near = [np.flatnonzero((zs[t, :, 1] > MARK_Z[0]) & (zs[t, :, 0] < SHADE_Z)) for _, zs, _ in self.shades]
        tops = [int(polys[t, k, :, 1].min()) for (polys, _, _), k in zip(self.shades, near, strict=True) if len(k)]
        top = max(0, min(tops, default=img.shape[0]))
        if top >= img.shape[0]:
            return
        gain = None
        for (polys, _, gains), k in zip(self.shades, near, strict=True):  # surface changes, then shadows on them
            if not len(k):
                continue
            layer = np.ones((img.shape[0] - top, img.shape[1]), np.float32)
            for i in k:
                cv2.fillPoly(layer, [polys[t, i]], float(gains[t, i]), offset=(0, -top))
            gain = layer if gain is None else gain * layer
        img[top:] = cv2.multiply(img[top:], cv2.merge([gain, gain, gain]), dtype=cv2.CV_8U)  # saturates

    def _shades(self, rate: float, rng: np.random.Generator) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """Shade fixed in the world that streams past with the road, about ``rate`` features per 100 m: a
        third are changes of surface across the whole carriageway (15-80 m of lighter concrete or darker
        fresh asphalt, in any light), the rest shadows, where a sun casts them (clear day or dusk): trees
        reaching in from either verge as clusters of elliptic blobs, or a bridge's band across the road.
        Real dashcam footage is full of both, and to optical flow an edge of shade that sweeps towards the
        camera looks like something coming closer. Per kind: (T, N, K, 2) int32 polygons, (T, N, 2) their
        near and far distance, (T, N) gains after haze and the fade towards :data:`SHADE_Z`."""
        w = self.world
        road, s = w.road, w.ego_s
        length = w.layout_m + SHADE_Z
        sun = {"day": 1.0, "dusk": 0.6}.get(w.light, 0.0) if w.weather == "clear" else 0.0
        sections, blobs = [], []
        for _ in range(int(rng.poisson(rate * length / 300))):
            z0 = rng.uniform(-40, length)
            g = rng.uniform(1.3, 2.0) if rng.random() < 0.6 else rng.uniform(0.6, 0.85)
            sections.append((road.kerb_left - 0.5, road.kerb_right + 0.5, z0, z0 + rng.uniform(15, 80), g))
        for _ in range(int(rng.poisson(rate * length / 150)) if sun else 0):
            z, g = rng.uniform(-10, length), 1.0 - sun * rng.uniform(0.45, 0.75)
            if rng.random() < 0.15:  # a bridge or a dense row of trees: a band across the road
                half = (road.kerb_right - road.kerb_left) / 2 + 4
                blobs.append(((road.kerb_left + road.kerb_right) / 2, z + 4, half, rng.uniform(3, 9), g))
                continue
            side = rng.choice([-1.0, 1.0])
            edge = road.kerb_right if side > 0 else road.kerb_left
            reach = rng.uniform(3.0, 14.0)
            for _ in range(int(rng.integers(2, 6))):  # a crown as a few overlapping blobs
                r = reach * rng.uniform(0.4, 1.0)
                blobs.append((edge - side * (r / 2 - 1.0), z + rng.uniform(0, 8), r / 2 + 1.0,
                              rng.uniform(1.5, 5.0), g))
        out = []
        angle = np.linspace(0, 2 * np.pi, 12, endpoint=False)
        shapes = [(np.array([(x0, z0), (x1, z0), (x1, z1), (x0, z1)]), g) for x0, x1, z0, z1, g in sections]
        shapes_b = [(np.stack([x + a * np.cos(angle), z + b * np.sin(angle)], 1), g) for x, z, a, b, g in blobs]
        for group in (shapes, shapes_b):
            if not group:
                continue
            xz = np.stack([p for p, _ in group])  # (N, K, 2) world x, z
            zw = xz[None, :, :, 1] - s[:, None, None]  # (T, N, K) distance ahead
            polys = self._ground_points(xz[None, :, :, 0], zw)
            zs = np.stack([zw.min(2), zw.max(2)], -1)
            near_z = np.clip(zs[..., 0], 0.0, None)
            visible = (1 - self.atm.haze(near_z)) * np.clip((SHADE_Z - near_z) / SHADE_FADE, 0, 1)
            gains = 1.0 + (np.array([g for _, g in group])[None, :] - 1.0) * visible
            out.append((polys, zs, gains.astype(np.float32)))
        return out

    def _ground_texture(self, rng: np.random.Generator) -> tuple[np.ndarray, ...]:
        """What :meth:`_draw_ground` samples: a texture (Z, X) float32 of unit spread over the ground plane
        (fine grain, blotches and stains of a few metres, fixed to the world), its half-resolution sampling
        maps for the unshaken image rows it covers (with the shake margin each side), those rows and their
        contrast (fading with distance)."""
        cam, road, m = self.camera, self.world.road, self.margin
        length = self.world.layout_m + GROUND_Z + 5.0
        x0, x1 = road.kerb_left - 40.0, road.kerb_right + 40.0
        shape = (int(length / GROUND_CELL) + 2, int((x1 - x0) / GROUND_CELL) + 2)
        tex = np.zeros(shape, np.float32)
        for sigma_m, weight in ((0.2, 0.35), (0.6, 0.45), (2.0, 0.6)):
            noise = rng.normal(0.0, 1.0, shape).astype(np.float32)
            blurred = cv2.GaussianBlur(noise, (0, 0), sigma_m / GROUND_CELL)
            tex += weight * blurred / max(float(blurred.std()), 1e-6)
        tex /= max(float(tex.std()), 1e-6)
        first = int(np.ceil(cam.cy + cam.f * cam.height / GROUND_Z))
        rows = np.arange(first, cam.height_px)
        zs = (cam.f * cam.height / np.maximum(rows - cam.cy, 1e-3)).astype(np.float32)
        width = cam.width + 2 * m + (cam.width + 2 * m) % 2
        u = (np.arange(width, dtype=np.float32)[::2] - m - np.float32(cam.cx))[None, :]
        z_half = zs[::2, None]  # every other row
        map_x = np.ascontiguousarray((u * z_half / cam.f - x0) / GROUND_CELL, dtype=np.float32)
        map_z = np.ascontiguousarray(np.broadcast_to(z_half / GROUND_CELL, map_x.shape), dtype=np.float32)
        amp = (GROUND_CONTRAST * np.exp2(-zs / GROUND_FADE)).astype(np.float32)
        return tex, map_x, map_z, rows, amp

    def _draw_objects(self, img: np.ndarray, group: tuple[list[_Object], np.ndarray], t: int) -> None:
        objects, depth = group
        d = depth[:, t]
        live = np.flatnonzero(d < FAR_Z)
        for i in live[np.argsort(-d[live], kind="stable")].tolist():  # painter's order, far to near
            for track in objects[i].tracks:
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
    def _background(self, rng: np.random.Generator) -> np.ndarray:
        """Sky, hills, verge, pavements or shoulders, road with its wear and grain, lines, barriers; lit and
        fogged, with a shake margin. It is static in the image: the camera drives straight, so everything
        uniform along the road (and the far scenery) looks the same in every frame."""
        cam, atm, road, m = self.camera, self.atm, self.world.road, self.margin
        W, H = cam.width + 2 * m, cam.height_px + 2 * m
        horizon = cam.cy + m
        rows = np.arange(H, dtype=float)[:, None]
        a = np.clip(rows / max(horizon, 1), 0, 1)[..., None]
        canvas = (np.asarray(atm.sky_top) * (1 - a) + np.asarray(atm.sky_horizon) * a) * np.ones((1, W, 1))
        ground = rows[:, 0] > horizon
        canvas[ground] = atm.verge
        img = canvas.astype(np.uint8)
        self._hills(img, horizon, rng)
        off = (m, m)
        setting = road.setting
        side_w = {"city": 3.5, "suburb": 2.0, "highway": 3.0}[setting]  # pavement / shoulder width (m)
        side_colour = atm.road if setting == "highway" else atm.pavement
        if setting == "city":  # paved from kerb to house fronts
            self._ground_quad(img, road.kerb_left - 40, road.kerb_right + 40, atm.pavement, off)
        self._ground_quad(img, road.kerb_left - side_w, road.kerb_left, side_colour, off)
        self._ground_quad(img, road.kerb_right, road.kerb_right + side_w, side_colour, off)
        self._ground_quad(img, road.kerb_left, road.kerb_right, atm.road, off)
        self._road_wear(img, off, rng)
        white, yellow = (225, 225, 225), (40, 190, 225)
        for edge in (road.left_x + 0.3, road.right_x - 0.3):
            self._ground_quad(img, edge - 0.08, edge + 0.08, yellow if setting == "highway" and edge < 0 else white,
                              off)
        if road.oncoming:
            centre = road.lane_x(road.oncoming) - LANE_WIDTH / 2
            for dx in (-0.15, 0.15):
                self._ground_quad(img, centre + dx - 0.06, centre + dx + 0.06, yellow, off)
        if setting == "highway":
            self._barriers(img, off, side_w)
        img = self._light_and_fog(self._grain(img, horizon, rng), horizon)
        return self._sun_glare(img, horizon, rng) if self.glare else img

    def _sun_glare(self, img: np.ndarray, horizon: float, rng: np.random.Generator) -> np.ndarray:
        """A low sun just outside or inside the top of the view: a veil of light that washes out contrast
        around it, and a faint ghost on the opposite side (the camera drives straight, so it stays put)."""
        H, W = img.shape[:2]
        sun = np.array([rng.uniform(0.05, 0.95) * W, rng.uniform(-0.15, 0.6) * horizon])
        yy, xx = np.mgrid[0:H, 0:W].astype(np.float32)
        d2 = ((xx - sun[0]) ** 2 + (yy - sun[1]) ** 2) / (0.35 * W) ** 2
        veil = rng.uniform(0.35, 0.75) * np.exp(-d2)[..., None]
        ghost_at = np.array([W, H]) - sun * rng.uniform(0.8, 1.1)
        g2 = ((xx - ghost_at[0]) ** 2 + (yy - ghost_at[1]) ** 2) / (0.04 * W) ** 2
        veil = veil + 0.12 * np.exp(-g2)[..., None]
        white = np.array([235.0, 245.0, 255.0], np.float32)
        out = img.astype(np.float32) * (1 - veil) + white * veil
        return np.clip(out, 0, 255).astype(np.uint8)

    def _hills(self, img: np.ndarray, horizon: float, rng: np.random.Generator) -> None:
        """A ridge of far hills (or a treeline) above the horizon, hazed towards the sky colour."""
        W = img.shape[1]
        u = np.arange(W, dtype=float)
        k = self.camera.height_px / 330.0
        height = np.zeros(W)
        for amp, step in ((rng.uniform(10, 40), 160), (rng.uniform(2, 9), 40), (rng.uniform(0.5, 2.5), 8)):
            knots = rng.uniform(0, 1, int(W / (step * self.camera.px_scale)) + 4)  # value noise, one octave
            height += amp * np.interp(u / (step * self.camera.px_scale), np.arange(len(knots)), knots)
        height *= k * (0.4 if self.world.road.setting == "city" else 1.0)
        base = np.asarray(((80, 105, 85), (110, 115, 120), (70, 95, 75))[int(rng.integers(3))], float)
        colour = tuple(float(c) for c in self.atm.tint(base, np.array(0.0), np.array(self.atm.visibility * 0.45)))
        ridge = (height, colour)
        # A far treeline in front of the hills: darker, fine bumps, less haze.
        bumps = rng.uniform(0, 1, W // 3 + 4)
        trees = k * rng.uniform(2, 7) * (0.4 + np.interp(u / 3, np.arange(len(bumps)), bumps))
        trees *= np.interp(u / 90, np.arange(W // 90 + 4), rng.random(W // 90 + 4) < 0.7)  # with gaps
        dark = np.asarray(((45, 80, 55), (40, 70, 60), (55, 85, 70))[int(rng.integers(3))], float)
        green = tuple(float(c) for c in self.atm.tint(dark, np.array(0.0), np.array(self.atm.visibility * 0.2)))
        for h, c in (ridge, (trees, green)):
            top = np.round(horizon - h).astype(np.int32)
            pts = np.vstack([np.stack([u, top], 1), [[W - 1, horizon + 1], [0, horizon + 1]]]).astype(np.int32)
            cv2.fillPoly(img, [pts], c)

    def _road_wear(self, img: np.ndarray, off, rng: np.random.Generator) -> None:
        """Darker wheel tracks along every lane and the odd resurfaced lane: uniform along the road."""
        road, base = self.world.road, np.asarray(self.atm.road, float)
        for lane in range(road.lanes):
            x = road.lane_x(lane)
            if rng.random() < 0.2:  # a resurfaced (darker) or worn (lighter) lane
                self._ground_quad(img, x - LANE_WIDTH / 2 + 0.1, x + LANE_WIDTH / 2 - 0.1,
                                  tuple(base * rng.uniform(0.85, 1.12)), off)
            for dx in (-0.8, 0.8):
                self._ground_quad(img, x + dx - 0.3, x + dx + 0.3, tuple(base * rng.uniform(0.88, 0.95)), off)

    def _barriers(self, img: np.ndarray, off, shoulder: float) -> None:
        """Highway: a concrete barrier beyond the left shoulder, a steel guard rail beyond the right one."""
        road, cam = self.world.road, self.camera
        for x, y0, y1, colour in ((road.left_x - shoulder, 0.0, 0.85, (165, 168, 170)),
                                  (road.right_x + shoulder, 0.45, 0.75, (175, 178, 182))):
            wall = np.array([[x, y0, 1.0], [x, y1, 1.0], [x, y1, 2000.0], [x, y0, 2000.0]])
            cv2.fillConvexPoly(img, np.round(cam.project(wall, off)).astype(np.int32), colour)
            top = np.array([[x, y1, 1.0], [x + np.sign(x) * 0.3, y1, 1.0], [x + np.sign(x) * 0.3, y1, 2000.0],
                            [x, y1, 2000.0]])
            cv2.fillConvexPoly(img, np.round(cam.project(top, off)).astype(np.int32),
                               tuple(min(255.0, 1.15 * c) for c in colour))

    def _grain(self, img: np.ndarray, horizon: float, rng: np.random.Generator) -> np.ndarray:
        """Asphalt, grass and concrete grain: fine noise plus coarse blotches, stronger near the camera."""
        H, W = img.shape[:2]
        fine = rng.normal(0.0, 1.0, (H, W)).astype(np.float32)
        coarse = cv2.resize(rng.normal(0.0, 1.0, (H // 8 + 1, W // 8 + 1)).astype(np.float32), (W, H),
                            interpolation=cv2.INTER_CUBIC)
        near = np.clip((np.arange(H, dtype=np.float32) - horizon) / max(H - horizon, 1), 0, 1)[:, None]
        sky = np.arange(H)[:, None] <= horizon
        amp = np.where(sky, 0.6, 1.0 + 3.0 * near)
        noise = fine * amp + coarse * np.where(sky, 1.5, 6.0 * near)
        return np.clip(img.astype(np.float32) + noise[..., None], 0, 255).astype(np.uint8)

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

    def _ground_points(self, x: np.ndarray, z: np.ndarray) -> np.ndarray:
        """(T, ...) points (x, z) on the road at each frame -> (T, ..., 2) int32 pixels, shaken with the
        frame (z clipped to >= 1 m, so that a polygon reaching behind the camera still covers the bottom)."""
        z = np.maximum(z, 1.0)
        p = np.stack([np.broadcast_to(x, z.shape), 0 * z, z], -1)
        uv = self.camera.project(p, self.offsets.reshape(len(self.offsets), *(1,) * (z.ndim - 1), 2))
        return np.round(uv).astype(np.int32)

    def _ground_strips(self, xs: np.ndarray, z0: np.ndarray, z1: np.ndarray) -> np.ndarray:
        """(T, N) strips [xs0, xs1] x [z0, z1] on the road -> (T, N, 4, 2) int32 quads (z clipped to >= 1 m)."""
        x0, x1 = xs
        return self._ground_points(np.stack([x0, x1, x1, x0], -1), np.stack([z0, z0, z1, z1], -1))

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

    def _marks(self, rng: np.random.Generator) -> list[tuple[np.ndarray, np.ndarray, tuple]]:
        """Road marks fixed in the world that flow past like the dashes: concrete seams across the lanes,
        tar-sealed cracks, repair patches and (city) manhole covers. Per colour: (T, N, 4, 2) quads,
        (T, N, 2) their near and far distance, the colour."""
        road, s = self.world.road, self.world.ego_s
        length = self.world.layout_m + MARK_Z[1]
        dark, light = [], []
        zw = rng.uniform(0, 6)
        pitch = rng.uniform(4.5, 6.5) if road.setting == "highway" and rng.random() < 0.5 else 0.0
        while pitch and zw < length:  # concrete slabs: a seam across the road every few metres
            dark.append((road.left_x, road.right_x, zw, zw + 0.12))
            zw += pitch
        for _ in range(int(rng.poisson(length / 12))):  # sealed cracks, along or across the lanes
            x, z = rng.uniform(road.left_x, road.right_x), rng.uniform(0, length)
            if rng.random() < 0.5:
                dark.append((x, x + 0.07, z, z + rng.uniform(1.5, 8)))
            else:
                dark.append((x, x + rng.uniform(0.8, 3), z, z + 0.08))
        for _ in range(int(rng.poisson(length / 40))):  # repair patches
            x, z = rng.uniform(road.left_x, road.right_x - 1), rng.uniform(0, length)
            (dark if rng.random() < 0.6 else light).append((x, x + rng.uniform(0.8, 2.5), z, z + rng.uniform(0.8, 4)))
        if road.urban:
            for _ in range(int(rng.poisson(length / 30))):
                x, z = road.lane_x(int(rng.integers(road.lanes))) + rng.uniform(-1, 1), rng.uniform(0, length)
                dark.append((x - 0.3, x + 0.3, z, z + 0.6))
        base = np.asarray(self.atm.road, float)
        out = []
        for quads, gain in ((dark, 0.72), (light, 1.18)):
            if not quads:
                continue
            q = np.asarray(quads, float)  # (N, 4) x0, x1, zw0, zw1
            z0 = q[None, :, 2] - s[:, None]
            z1 = q[None, :, 3] - s[:, None]
            polys = self._ground_strips((np.broadcast_to(q[:, 0], z0.shape), np.broadcast_to(q[:, 1], z0.shape)),
                                        z0, z1)
            out.append((polys, np.stack([z0, z1], -1), self._tinted(base * gain, 20.0)))
        return out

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

    def _objects(self) -> tuple[tuple[list[_Object], np.ndarray], tuple[list[_Object], np.ndarray]]:
        """Buildings (never in front of the road) form their own back layer; the rest is sorted per frame.

        All parts of all objects are projected in one batch (:meth:`_tracks`): a city street holds a few
        hundred parts, and one NumPy call per part would cost more than drawing them."""
        w, T = self.world, self.world.frames
        specs = []  # (parts, x, z, yaw, braking, lit, far, is_building)
        for p in w.props:
            z = p.zw - w.ego_s
            parked = p.kind in ACTOR_SIZES  # a parked vehicle
            far = PARKED_FAR_Z if parked else FAR_Z
            if z.min() > far or z.max() < NEAR_Z - p.size[2]:
                continue  # never in view
            shape = SHAPES["parked_car" if p.kind == "car" else p.kind]
            specs.append((shape(*p.size, p.colour), np.full(T, p.x), z, np.full(T, p.yaw),
                          np.zeros(T, bool), not parked, far, p.kind == "building"))
        for a in w.actors:
            specs.append((SHAPES[a.kind](*a.size, a.colour), a.x, a.z, a.yaw, a.braking, True, FAR_Z, False))
        owner = [i for i, spec in enumerate(specs) for _ in spec[0]]
        tracks = self._tracks([part for spec in specs for part in spec[0]],
                              *(np.stack([specs[i][k] for i in owner]) for k in (1, 2, 3, 4)),
                              np.array([specs[i][5] for i in owner]), np.array([specs[i][6] for i in owner]),
                              np.array([covered for spec in specs for covered in _covered_tops(spec[0])]))
        buildings, others = [], []
        for i, (_, x, z, *_rest, is_building) in enumerate(specs):
            obj = _Object(np.hypot(x, z), [tr for tr, o in zip(tracks, owner, strict=True) if o == i])
            (buildings if is_building else others).append(obj)
        return tuple((group, np.stack([o.depth for o in group]) if group else np.zeros((0, T)))
                     for group in (buildings, others))

    def _tracks(self, parts: list[Part], x, z, yaw, braking, lit, far, covered=None) -> list[_Track]:
        """Project N parts for all T frames: face quads, which faces are seen, colours, when each is drawn.

        ``x, z, yaw, braking`` are (N, T) poses of each part's object, ``lit, far`` (N,) per part and
        ``covered`` (N,) whether another part of the object hides the part's top face."""
        if not parts:
            return []
        cam = self.camera
        dx, dz, w, ln, y0, y1 = (np.array([getattr(p, k) for p in parts], float)[:, None]
                                 for k in ("dx", "dz", "width", "length", "y0", "y1"))
        c, s = np.cos(yaw), np.sin(yaw)  # (N, T)
        px = x + dx * c + dz * s
        pz = z - dx * s + dz * c
        lx, lz = UNIT_CORNERS[:, 0] * w, UNIT_CORNERS[:, 2] * ln  # (N, 8)
        ly = y0 + UNIT_CORNERS[:, 1] * (y1 - y0)
        c3, s3 = c[..., None], s[..., None]
        corners = np.stack([lx[:, None] * c3 + lz[:, None] * s3 + px[..., None],
                            np.broadcast_to(ly[:, None], c3.shape[:2] + (8,)),
                            -lx[:, None] * s3 + lz[:, None] * c3 + pz[..., None]], -1)  # (N, T, 8, 3)
        uv = np.round(cam.project(corners, self.offsets[None, :, None, :])).astype(np.int32)
        polys = np.ascontiguousarray(uv[:, :, FACE_INDEX])  # (N, T, 5, 4, 2)
        centres = corners[:, :, FACE_INDEX].mean(axis=3)  # (N, T, 5, 3)
        fn = FACE_NORMALS
        normals = np.stack([fn[:, 0] * c3 + fn[:, 2] * s3, np.broadcast_to(fn[:, 1], c3.shape[:2] + (5,)),
                            -fn[:, 0] * s3 + fn[:, 2] * c3], -1)  # (N, T, 5, 3)
        visible = ((normals * (centres - np.array([0.0, cam.height, 0.0]))).sum(-1)) < 0  # (N, T, 5)
        base = np.array([p.colour for p in parts], float)
        colours = self.atm.tint(base[:, None, None, :] * FACE_SHADE[None, None, :, None], px[..., None],
                                pz[..., None])  # (N, T, 5, 3)
        for i, p in enumerate(parts):
            if p.style in LAMPS:
                colours[i] = self._face_colours(p, px[i], pz[i], braking[i], bool(lit[i]))
        mid = np.stack([px, np.broadcast_to((y0 + y1) / 2, px.shape), pz], -1)
        centre = np.round(cam.project(mid, self.offsets)).astype(np.int64)  # (N, T, 2)
        radius = np.round(cam.f * (y1 - y0) / 2 / np.maximum(pz, NEAR_Z)).astype(np.int64)
        extent = np.ptp(uv[..., 1], axis=2)
        min_extent = np.array([1 if self.atm.headlights else MIN_EXTENT.get(p.style, 1) for p in parts])[:, None]
        shown = (corners[..., 2].min(axis=2) > NEAR_Z) & (pz < far[:, None]) & (extent >= min_extent)
        shown &= (uv[..., 0].max(axis=2) >= 0) & (uv[..., 0].min(axis=2) < cam.width)
        if covered is not None:
            visible[covered, :, TOP] = False  # inside the part above it: drawing it would be overdrawn
        codes = (visible @ (1 << np.arange(5))).tolist()
        details: list = [None] * len(parts)
        T = x.shape[1]
        for style, make in DETAILS.items():
            idx = [i for i, p in enumerate(parts) if p.style == style]
            if idx:
                bands, use = make(self, polys[idx].reshape(-1, 5, 4, 2), visible[idx].reshape(-1, 5))
                bands, use = bands.reshape(len(idx), T, *bands.shape[1:]), use.reshape(len(idx), T, -1)
                for j, i in enumerate(idx):
                    details[i] = (bands[j], use[j])
        return [_Track(p.style, polys[i], visible[i], colours[i], shown[i], centre[i], radius[i],
                       [FACE_SETS[code] for code in codes[i]], details[i], bool(lit[i]))
                for i, p in enumerate(parts)]

    def _face_colours(self, part: Part, px, pz, braking, lit: bool = True) -> np.ndarray:
        """(T, 5, 3) lit and fogged colours per face; lamps glow at night and brake lights when braking."""
        base = np.asarray(part.colour, float)
        if part.style in ("tail", "head", "lamp"):
            on = lit and (self.atm.headlights or part.style == "lamp" and self.world.light != "day")
            braking = braking & lit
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
        self._shop_colour = (90.0, 170.0, 210.0) if lit_windows else self._tinted((70, 58, 50), 25.0)

    def _hood(self) -> tuple[np.ndarray, tuple]:
        """The ego car's bonnet along the bottom edge (fixed to the camera, so it does not shake)."""
        W, H = self.camera.width, self.camera.height_px
        u = np.linspace(0, W - 1, 24)
        top = H - self.camera.hood * H * (1 - ((u - W / 2) / (0.75 * W)) ** 2)
        pts = np.vstack([np.stack([u, top], 1), [[W - 1, H - 1], [0, H - 1]]])
        shade = 0.45 * self.atm.ambient + 0.05
        return np.round(pts).astype(np.int32), tuple(float(c) * shade for c in (70, 70, 75))


def _covered_tops(parts: list[Part]) -> list[bool]:
    """Per part: is its top face inside another part of the object (wheels under the body, legs under
    the torso)? Then it can never be seen."""
    def inside(p: Part, q: Part) -> bool:
        return (q is not p and q.y0 <= p.y1 < q.y1 and abs(p.dx - q.dx) + p.width / 2 <= q.width / 2
                and abs(p.dz - q.dz) + p.length / 2 <= q.length / 2)
    return [p.style not in LAMPS and any(inside(p, q) for q in parts) for p in parts]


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
    """Lamps glare at night: a wide dim bloom, a bright halo and, for headlights facing the camera, the
    horizontal streak a windscreen and lens smear them into."""
    if tr.lit and (r.atm.headlights or r.world.light == "dusk" and tr.style == "lamp"):
        if tr.style == "lamp" or tr.visible[t, FRONT if tr.style == "head" else BACK]:
            centre = (int(tr.centre[t, 0]), int(tr.centre[t, 1]))
            c = tr.colours[t, 0].tolist()
            rad = int(min(tr.radius[t] * 2.5 + 2, 60))
            if rad < 30:
                cv2.circle(img, centre, int(rad * 2.2), [0.18 * v for v in c], -1)
            cv2.circle(img, centre, rad, [0.5 * v for v in c], -1)
            if tr.style == "head" and tr.visible[t, FRONT]:
                half = int(min(rad * 5, 200))
                cv2.line(img, (centre[0] - half, centre[1]), (centre[0] + half, centre[1]), [0.6 * v for v in c],
                         max(1, rad // 4))
    _solid(r, img, tr, t)


def _crown_outlines(n: int = 4, points: int = 18) -> list[np.ndarray]:
    """Unit outlines of leaf crowns: a circle with a few lobes, so no crown is a perfect disc."""
    rng = np.random.default_rng(1234)  # fixed shapes: the variety comes from which one a tree gets
    a = np.linspace(0, 2 * np.pi, points, endpoint=False)
    out = []
    for _ in range(n):
        r = 1 + sum(rng.uniform(0.04, 0.12) * np.cos(k * a + rng.uniform(0, 2 * np.pi)) for k in (2, 3, 5))
        r += rng.uniform(-0.06, 0.06, points)
        out.append(np.stack([r * np.cos(a), 0.92 * r * np.sin(a)], 1))
    return out


CROWNS = _crown_outlines()


def _crown(r: Renderer, img: np.ndarray, tr: _Track, t: int) -> None:
    """A lobed crown and a lighter clump where the sun (from above) catches it."""
    (u, v), rad, col = tr.centre[t], int(tr.radius[t]), tr.colours[t, 2].tolist()
    if rad < 4:
        cv2.circle(img, (int(u), int(v)), rad, col, -1)
        return
    outline = CROWNS[int(tr.polys[0, 0, 0, 0]) % len(CROWNS)]  # a per-tree choice that stays put
    cv2.fillPoly(img, [np.round(outline * rad + (u, v)).astype(np.int32)], col)
    if rad < 10:
        return
    light = (min(255.0, 1.22 * col[0]), min(255.0, 1.22 * col[1]), min(255.0, 1.22 * col[2]))
    cv2.circle(img, (int(u - 0.25 * rad), int(v - 0.35 * rad)), int(0.5 * rad), light, -1)


def _building(r: Renderer, img: np.ndarray, tr: _Track, t: int) -> None:
    """Block faces, then a grid of windows in one fillPoly call."""
    _solid(r, img, tr, t)
    insets = tr.insets(t)
    if insets is not None:
        cv2.fillPoly(img, insets, r._window_colour)


def _shop(r: Renderer, img: np.ndarray, tr: _Track, t: int) -> None:
    """Street level: shop windows below a fascia."""
    _solid(r, img, tr, t)
    insets = tr.insets(t)
    if insets is not None:
        cv2.fillPoly(img, insets, r._shop_colour)


def _insets(polys: np.ndarray, visible: np.ndarray, lo: np.ndarray, hi: np.ndarray, margin: float,
            min_height: float, cols: tuple[np.ndarray, np.ndarray] | None = None,
            faces: tuple[int, ...] = (0, 1, 2, 3)) -> tuple[np.ndarray, np.ndarray]:
    """(T, 5, 4, 2) face quads -> (T, F, K, 4, 2) insets on the F side ``faces``: rows [lo_r, hi_r]
    (fractions of the face height) cut into windows [cols[0]_c, cols[1]_c] (fractions of its width; one
    window inset by ``margin`` at both sides without ``cols``), K = rows x columns; and the (T, F) mask
    of those faces seen and at least ``min_height`` px tall."""
    f = list(faces)
    q = polys[:, f].astype(np.float32)  # (T, F, 4, 2): bl, br, tr, tl
    bl, br, tr_, tl = (q[:, :, i, None] for i in range(4))  # (T, F, 1, 2)
    c0, c1 = (np.asarray(c, np.float32)[:, None] for c in (cols or ([margin], [1 - margin])))  # (C, 1)
    v = np.concatenate([lo, hi]).astype(np.float32)[:, None]  # (2R, 1)
    left = bl + (tl - bl) * v  # (T, F, 2R, 2): the face's left and right edges at each row line
    span = br + (tr_ - br) * v - left
    R = len(lo)
    lo_l, lo_s = left[:, :, :R, None], span[:, :, :R, None]  # (T, F, R, 1, 2)
    hi_l, hi_s = left[:, :, R:, None], span[:, :, R:, None]
    bands = np.stack([lo_l + lo_s * c0, lo_l + lo_s * c1, hi_l + hi_s * c1, hi_l + hi_s * c0], -2)
    T, F = q.shape[:2]
    bands = np.rint(bands).astype(np.int32).reshape(T, F, -1, 4, 2)  # (T, F, R * C, 4, 2)
    tall = np.abs(q[:, :, 3, 1] - q[:, :, 0, 1]) >= min_height
    return bands, visible[:, f] & tall


def _glass_detail(r: Renderer, polys: np.ndarray, visible: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return _insets(polys, visible, np.array([0.12]), np.array([0.88]), 0.1, 4)


def _window_detail(r: Renderer, polys: np.ndarray, visible: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    lo = np.arange(0.1, 0.92, 0.14)
    left = np.arange(0.05, 0.94, 0.24)
    # Only the long sides, which face the street: a row of buildings hides its end walls.
    return _insets(polys, visible, lo, lo + 0.07, 0.04, 20, (left, left + 0.14), faces=(2, 3))


def _shop_detail(r: Renderer, polys: np.ndarray, visible: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    left = np.arange(0.03, 0.95, 0.24)
    return _insets(polys, visible, np.array([0.05]), np.array([0.7]), 0.0, 12, (left, left + 0.2), faces=(2, 3))


def _ribbon_detail(r: Renderer, polys: np.ndarray, visible: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    lo = np.arange(0.1, 0.92, 0.14)
    return _insets(polys, visible, lo, lo + 0.07, 0.03, 14, faces=(2, 3))


DETAILS = {"glass": _glass_detail, "building": _window_detail, "ribbon": _ribbon_detail, "shop": _shop_detail}


STYLES = {"solid": _solid, "glass": _glass, "shadow": _shadow, "tail": _lamp, "head": _lamp, "lamp": _lamp,
          "crown": _crown, "building": _building, "ribbon": _building, "shop": _shop}

