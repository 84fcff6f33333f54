"""Scenario and actor kinematics of one synthetic clip, in the ego camera's frame.

Each clip takes place in a setting (:data:`SETTINGS`: city street, suburban road or divided highway)
that decides the road, the ego speed, the roadside (shops and parked cars, trees and houses, barriers)
and the traffic; cars, trucks, bicycles, scooters and motorcycles ride in it and can be the hazard.

Coordinates: x metres to the right, z metres forward from the camera, y metres up from the road. The
road is straight, so static things at world distance ``zw`` sit at ``z = zw - ego_s[t]``. Every actor
stores its whole trajectory as per-frame arrays, so rendering and gaze never integrate anything.

A hazard follows a *progress* curve ``f[t]`` from its start pose (f = 0) to the contact pose (f = 1):
``f = s**2`` with ``s = (t - onset) / (toa - onset)``, i.e. constant acceleration that ends in contact at
the toa frame. A near miss follows the same curve, aborts part-way (brakes to a halt short of contact)
and, for vehicles that can, pulls back.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

EGO_FRONT_Z = 2.0
"""Distance from the camera to the ego car's front bumper (m): contact happens at this z."""
LANE_WIDTH = 3.5
"""Lane width (m)."""
EGO_HALF_WIDTH = 0.9
"""Half width of the ego car (m)."""
CROSSING_SLACK = 1.2
"""The side road / zebra centre lies this far beyond the ego front at the contact frame (m)."""
ABORT_RANGE = (0.45, 0.62)
"""Where a near miss usually aborts, as a share ``s`` of its onset->(would-be) contact span. Until then it
follows the accident's progress curve exactly, so an accident only becomes distinct from every near miss
late in its span; :func:`distinct_frame` dates it generously at the range's low end."""

# kind -> (width, height, length) ranges in metres, (low, high)
ACTOR_SIZES: dict[str, tuple[tuple[float, float], tuple[float, float], tuple[float, float]]] = {
    "car": ((1.7, 1.9), (1.4, 1.6), (4.0, 4.8)),
    "truck": ((2.3, 2.5), (2.8, 3.5), (7.0, 10.0)),
    "bike": ((0.6, 0.8), (1.5, 1.7), (1.7, 2.0)),  # bicycle
    "scooter": ((0.65, 0.8), (1.5, 1.7), (1.6, 1.9)),
    "motorcycle": ((0.75, 0.95), (1.45, 1.65), (2.0, 2.3)),
    "pedestrian": ((0.5, 0.6), (1.6, 1.85), (0.35, 0.45)),
}
TWO_WHEELERS = ("bike", "scooter", "motorcycle")
"""Bicycles, scooters and motorcycles: a rider on two wheels (scooters fill the crash footage of DAD)."""
SETTINGS = ("city", "suburb", "highway")
"""Street settings: cluttered city streets (shops, parked cars, crowds), suburban and rural roads
(trees, fields, hills), and divided highways (barriers, no pedestrians, higher speeds)."""
SETTING_SCENARIOS = {"city": ("rear_end", "cut_in", "junction", "pedestrian", "oncoming"),
                     "suburb": ("rear_end", "cut_in", "junction", "pedestrian", "oncoming"),
                     "highway": ("rear_end", "cut_in")}
"""Scenarios each setting can host (a highway has no crossings and no oncoming lane)."""
PARKING_WIDTH = 2.3
"""Width of a parking strip between the road and the pavement (m)."""
CAR_COLOURS = np.array([[200, 200, 205], [30, 30, 35], [40, 40, 160], [150, 60, 20], [120, 120, 125],
                        [20, 90, 30], [230, 230, 235], [40, 150, 200], [90, 40, 90]], np.float32)  # BGR


@dataclass(frozen=True)
class Road:
    """A straight road: ``lanes`` lanes, the ego lane centred at x = 0, the leftmost ``oncoming`` oncoming."""

    lanes: int
    """Number of lanes (2-4)."""
    ego_lane: int
    """Index of the ego lane, counted from the left."""
    oncoming: int
    """How many of the leftmost lanes carry oncoming traffic (0 = one-way road)."""
    crossing_z: float | None
    """World z of a side road (junction) or zebra crossing, if the scenario has one."""
    crossing_kind: str | None
    """"junction" or "zebra" (None without a crossing)."""
    setting: str = "suburb"
    """city, suburb or highway (see :data:`SETTINGS`)."""
    parking: bool = False
    """Cars parked along both kerbs (a strip of :data:`PARKING_WIDTH` outside the road edges)."""

    @property
    def urban(self) -> bool:
        """Buildings along the road (city) rather than trees and fields."""
        return self.setting == "city"

    @property
    def kerb_left(self) -> float:
        """Left kerb: the road edge, or the outer edge of the parking strip (m)."""
        return self.left_x - (PARKING_WIDTH if self.parking else 0.0)

    @property
    def kerb_right(self) -> float:
        """Right kerb (m)."""
        return self.right_x + (PARKING_WIDTH if self.parking else 0.0)

    def lane_x(self, lane: int) -> float:
        """Lateral centre of a lane (m)."""
        return (lane - self.ego_lane) * LANE_WIDTH

    @property
    def left_x(self) -> float:
        """Left road edge (m)."""
        return self.lane_x(0) - LANE_WIDTH / 2

    @property
    def right_x(self) -> float:
        """Right road edge (m)."""
        return self.lane_x(self.lanes - 1) + LANE_WIDTH / 2


