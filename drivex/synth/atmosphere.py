"""Light and weather: sky and ground colours, fog, ambient light and the ego headlights.

Everything is a colour transform applied per drawn face (or once to the pre-rendered background), so
fog and night cost nothing per pixel at render time.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Atmosphere:
    """Colours (BGR, 0-255) and light of one clip."""

    sky_top: tuple[float, float, float]
    """Sky colour at the top of the image."""
    sky_horizon: tuple[float, float, float]
    """Sky colour at the horizon."""
    road: tuple[float, float, float]
    """Asphalt colour."""
    verge: tuple[float, float, float]
    """Grass / field colour beyond the pavement."""
    pavement: tuple[float, float, float]
    """Pavement colour."""
    fog: tuple[float, float, float]
    """Colour things fade to with distance."""
    visibility: float
    """Distance (m) over which the fog reaches 63 %."""
    ambient: float
    """Scale of all lit colours (1 = day)."""
    headlights: bool
    """The ego car's headlights light the road (night)."""
    precipitation: str | None
    """"rain", "snow" or None."""

    def light(self, x: np.ndarray, z: np.ndarray) -> np.ndarray:
        """Illumination factor at positions (...): ambient, plus the ego headlight beam at night."""
        if not self.headlights:
            return np.full(np.shape(z), self.ambient)
        zc = np.maximum(z, 0.5)
        beam = np.exp(-zc / 35.0) * np.exp(-(np.asarray(x) / (0.3 * zc + 1.5)) ** 2)
        return self.ambient + 1.1 * beam

    def haze(self, z: np.ndarray) -> np.ndarray:
        """Fog weight in [0, 1] at distance z."""
        return 1.0 - np.exp(-np.maximum(z, 0.0) / self.visibility)

    def tint(self, colour: np.ndarray, x: np.ndarray, z: np.ndarray, emissive: bool = False) -> np.ndarray:
        """(..., 3) base colours at positions (...) -> lit, fogged colours (..., 3)."""
        lit = colour if emissive else colour * self.light(x, z)[..., None]
        a = self.haze(z)[..., None]
        return np.clip(lit * (1 - a) + np.asarray(self.fog) * a, 0, 255)


_LIGHTS: dict[str, dict] = {
    "day": dict(sky_top=(225, 170, 110), sky_horizon=(240, 222, 200), ambient=1.0, headlights=False),
    "dusk": dict(sky_top=(120, 70, 70), sky_horizon=(110, 160, 235), ambient=0.6, headlights=False),
    "night": dict(sky_top=(22, 12, 8), sky_horizon=(55, 40, 35), ambient=0.16, headlights=True),
}
_WEATHERS: dict[str, dict] = {
    "clear": dict(visibility=700.0, grey=0.0, road=(95, 95, 98), verge=(60, 120, 95), precipitation=None),
    "rain": dict(visibility=160.0, grey=0.6, road=(70, 70, 72), verge=(55, 95, 80), precipitation="rain"),
    "fog": dict(visibility=45.0, grey=0.8, road=(100, 100, 102), verge=(90, 115, 105), precipitation=None),
    "snow": dict(visibility=120.0, grey=0.7, road=(135, 132, 130), verge=(225, 225, 228), precipitation="snow"),
}


def make_atmosphere(weather: str, light: str, rng: np.random.Generator) -> Atmosphere:
    """Combine a light and a weather preset, with a little random variation."""
    lp, wp = _LIGHTS[light], _WEATHERS[weather]
    grey = wp["grey"]
    overcast = np.array([150.0, 150.0, 152.0]) * (0.3 if light == "night" else 1.0)

    def cloudy(c):
        return tuple(float(v) for v in (1 - grey) * np.asarray(c) + grey * overcast)

    top, horizon = cloudy(lp["sky_top"]), cloudy(lp["sky_horizon"])
    dim = lp["ambient"] * (0.85 if weather in ("rain", "fog") else 1.0)
    fog = tuple(float(v) for v in np.asarray(horizon) * (0.9 if light == "night" else 1.0))
    vary = rng.uniform(0.9, 1.1)
    return Atmosphere(top, horizon, tuple(float(v) * vary for v in wp["road"]), wp["verge"],
                      (150.0, 150.0, 155.0) if weather != "snow" else (215.0, 215.0, 218.0), fog,
                      float(wp["visibility"] * rng.uniform(0.8, 1.25)), float(dim), lp["headlights"],
                      wp["precipitation"])
