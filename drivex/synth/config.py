"""Configuration of the synthetic dashcam benchmark and the scenario-category table.

The category ids are the ``<acc>`` folder names of the DADA layout (SPEC §1.1). DADA-2000 numbers its
61 categories by who hits whom; drivex keeps the five it can simulate and numbers them 1..5:

====  ===============  =========================================================
acc   scenario         the hazard's dangerous manoeuvre
====  ===============  =========================================================
1     rear_end         the lead vehicle in the ego lane brakes hard
2     cut_in           a vehicle in the next lane swerves into the ego lane
3     junction         a vehicle waiting at a side road crosses in front of ego
4     pedestrian       a pedestrian or cyclist steps off the kerb and crosses
5     oncoming         an oncoming vehicle drifts over the centre line
====  ===============  =========================================================
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from drivex.errors import DrivexError
from drivex.synth.world import SETTING_SCENARIOS, SETTINGS, setting_weights

# <acc> folder id -> scenario name (the table above).
SCENARIOS: dict[int, str] = {1: "rear_end", 2: "cut_in", 3: "junction", 4: "pedestrian", 5: "oncoming"}
SCENARIO_IDS: dict[str, int] = {name: acc for acc, name in SCENARIOS.items()}

WEATHERS = ("clear", "rain", "fog", "snow")
SCENES = SETTINGS
"""Street settings (:data:`drivex.synth.world.SETTINGS`); "mix" draws one per clip among those that host
the clip's scenario (a highway hosts only rear-end and cut-in)."""
LIGHTS = ("day", "dusk", "night")
# Probabilities used by "mix": mostly clear daylight, as in real dashcam collections.
WEATHER_MIX = {"clear": 0.45, "rain": 0.2, "fog": 0.15, "snow": 0.2}
LIGHT_MIX = {"day": 0.55, "dusk": 0.2, "night": 0.25}
SPLITS = ("training", "validation", "testing")
#: The most clips one benchmark may hold (a typing slip of a few zeros is refused rather than planned).
MAX_CLIPS = 1_000_000
GROUNDS = ("static", "moving")