@dataclass(frozen=True)
class Actor:
    """A moving road user. Arrays have shape (T,) and are in the ego camera frame."""

    kind: str
    """car, truck, bike, scooter, motorcycle or pedestrian."""
    size: tuple[float, float, float]
    """(width, height, length) in metres."""
    colour: tuple[float, float, float]
    """Body colour, BGR."""
    x: np.ndarray
    """(T,) lateral centre."""
    z: np.ndarray
    """(T,) longitudinal centre."""
    yaw: np.ndarray
    """(T,) heading in radians relative to the ego heading (0 = same way, pi = oncoming, +pi/2 = to the right)."""
    braking: np.ndarray
    """(T,) bool, brake lights on."""


@dataclass(frozen=True)
class Prop:
    """A static roadside object at world distance ``zw``."""

    kind: str
    """pole, tree, building, sign, bush or light (traffic light)."""
    x: float
    """Lateral centre (m)."""
    zw: float
    """World distance along the road (m)."""
    size: tuple[float, float, float]
    """(width, height, length) in metres."""
    colour: tuple[float, float, float]
    """Main colour, BGR."""
    yaw: float = 0.0
    """Heading (parked vehicles: 0 = parked the ego's way, pi = facing the camera)."""


@dataclass(frozen=True)
class ClipWorld:
    """Everything that happens in one clip, frame by frame."""

    scenario: str
    """Scenario name (see :data:`drivex.synth.config.SCENARIOS`)."""
    label: int
    """1 = accident, 0 = none."""
    near_miss: bool
    """The hazard starts its manoeuvre and aborts (label 0 only)."""
    onset: int | None
    """Frame where the dangerous manoeuvre starts; None when nothing dangerous happens."""
    toa: int
    """Contact frame (-1 without accident)."""
    closest: int | None
    """Frame where a near miss comes closest (None otherwise)."""
    distinct: int | None
    """First frame whose hazard motion tells this clip from the other label's (see :func:`distinct_frame`)."""
    fps: int
    """Frame rate."""
    road: Road
    """Road layout."""
    ego_s: np.ndarray
    """(T,) distance the ego car has travelled (m)."""
    ego_v: np.ndarray
    """(T,) ego speed (m/s)."""
    actors: tuple[Actor, ...]
    """All road users; ``actors[hazard]`` is the hazard."""
    hazard: int
    """Index of the hazard actor."""
    props: tuple[Prop, ...]
    """Roadside objects."""
    weather: str
    """clear, rain, fog or snow."""
    light: str
    """day, dusk or night."""
    shake: np.ndarray
    """(T, 2) camera shake in pixels at 792 px width (dx, dy)."""
    dive: np.ndarray | None = None
    """(T, 2) how far the picture moves as the nose dips under braking (px at 792 wide, like ``shake``), or
    None. Kept apart from the shake so that the scenery is drawn as without it."""
    cruise_s: np.ndarray | None = None
    """(T,) for a braking clip, the distance its car would have travelled at its cruise, and
    ``cruise_shake`` the shake it would have had: its layout (marks, props, walkers, shade, passing cars) and
    the renderer's margin follow them, so that it is the clip without the braking until it brakes. None:
    ``ego_s`` and ``shake``."""
    cruise_shake: np.ndarray | None = None

    @property
    def frames(self) -> int:
        """Number of frames."""
        return len(self.ego_s)

    @property
    def camera_motion(self) -> np.ndarray:
        """(T, 2) the picture's whole motion: shake and dive."""
        return self.shake if self.dive is None else self.shake + self.dive

    @property
    def layout_m(self) -> float:
        """Metres of road the clip's layout covers (the distance driven, at the cruise for a braking clip)."""
        return float(self.layout_s[-1])

    @property
    def layout_shake(self) -> np.ndarray:
        """(T, 2) the shake the scenery is drawn for (:attr:`cruise_shake` or ``shake``)."""
        return self.shake if self.cruise_shake is None else self.cruise_shake

    @property
    def layout_s(self) -> np.ndarray:
        """(T,) the distance driven that the clip's layout is laid along (:attr:`cruise_s` or ``ego_s``)."""
        return self.ego_s if self.cruise_s is None else self.cruise_s


@dataclass(frozen=True)
class Timing:
    """Frame timing of the hazard's manoeuvre."""

    onset: int | None
    """Start of the manoeuvre (None: the hazard never manoeuvres)."""
    toa: int
    """Contact frame for accidents; for near misses the frame contact *would* have happened."""
    accident: bool
    """Whether contact happens."""


def distinct_frame(timing: Timing, abort_s: float | None) -> int | None:
    """First frame from which the hazard's motion differs from the other label's; None without a manoeuvre.

    A near miss departs from the accident curve at its abort point ``abort_s``. An accident is dated at
    the low end of :data:`ABORT_RANGE`: generous, since near misses aborting later still look the same.
    """
    if timing.onset is None:
        return None
    share = ABORT_RANGE[0] if abort_s is None else abort_s
    return min(timing.onset + int(np.ceil(share * (timing.toa - timing.onset))), timing.toa)


def progress_curve(frames: int, timing: Timing, fps: int, rng: np.random.Generator, retreat: bool,
                   f_clear: float = 1.0) -> tuple[np.ndarray, int | None, float | None]:
    """(T,) progress f in [0, 1] along the hazard's path, the closest frame of a near miss, and its abort
    point ``s_a`` (None for accidents and clips without a manoeuvre).

    Accident: ``f = s^2`` up to contact, then 1. Near miss: the same until an abort point ``s_a``, then
    the closing speed falls linearly to zero at ``f_max < 1``; with ``retreat`` f then eases back to 0
    over 1.5 s (the lead car drives off, the swerving car returns to its lane).
    """
    f = np.zeros(frames)
    if timing.onset is None:
        return f, None, None
    t = np.arange(frames, dtype=float)
    span = timing.toa - timing.onset
    s = np.clip((t - timing.onset) / span, 0.0, None)
    if timing.accident:
        return np.minimum(s**2, 1.0), None, None
    f_max = min(rng.uniform(0.55, 0.72), f_clear)
    s_a = min(rng.uniform(*ABORT_RANGE), np.sqrt(0.75 * f_max))
    d = (f_max - s_a**2) / s_a  # braking length in s units: f_a + v_a d / 2 = f_max with v_a = 2 s_a
    u = s - s_a
    braking = s_a**2 + 2 * s_a * u - (s_a / d) * u**2
    f = np.where(s <= s_a, s**2, np.where(u <= d, braking, f_max))
    stop = timing.onset + (s_a + d) * span
    if retreat:
        back = np.clip((t - stop) / (1.5 * fps), 0.0, 1.0)
        f = np.where(t > stop, f_max * (1 - back * back * (3 - 2 * back)), f)
    return f, min(int(np.ceil(stop)), frames - 1), float(s_a)


def heading(x: np.ndarray, z: np.ndarray, ego_v: np.ndarray, fps: int, base: float) -> np.ndarray:
    """(T,) yaw from the world-frame velocity; ``base`` where the actor (nearly) stands still."""
    vx = np.gradient(x) * fps
    vz = np.gradient(z) * fps + ego_v
    yaw = np.arctan2(vx, vz)
    still = np.hypot(vx, vz) < 0.8
    return np.where(still, base, yaw)