@dataclass(frozen=True)
class SynthConfig:
    """Everything that decides the generated benchmark; equal configs give byte-identical output."""

    clips: int = 60
    """Number of clips over all splits."""
    seconds: float = 5.0
    """Length of each clip in seconds (at least 3, so that an accident fits 2 s in and 0.5 s before the end)."""
    fps: int = 30
    """Video frame rate."""
    width: int = 792
    """Frame width in pixels (DADA-2000-small: 792)."""
    height: int = 330
    """Frame height in pixels (DADA-2000-small: 330)."""
    splits: tuple[float, float, float] = (0.7, 0.1, 0.2)
    """Shares of training, validation and testing clips (normalised to sum 1)."""
    seed: int = 0
    """Master seed; clip i draws everything from ``numpy.random.default_rng((seed, i))``."""
    weather: str = "mix"
    """One of clear, rain, fog, snow, or mix (drawn per clip)."""
    light: str = "mix"
    """One of day, dusk, night, or mix (drawn per clip)."""
    density: float = 1.0
    """Multiplier of the background traffic (0 = only the hazard actor)."""
    passing: float = 0.0
    """Vehicles per same-direction side lane and clip that overtake the ego car or that it overtakes
    (:func:`drivex.synth.world.passing_traffic`); 0 = none, the world every benchmark so far was made with.
    Drawn from their own random stream, so the rest of each clip is the one ``passing=0`` gives, less any
    background vehicle a passer would drive through."""
    shake: float = 1.0
    """Multiplier of the camera shake (0 = a perfectly steady camera; the crash jolt scales too)."""
    accident_ratio: float = 0.5
    """Share of accident (label 1) clips in each split."""
    near_miss_ratio: float = 0.75
    """Share of non-accident clips whose hazard starts the manoeuvre and then aborts (a near miss)."""
    full_fixations: bool = False
    """Write a fixation on every frame; by default only in DADA's sparse window around the hazard."""
    scene: str = "mix"
    """One of city, suburb, highway, mix (drawn per clip among the settings that host its scenario), or
    weights such as "highway=3,city=1" for a mix of other shares (:func:`drivex.synth.world.setting_weights`)."""
    ground: str = "static"
    """How the ground's grain behaves: ``static`` (fixed in the image, as every benchmark before it: only the
    road's marks flow past) or ``moving`` (a texture fixed to the ground also streams towards the camera,
    as real asphalt and grass do; drawn from its own random stream, so the clip is otherwise the same)."""
    shade: float = 0.0
    """Shadows cast across the road and changes of its surface, about this many per 100 m of road
    (:meth:`drivex.synth.render.Renderer._shades`); 0 = none, as every benchmark before it. Drawn from their
    own random stream, so the clip is otherwise the same."""
    sensor: float = 1.0
    """Strength of the lens and sensor effects: blur, noise, exposure drift, JPEG quality, sun glare
    (0 = an ideal camera)."""
    stops: float = 0.0
    """Share of the clips without a hazard (plain drives) in which the ego car brakes hard, as in a queue
    (3-6 m/s^2 from 0.5 s in, and at the latest 3 s before the end where the clip is long enough: often to
    a standstill in town, slowing hard on a highway), with the traffic ahead: a stop that is not a crash,
    which no clip held before (only crashes stopped). Drawn from its own random stream, and the road, props
    and walkers are laid out along the cruise, so a braking clip is otherwise the one without (the same
    picture until the braking begins); 0 = none."""
    backgrounds: tuple[str, ...] = ()
    """Real videos to cut every clip from (:mod:`drivex.synth.backdrop`): only the hazard is drawn, over a
    window of one of them; empty = the fully synthetic world."""
    horizon: float | None = None
    """The horizon row of every clip's camera as a share of the picture's height (with ``backgrounds``: the
    footage's, so that the hazard stands on its road; 0.5 when not given); None draws it per clip."""
    hfov: float | None = None
    """The horizontal field of view of every clip's camera in degrees (with ``backgrounds``: the footage's
    lens, which sets the hazard's size and how fast it looms); None draws it per clip."""
    vary_camera: bool = True
    """Draw each clip's dashcam field of view, mount height, pitch and bonnet from real dashcam ranges;
    False keeps one fixed camera (64 degrees, 1.35 m)."""

    def __post_init__(self) -> None:
        checks = {
            f"clips must be between 1 and {MAX_CLIPS}": 1 <= self.clips <= MAX_CLIPS,
            "seconds must be >= 3 (accidents happen >= 2 s in and >= 0.5 s before the end)": self.seconds >= 3,
            "seconds must be at most 600": self.seconds <= 600,
            "fps must be between 5 and 120": 5 <= self.fps <= 120,
            "size must be at least 64x32": self.width >= 64 and self.height >= 32,
            "size must be at most 4096x2160": self.width <= 4096 and self.height <= 2160,
            "splits must be 3 finite non-negative shares, not all 0":
                len(self.splits) == 3 and all(math.isfinite(v) and v >= 0 for v in self.splits)
                and max(self.splits) > 0,
            f"weather must be one of {', '.join(WEATHERS)}, mix": self.weather in (*WEATHERS, "mix"),
            f"light must be one of {', '.join(LIGHTS)}, mix": self.light in (*LIGHTS, "mix"),
            "density must be between 0 and 20": 0 <= self.density <= 20,
            "passing must be between 0 and 10": 0 <= self.passing <= 10,
            "shade must be between 0 and 10": 0 <= self.shade <= 10,
            "sensor must be between 0 and 2": 0 <= self.sensor <= 2,
            f"ground must be one of {', '.join(GROUNDS)}": self.ground in GROUNDS,
            "shake must be between 0 and 10": 0 <= self.shake <= 10,
            "accident-ratio must be in [0, 1]": 0 <= self.accident_ratio <= 1,
            "near-miss-ratio must be in [0, 1]": 0 <= self.near_miss_ratio <= 1,
            "horizon must be between 0.2 and 0.8": self.horizon is None or 0.2 <= self.horizon <= 0.8,
            "hfov must be between 20 and 150 degrees": self.hfov is None or 20 <= self.hfov <= 150,
            "stops must be in [0, 1]": 0 <= self.stops <= 1,
            "--passing, --ground moving and --shade draw what the footage of --backgrounds already holds":
                not self.backgrounds or (self.passing == 0 and self.ground == "static" and self.shade == 0),
        }
        failed = [msg for msg, ok in checks.items() if not ok]
        try:
            setting_weights(self.scene)
        except ValueError as err:
            failed.append(str(err))
        if failed:
            raise DrivexError("invalid synth configuration: " + "; ".join(failed))

    @property
    def scenarios(self) -> tuple[str, ...]:
        """Scenarios the chosen scene can host (all five unless its only setting is a highway)."""
        settings = [n for n, w in setting_weights(self.scene).items() if w > 0]
        return tuple(n for n in SCENARIOS.values() if any(n in SETTING_SCENARIOS[s] for s in settings))

    @property
    def frames(self) -> int:
        """Frames per clip."""
        return int(round(self.seconds * self.fps))