def aftermath(x: np.ndarray, z: np.ndarray, toa: int, fps: int,
              rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """After contact the hazard is shoved a little forward and sideways and stays in front of the ego car."""
    tau = np.clip((np.arange(len(x)) - toa) / fps, 0.0, None)
    settle = 1 - np.exp(-tau / 0.15)
    return x + rng.uniform(-0.6, 0.6) * settle, z + rng.uniform(0.3, 1.0) * settle


def actor_size(kind: str, rng: np.random.Generator) -> tuple[float, float, float]:
    """Random (width, height, length) for a kind."""
    return tuple(float(rng.uniform(lo, hi)) for lo, hi in ACTOR_SIZES[kind])  # type: ignore[return-value]


def vehicle_colour(rng: np.random.Generator) -> tuple[float, float, float]:
    """A plausible car paint colour, BGR."""
    c = CAR_COLOURS[rng.integers(len(CAR_COLOURS))] * rng.uniform(0.85, 1.1)
    return tuple(float(v) for v in np.clip(c, 0, 255))  # type: ignore[return-value]


def person_colour(rng: np.random.Generator) -> tuple[float, float, float]:
    """A bright-ish clothing colour, BGR (pedestrians should be salient)."""
    return tuple(float(v) for v in rng.uniform([20, 20, 60], [200, 220, 255]))  # type: ignore[return-value]


# ---------------------------------------------------------------------------------------------------------------
# Hazard builders: (rng, road, timing, ego, fps) -> (kind, size, x, z, base yaw, retreat, path length)
# Each returns the hazard's start pose at f = 0 and its contact pose at f = 1.
# ---------------------------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class HazardPath:
    """Start (f = 0) and contact (f = 1) pose of a hazard, plus how it moves around them."""

    kind: str
    """Actor kind."""
    size: tuple[float, float, float]
    """(width, height, length)."""
    start_x: float
    """x at f = 0."""
    contact_x: float
    """x at f = 1."""
    start_z: np.ndarray
    """(T,) z when f = 0 (may move: oncoming traffic, static kerb objects)."""
    contact_z: np.ndarray
    """(T,) z when f = 1."""
    base_yaw: float
    """Heading while standing still."""
    retreat: bool
    """A near miss pulls back after stopping (vehicles in lanes) instead of staying put."""
    lateral: bool
    """The hazard passes beside the ego car if it aborts (crossing, oncoming): a near miss must stop
    laterally clear of the ego car's path; otherwise it must stop short of its rear bumper."""

    def clear_progress(self) -> float:
        """Largest progress f a near miss may reach and still leave a gap (lateral 0.6 m, longitudinal 1 m)."""
        if self.lateral:
            half = (self.size[2] if abs(abs(self.base_yaw) - np.pi / 2) < 0.1 else self.size[0]) / 2
            stop = np.sign(self.start_x) * (EGO_HALF_WIDTH + 0.6 + half)
            return float(np.clip((self.start_x - stop) / (self.start_x - self.contact_x), 0.05, 1.0))
        length = float(np.hypot(self.start_x - self.contact_x, self.start_z[0] - self.contact_z[0]))
        return float(np.clip(1 - 1.0 / max(length, 1e-3), 0.05, 1.0))


def _two_wheeler(rng: np.random.Generator, p: tuple[float, float, float] = (0.3, 0.45, 0.25)) -> str:
    """bike, scooter or motorcycle with probabilities ``p``."""
    return str(TWO_WHEELERS[rng.choice(3, p=np.asarray(p) / sum(p))])


def _rear_end(rng, road, timing, ego_s, ego_v, fps) -> HazardPath:
    u = rng.random()
    kind = "truck" if u < 0.22 else _two_wheeler(rng, (0.1, 0.5, 0.4)) if u < 0.4 else "car"
    size = actor_size(kind, rng)
    contact = EGO_FRONT_Z + size[2] / 2
    lead_s = (timing.toa - timing.onset) / fps if timing.onset is not None else 2.0
    gap = contact + 0.5 * rng.uniform(4.0, 8.0) * lead_s**2  # constant relative deceleration ends in contact
    T = len(ego_s)
    return HazardPath(kind, size, 0.0, 0.0, np.full(T, gap), np.full(T, contact), 0.0, True, False)


def _cut_in(rng, road, timing, ego_s, ego_v, fps) -> HazardPath:
    kind = _two_wheeler(rng, (0.2, 0.5, 0.3)) if rng.random() < 0.35 else "car"
    size = actor_size(kind, rng)
    side = _free_side(road, rng)
    T = len(ego_s)
    start_z = rng.uniform(6.0, 12.0) + size[2] / 2
    return HazardPath(kind, size, side * LANE_WIDTH, side * 0.4, np.full(T, start_z),
                      np.full(T, EGO_FRONT_Z + size[2] / 2), 0.0, True, False)


def _junction(rng, road, timing, ego_s, ego_v, fps) -> HazardPath:
    kind = rng.choice(["car", "car", "car", "truck", "bike", "scooter", "scooter", "motorcycle"])
    size = actor_size(str(kind), rng)
    side = 1.0 if road.oncoming == 0 or rng.random() < 0.6 else -1.0
    edge = road.right_x if side > 0 else road.left_x
    start_x = edge + side * (size[2] / 2 + 1.0)
    z = road.crossing_z - CROSSING_SLACK + size[0] / 2 - ego_s  # the side road is fixed in the world
    return HazardPath(str(kind), size, start_x, 0.0, z, z, -side * np.pi / 2, False, True)


def _pedestrian(rng, road, timing, ego_s, ego_v, fps) -> HazardPath:
    kind = _two_wheeler(rng, (0.55, 0.45, 0.0)) if rng.random() < 0.35 else "pedestrian"
    size = actor_size(kind, rng)
    side = 1.0 if rng.random() < 0.7 else -1.0
    edge = road.right_x if side > 0 else road.left_x
    z = road.crossing_z - CROSSING_SLACK + size[2] / 2 - ego_s
    return HazardPath(kind, size, edge + side * 0.8, side * 0.2, z, z, -side * np.pi / 2, False, True)


def _oncoming(rng, road, timing, ego_s, ego_v, fps) -> HazardPath:
    u = rng.random()
    kind = "truck" if u < 0.2 else _two_wheeler(rng, (0.0, 0.5, 0.5)) if u < 0.35 else "car"
    size = actor_size(kind, rng)
    T = len(ego_s)
    speed = rng.uniform(8.0, 14.0)
    toa = timing.toa
    t = np.arange(T)
    contact = EGO_FRONT_Z + size[2] / 2
    # Closing speed is ego + oncoming speed until contact; the ego speed is constant before toa.
    z = contact + (speed + ego_v[0]) * (toa - t) / fps
    return HazardPath(kind, size, road.lane_x(road.ego_lane - 1), -0.5, z, z, np.pi, True, True)


def _free_side(road: Road, rng: np.random.Generator) -> float:
    """-1 or +1: a neighbouring same-direction lane to cut in from."""
    sides = [s for s in (-1, 1) if road.oncoming <= road.ego_lane + s < road.lanes]
    return float(rng.choice(sides))


HAZARDS: dict[str, Callable[..., HazardPath]] = {
    "rear_end": _rear_end, "cut_in": _cut_in, "junction": _junction, "pedestrian": _pedestrian,
    "oncoming": _oncoming,
}


SETTING_MIX = {"city": 0.45, "suburb": 0.3, "highway": 0.25}
"""How often each setting is drawn by "mix" (among those that can host the scenario)."""
EGO_SPEED = {"city": (7.0, 13.0), "suburb": (10.0, 16.0), "highway": (20.0, 29.0)}
"""Ego cruise speed range per setting (m/s)."""


def setting_weights(choice: str) -> dict[str, float]:
    """How often each setting is drawn for ``choice``: one setting ("highway"), "mix" (:data:`SETTING_MIX`) or
    weights such as "highway=3,city=1" (settings left out get 0; the weights need not sum to 1)."""
    if choice in SETTINGS:
        return {n: float(n == choice) for n in SETTINGS}
    if choice == "mix":
        return dict(SETTING_MIX)
    weights, seen = dict.fromkeys(SETTINGS, 0.0), set()
    for part in choice.split(","):
        name, sep, value = part.partition("=")
        name = name.strip()
        try:
            weight = float(value)
        except ValueError:
            weight = -1.0
        if not sep or name not in SETTINGS or not weight >= 0:
            raise ValueError(f"scene must be {', '.join(SETTINGS)}, mix or weights like highway=3,city=1; "
                             f"got {choice!r}")
        if name in seen:
            raise ValueError(f"scene gives {name} twice in {choice!r}")
        seen.add(name)
        weights[name] = weight
    if sum(weights.values()) <= 0:
        raise ValueError(f"scene weights must have a positive sum, got {choice!r}")
    return weights


def draw_setting(scenario: str, choice: str, rng: np.random.Generator) -> str:
    """The clip's setting: ``choice``, or with "mix" or weights (:func:`setting_weights`) one drawn among the
    settings that host the scenario."""
    if choice in SETTINGS:
        return choice
    weights = setting_weights(choice)
    names = [n for n in SETTINGS if scenario in SETTING_SCENARIOS[n] and weights[n] > 0]
    if not names:
        raise ValueError(f"no setting of scene {choice!r} hosts a {scenario} scenario")
    p = np.array([weights[n] for n in names])
    return names[rng.choice(len(names), p=p / p.sum())]


def make_road(scenario: str, rng: np.random.Generator, ego_s_at_toa: float, setting: str = "suburb") -> Road:
    """A road that fits the scenario: cut-in needs a same-direction neighbour, oncoming a two-way road;
    highways are one-way with 2-4 lanes, city streets often have parked cars along both kerbs."""
    lanes = int(rng.integers(2, 5))
    two_way = scenario == "oncoming" or (scenario != "cut_in" and rng.random() < 0.5)
    two_way = two_way and setting != "highway"
    oncoming = lanes // 2 if two_way else 0
    if scenario == "cut_in":
        lanes = max(lanes, 2 + oncoming)
    ego_lane = oncoming if two_way else int(rng.integers(0, lanes))
    if scenario == "cut_in" and oncoming == 0 and lanes == 1:
        ego_lane = 0
    crossing = {"junction": "junction", "pedestrian": "zebra"}.get(scenario)
    crossing_z = None
    if crossing is not None:
        crossing_z = ego_s_at_toa + EGO_FRONT_Z + CROSSING_SLACK
    parking = setting != "highway" and bool(rng.random() < (0.75 if setting == "city" else 0.3))
    return Road(lanes, ego_lane, oncoming, crossing_z, crossing, setting, parking)


# ---------------------------------------------------------------------------------------------------------------
# Whole clip
# ---------------------------------------------------------------------------------------------------------------

def sample_timing(frames: int, fps: int, rng: np.random.Generator, dangerous: bool, accident: bool) -> Timing:
    """Contact >= 2 s after the start and >= 0.5 s before the end; onset 1-3 s before contact."""
    lo = int(np.ceil(2.0 * fps)) + 2
    hi = frames - 1 - int(np.ceil(0.6 * fps))
    toa = int(rng.integers(lo, max(hi, lo) + 1))
    lead = rng.uniform(1.0, min(3.0, toa / fps - 0.6))
    onset = toa - int(round(lead * fps))
    return Timing(onset if dangerous else None, toa, accident)


def _ego_motion(frames: int, fps: int, toa: int, accident: bool, rng: np.random.Generator,
                speed: tuple[float, float] = (9.0, 15.0), stop: tuple[float, float] | None = None):
    """(T,) distance and speed: constant cruise, and a hard stop within ~0.4 s of a crash; ``stop`` (start
    in seconds, deceleration in m/s^2) brakes a clip without a crash to a standstill instead."""
    v0 = rng.uniform(*speed)
    t = np.arange(frames)
    v = np.full(frames, v0)
    if accident:
        v = np.where(t > toa, v0 * np.exp(-(t - toa) / (0.12 * fps)), v0)
    elif stop is not None:
        v = np.maximum(v0 - stop[1] * np.clip(t / fps - stop[0], 0.0, None), 0.0)
    return _distance(v, fps), v


def _distance(v: np.ndarray, fps: int) -> np.ndarray:
    """(T,) metres travelled by the start of each frame at the speeds ``v`` (m/s)."""
    return np.concatenate([[0.0], np.cumsum(v[:-1]) / fps])


def _hazard_actor(path: HazardPath, f: np.ndarray, timing: Timing, ego_v: np.ndarray, fps: int,
                  rng: np.random.Generator, colour) -> Actor:
    x = path.start_x + (path.contact_x - path.start_x) * f
    z = path.start_z + (path.contact_z - path.start_z) * f
    yaw = heading(x, z, ego_v, fps, path.base_yaw)  # from the approach, before the crash freezes it
    if timing.accident:
        # Both stop together: freeze the contact pose, then shove and spin the hazard a little.
        after = np.arange(len(x)) >= timing.toa
        hit = timing.toa - 1
        x, z = np.where(after, x[timing.toa], x), np.where(after, z[timing.toa], z)
        x, z = aftermath(x, z, timing.toa, fps, rng)
        spin = rng.uniform(-0.25, 0.25) * (1 - np.exp(-np.clip(np.arange(len(x)) - timing.toa, 0, None) / fps / 0.2))
        yaw = np.where(after, yaw[hit] + spin, yaw)
    braking = np.gradient(np.gradient(z)) * fps * fps < -1.0
    return Actor(path.kind, path.size, colour, x, z, yaw, braking)


def _traffic_kind(rng: np.random.Generator) -> str:
    """What a vehicle in traffic is: a truck (13 %), a two-wheeler (17 %, mostly scooters) or a car."""
    u = rng.random()
    return "truck" if u < 0.13 else _two_wheeler(rng, (0.15, 0.5, 0.35)) if u < 0.3 else "car"


def _lane_traffic(rng, road: Road, ego_v: np.ndarray, fps: int, density: float, hazard: Actor) -> list[Actor]:
    """Background vehicles: a steady flow per lane (one speed per lane, so they never collide)."""
    frames = len(ego_v)
    t = np.arange(frames) / fps
    actors: list[Actor] = []
    for lane in range(road.lanes):
        oncoming = lane < road.oncoming
        rel_v = -(ego_v[0] + rng.uniform(8, 14)) if oncoming else rng.uniform(-2.0, 2.5)
        zmin = 40.0 if lane == road.ego_lane else 6.0
        placed: list[float] = []
        for _ in range(int(rng.poisson((2.2 if road.setting == "highway" else 1.6) * density))):
            z0 = float(rng.uniform(zmin, 220.0 if oncoming else 110.0))
            if any(abs(z0 - p) < 14 for p in placed):
                continue
            kind = _traffic_kind(rng)
            size = actor_size(kind, rng)
            x = np.full(frames, road.lane_x(lane) + rng.uniform(-0.3, 0.3))
            z = z0 + rel_v * t
            if np.any((np.abs(x - hazard.x) < 2.6) & (np.abs(z - hazard.z) < 12)):
                continue  # would drive through the hazard
            placed.append(z0)
            yaw = np.full(frames, np.pi if oncoming else 0.0)
            actors.append(Actor(kind, size, vehicle_colour(rng), x, z, yaw, np.zeros(frames, bool)))
    return actors


def passing_traffic(world: ClipWorld, rate: float, rng: np.random.Generator) -> tuple[Actor, ...]:
    """The clip's road users with vehicles added in the same-direction side lanes that overtake the ego car
    from behind, or that it overtakes.

    A steady flow per lane (:func:`_lane_traffic`) starts every vehicle ahead and keeps its distance, so
    nothing ever enters the picture at its edge; on a real multi-lane road cars do all the time, close and
    large, as they pass. ``rate`` is the expected number per side lane and clip. Each moves at a constant
    speed 3-9 m/s faster (two in three, level with the camera 0 to 1.2 s before the clip's end, so that it
    is seen pulling ahead) or 3-7 m/s slower than the ego's cruise (level 1.2 s in or later: it is seen
    drifting back out of the picture). A background vehicle it would drive through is taken out; one that
    would come near the hazard, or another passer, is not added. The hazard, label and timing are untouched,
    so the actors' order is kept: ``actors[hazard]`` stays the hazard.
    """
    road, fps, frames = world.road, world.fps, world.frames
    t = np.arange(frames) / fps
    cruise = float(world.ego_v[0])
    actors = list(world.actors)
    keep = [True] * len(actors)
    protected = {world.hazard}

    # Judged where the cruise would put them, so that a braking clip gets its twin's passers: the lane
    # traffic keeps its distance to the ego car, a passer (like the world) falls back by what braking lost.
    braked, first_passer = world.ego_s - world.layout_s, len(actors)

    def near(k: int, x: np.ndarray, z: np.ndarray) -> bool:
        a = actors[k]
        return bool(np.any((np.abs(x - a.x) < 2.6) & (np.abs(z + (0 if k >= first_passer else braked) - a.z) < 10)))

    for lane in range(road.oncoming, road.lanes):
        if lane == road.ego_lane:
            continue
        for _ in range(int(rng.poisson(rate))):
            if rng.random() < 2 / 3:
                rel_v, t_level = rng.uniform(3.0, 9.0), rng.uniform(0.0, t[-1] - 1.2)
            else:
                rel_v, t_level = -min(rng.uniform(3.0, 7.0), cruise - 1.0), rng.uniform(1.2, t[-1])
            level = int(np.clip(round(t_level * fps), 0, frames - 1))
            # a constant speed of its own, level with the camera at t_level of the cruise (a braking clip's
            # passers are its twin's); the ego's distance (ego_s) carries its crash stop or braking
            z = (cruise + rel_v) * (t - t_level) - (world.ego_s - world.layout_s[level])
            kind = _traffic_kind(rng)
            size = actor_size(kind, rng)
            x = np.full(frames, road.lane_x(lane) + rng.uniform(-0.3, 0.3))
            colour = vehicle_colour(rng)
            hits = [k for k in range(len(actors)) if keep[k] and near(k, x, z)]
            if any(k in protected for k in hits):
                continue
            for k in hits:
                keep[k] = False
            protected.add(len(actors))
            actors.append(Actor(kind, size, colour, x, z, np.zeros(frames), np.zeros(frames, bool)))
            keep.append(True)
    return tuple(a for a, k in zip(actors, keep, strict=True) if k)


def _walkers(rng, road: Road, ego_s: np.ndarray, fps: int, density: float, reach: float) -> list[Actor]:
    """Pedestrians strolling along the pavements (salient, but never dangerous); crowds in the city, none
    on a highway. They start along the first ``reach`` metres of the road (the clip's layout) and 80 m beyond."""
    frames = len(ego_s)
    t = np.arange(frames) / fps
    actors = []
    rate = {"city": 6.0, "suburb": 1.5, "highway": 0.0}[road.setting]
    for _ in range(int(rng.poisson(rate * density))):
        side = rng.choice([-1.0, 1.0])
        x0 = (road.kerb_right if side > 0 else road.kerb_left) + side * rng.uniform(0.6, 3.0)
        speed = rng.uniform(-1.5, 1.5)
        z = rng.uniform(5, reach + 80) + speed * t - ego_s
        yaw = np.full(frames, 0.0 if speed > 0 else np.pi)
        actors.append(Actor("pedestrian", actor_size("pedestrian", rng), person_colour(rng), np.full(frames, x0),
                            z, yaw, np.zeros(frames, bool)))
    return actors


def _props(rng, road: Road, length: float) -> list[Prop]:
    """Roadside objects of the road's setting along both sides, up to ``length`` metres ahead: buildings,
    shops, clutter and parked vehicles in the city, trees and houses in the suburbs, trees beyond the
    barriers of a highway.

    Nothing stands on a side road or within 6 m of a crossing.
    """
    props = [p for p in _roadside(rng, road, length)
             if road.crossing_z is None or abs(p.zw - road.crossing_z) > 6 + p.size[2] / 2]
    if road.crossing_z is not None and road.setting == "city":  # traffic lights before the crossing
        for kerb, side in ((road.kerb_left, -1.0), (road.kerb_right, 1.0)):
            props.append(Prop("light", kerb + side * 0.6, road.crossing_z - 7.0, (0.35, 3.6, 0.3), (60, 190, 60)))
    return props


def _roadside(rng, road: Road, length: float) -> list[Prop]:
    props: list[Prop] = []
    for side, kerb in ((-1.0, road.kerb_left), (1.0, road.kerb_right)):
        props += ROADSIDE[road.setting](rng, road, side, kerb, length)
        if road.parking:
            props += _parked(rng, road, side, length)
    return props


def _building_colour(rng: np.random.Generator) -> tuple[float, float, float]:
    """Muted concrete / brick / render tones: a grey with a slight warm or cool cast (BGR)."""
    tone = np.array([[0.92, 0.97, 1.05], [0.75, 0.85, 1.1], [1.02, 1.0, 0.98]])[rng.integers(3)]
    return tuple(float(c) for c in np.clip(rng.uniform(80, 190) * (1 + rng.uniform(-0.1, 0.1, 3)) * tone, 0, 255))


def _poles(rng, side: float, x: float, length: float, pitch: tuple[float, float]) -> list[Prop]:
    props, zw = [], rng.uniform(-10, 10)
    while zw < length:  # street lights at a regular pitch
        props.append(Prop("pole", x, zw, (0.18, rng.uniform(6.5, 9.0), 0.18), (90, 90, 95)))
        zw += rng.uniform(*pitch)
    return props


def _trees(rng, side: float, x0: float, spread: float, length: float, gap: tuple[float, float]) -> list[Prop]:
    props, zw = [], rng.uniform(-20, 0)
    while zw < length:
        x = x0 + side * rng.uniform(0, spread)
        if rng.random() < 0.35:
            props.append(Prop("bush", x, zw, (rng.uniform(1.5, 3.5), rng.uniform(0.8, 1.8), rng.uniform(1.5, 3.5)),
                              (float(rng.uniform(35, 60)), float(rng.uniform(80, 120)), float(rng.uniform(50, 80)))))
        else:
            props.append(Prop("tree", x, zw, (0.35, rng.uniform(5, 12), 0.35),
                              (float(rng.uniform(30, 55)), float(rng.uniform(80, 130)), float(rng.uniform(40, 80)))))
        zw += rng.uniform(*gap)
    return props


def _city_side(rng, road: Road, side: float, kerb: float, length: float) -> list[Prop]:
    """Street lights, shop-lined blocks close to the pavement, signs, bins and the odd street tree."""
    props = _poles(rng, side, kerb + side * 0.5, length, (22, 32))
    zw = rng.uniform(-20, 0)
    while zw < length:
        w, h, l = rng.uniform(8, 14), rng.uniform(7, 30), rng.uniform(8, 22)
        props.append(Prop("building", kerb + side * (rng.uniform(3.2, 4.5) + w / 2), zw + l / 2, (w, h, l),
                          _building_colour(rng)))
        zw += l + (rng.uniform(0.2, 2) if rng.random() < 0.8 else rng.uniform(4, 9))
    for zs in rng.uniform(0, length, int(rng.integers(1, 5))):
        props.append(Prop("sign", kerb + side * 0.7, float(zs), (0.7, rng.uniform(2.4, 3.2), 0.1),
                          ((170, 110, 30), (40, 40, 190), (230, 230, 230))[int(rng.integers(3))]))
    for zs in rng.uniform(0, length, int(rng.poisson(length / 25))):  # bins, kiosks, bollards
        props.append(Prop("box", kerb + side * rng.uniform(0.8, 2.6), float(zs),
                          (rng.uniform(0.4, 1.2), rng.uniform(0.6, 1.4), rng.uniform(0.4, 1.2)),
                          tuple(float(c) for c in rng.uniform(30, 140, 3))))
    if rng.random() < 0.5:
        props += _trees(rng, side, kerb + side * 1.5, 0.5, length, (12, 30))
    return props


def _suburb_side(rng, road: Road, side: float, kerb: float, length: float) -> list[Prop]:
    """Street lights, trees and bushes, a house now and then set back from the road, signs."""
    props = _poles(rng, side, kerb + side * 0.8, length, (28, 40)) + _trees(rng, side, kerb + side * 3, 12, length,
                                                                          (5, 14))
    zw = rng.uniform(0, 40)
    while zw < length:
        w, h, l = rng.uniform(7, 11), rng.uniform(4.5, 8), rng.uniform(8, 12)
        x = kerb + side * (rng.uniform(10, 22) + w / 2)
        props.append(Prop("building", x, zw, (w, h, l), _building_colour(rng)))
        zw += rng.uniform(25, 70)
    for zs in rng.uniform(0, length, int(rng.integers(0, 3))):
        props.append(Prop("sign", kerb + side * 1.2, float(zs), (0.9, 2.6, 0.1), (170, 110, 30)))
    return props


def _highway_side(rng, road: Road, side: float, kerb: float, length: float) -> list[Prop]:
    """Sparse lights beyond the barrier, trees and bushes well back, a big sign or two."""
    props = _poles(rng, side, kerb + side * 2.2, length, (45, 70)) if rng.random() < 0.5 else []
    props += _trees(rng, side, kerb + side * 8, 25, length, (6, 20))
    for zs in rng.uniform(0, length, int(rng.integers(0, 2))):
        props.append(Prop("sign", kerb + side * 2.5, float(zs), (2.4, 4.0, 0.1), (60, 110, 30)))
    return props


ROADSIDE = {"city": _city_side, "suburb": _suburb_side, "highway": _highway_side}


def _parked(rng, road: Road, side: float, length: float) -> list[Prop]:
    """Cars, vans and scooters parked nose to tail in the parking strip, with gaps."""
    x = (road.right_x if side > 0 else road.left_x) + side * PARKING_WIDTH / 2
    yaw = np.pi if side < 0 and road.oncoming else 0.0
    props, zw = [], rng.uniform(-5, 5)
    while zw < min(length, 160.0):
        u = rng.random()
        kind = "scooter" if u < 0.15 else "truck" if u < 0.2 else "car"
        w, h, l = actor_size(kind, rng) if kind != "truck" else (1.9, rng.uniform(1.9, 2.4), rng.uniform(4.8, 5.6))
        offset = side * rng.uniform(-0.15, 0.25) if kind != "scooter" else side * 0.6
        props.append(Prop(kind, x + offset, zw + l / 2, (w, h, l), vehicle_colour(rng), float(yaw)))
        zw += l + (rng.uniform(0.6, 2.5) if rng.random() < 0.75 else rng.uniform(6, 18))
    return props


def _shake(frames: int, fps: int, v: np.ndarray, toa: int, accident: bool, amount: float,
           rng: np.random.Generator, with_cruise: bool = False) -> tuple[np.ndarray, np.ndarray | None]:
    """(T, 2) camera offsets (px at 792 wide): road vibration growing with speed, plus a crash jolt; and
    with ``with_cruise`` the vibration at a constant ``v[0]`` (what a braking clip would have had), else None."""
    t = np.arange(frames) / fps
    pattern = np.stack([0.6 * np.sin(2 * np.pi * rng.uniform(0.3, 0.7) * t + rng.uniform(0, 6)),
                        np.sin(2 * np.pi * rng.uniform(1.2, 2.2) * t + rng.uniform(0, 6))
                        + 0.5 * np.sin(2 * np.pi * rng.uniform(3, 5) * t)], axis=1)
    vib = pattern * (v[:, None] / 12.0)
    cruise = pattern * (np.full(frames, v[0])[:, None] / 12.0) * amount if with_cruise else None
    if accident:
        tau = np.clip(t - toa / fps, 0, None)
        jolt = np.exp(-tau / 0.3) * (tau > 0)
        vib += np.stack([9 * np.sin(2 * np.pi * 6 * tau), 16 * np.cos(2 * np.pi * 8 * tau)], axis=1) * jolt[:, None]
    return vib * amount, cruise


def _dive(v: np.ndarray, fps: int) -> np.ndarray:
    """(T, 2) camera offsets (px at 792 wide) of the nose dipping under braking and rising back after."""
    decel = np.clip(-np.gradient(v) * fps, 0.0, None)  # m/s^2
    pitch = np.zeros_like(decel)
    keep = np.exp(-1.0 / (0.2 * fps))  # the suspension's lag
    for i in range(1, len(decel)):
        pitch[i] = keep * pitch[i - 1] + (1 - keep) * decel[i]
    return np.stack([np.zeros_like(pitch), -1.2 * pitch], axis=1)


def build_world(scenario: str, label: int, near_miss: bool, frames: int, fps: int, weather: str, light: str,
                density: float, shake: float, rng: np.random.Generator, setting: str = "mix",
                stop: tuple[float, float] | None = None) -> ClipWorld:
    """Simulate one clip: road, ego motion, hazard (accident, near miss or harmless), traffic and props.

    ``setting`` is city, suburb, highway, mix or weights (drawn among those that host the scenario).
    ``stop`` (start in seconds, deceleration in m/s^2; a clip without a hazard only) brakes the ego car
    (to a standstill if the clip lasts), as in a queue: the hazard, which never manoeuvres, and the
    same-direction traffic keep their distance, the road and everything fixed to it slow to a halt, and
    the camera dips as the nose does."""
    accident = label == 1
    if stop is not None and (accident or near_miss):
        raise ValueError("only a clip without a hazard brakes to a stop")
    setting = draw_setting(scenario, setting, rng)
    if scenario not in SETTING_SCENARIOS[setting]:
        raise ValueError(f"a {setting} has no {scenario} scenario")
    timing = sample_timing(frames, fps, rng, dangerous=accident or near_miss, accident=accident)
    ego_s, ego_v = _ego_motion(frames, fps, timing.toa, accident, rng, EGO_SPEED[setting], stop)
    # the road, its props and walkers are laid out along the cruise, so that a stop leaves the clip the same
    reach = ego_s if stop is None else _distance(np.full(frames, ego_v[0]), fps)
    road = make_road(scenario, rng, float(reach[timing.toa]), setting)
    path = HAZARDS[scenario](rng, road, timing, ego_s, ego_v, fps)
    f, closest, abort_s = progress_curve(frames, timing, fps, rng, path.retreat, path.clear_progress())
    colour = person_colour(rng) if path.kind in ("pedestrian", "bike") else vehicle_colour(rng)
    hazard = _hazard_actor(path, f, timing, ego_v, fps, rng, colour)
    traffic = (_lane_traffic(rng, road, ego_v, fps, density, hazard)
               + _walkers(rng, road, ego_s, fps, density, float(reach[-1])))
    props = _props(rng, road, float(reach[-1]) + 145.0)
    camera_shake, cruise_shake = _shake(frames, fps, ego_v, timing.toa, accident, shake, rng, stop is not None)
    braking = (None, None, None) if stop is None else (shake * _dive(ego_v, fps), reach, cruise_shake)
    return ClipWorld(scenario, label, near_miss, timing.onset, timing.toa if accident else -1, closest,
                     distinct_frame(timing, abort_s), fps,
                     road, ego_s, ego_v, (hazard, *traffic), 0, tuple(props), weather, light, camera_shake, *braking)
