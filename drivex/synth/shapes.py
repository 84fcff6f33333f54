"""What road users and roadside objects are made of: lists of boxes ("parts") in object coordinates.

A part is a box given by its centre offset (dx, dz) in the object's frame, its size, its vertical
extent and a drawing style. Styles are resolved by the renderer through a dict.
"""

from __future__ import annotations

from dataclasses import dataclass

DARK = (28.0, 28.0, 30.0)
GLASS = (70.0, 55.0, 45.0)
SKIN = (120.0, 150.0, 200.0)
TAIL = (30.0, 30.0, 200.0)
HEAD = (200.0, 235.0, 250.0)


@dataclass(frozen=True)
class Part:
    """One box of an object."""

    dx: float
    """Lateral offset of the box centre in the object frame (m)."""
    dz: float
    """Forward offset of the box centre in the object frame (m)."""
    width: float
    """Size across (m)."""
    length: float
    """Size along the object's heading (m)."""
    y0: float
    """Bottom height (m)."""
    y1: float
    """Top height (m)."""
    colour: tuple[float, float, float]
    """BGR base colour."""
    style: str = "solid"
    """solid, glass (solid with window insets), tail, head (lamps), shadow, crown (tree top), building."""


PLATE = (215.0, 215.0, 220.0)
RIDER = (45.0, 42.0, 48.0)


def car(w: float, h: float, l: float, colour) -> list[Part]:
    """Shadow, wheels, body, bumpers, cabin with windows, number plates, tail and head lights."""
    lamp = dict(width=0.2 * w, length=0.06, y0=0.48 * h, y1=0.58 * h)
    return [
        Part(0, 0, w * 1.1, l * 1.04, 0.0, 0.02, DARK, "shadow"),
        Part(0, 0, w * 0.94, l * 0.8, 0.0, 0.36, DARK),
        Part(0, 0, w, l, 0.22, 0.62 * h, colour),
        Part(0, 0, w * 0.98, l + 0.04, 0.2, 0.32, (40.0, 40.0, 42.0)),  # bumpers
        *(Part(0, s * (l / 2 + 0.05), 0.34 * w, 0.03, 0.3 * h, 0.38 * h, PLATE) for s in (-1, 1)),
        Part(0, -0.06 * l, w * 0.86, l * 0.52, 0.62 * h, h, colour, "glass"),
        *(Part(s * 0.38 * w, -l / 2 - 0.03, style="tail", colour=TAIL, **lamp) for s in (-1, 1)),
        *(Part(s * 0.36 * w, l / 2 + 0.03, style="head", colour=HEAD, **lamp) for s in (-1, 1)),
    ]


def parked_car(w: float, h: float, l: float, colour) -> list[Part]:
    """A parked car: body down to the road (wheels hidden by the cars in front and behind), cabin; no
    lamps or plates (off, and too many small parts for rows of them)."""
    return [
        Part(0, 0, w * 1.1, l * 1.04, 0.0, 0.02, DARK, "shadow"),
        Part(0, 0, w, l, 0.12, 0.62 * h, colour),
        Part(0, -0.06 * l, w * 0.86, l * 0.52, 0.62 * h, h, colour, "glass"),
    ]


def truck(w: float, h: float, l: float, colour) -> list[Part]:
    """Shadow, wheels, cab with windscreen at the front, tall cargo box behind, lamps."""
    cab = 0.22 * l
    lamp = dict(width=0.14 * w, length=0.06, y0=0.5, y1=0.75)
    return [
        Part(0, 0, w * 1.1, l * 1.03, 0.0, 0.02, DARK, "shadow"),
        Part(0, 0, w * 0.94, l * 0.9, 0.0, 0.7, DARK),
        Part(0, l / 2 - cab / 2, w, cab, 0.45, 0.8 * h, colour, "glass"),
        Part(0, -cab / 2, w, l - cab - 0.2, 0.55, h, (200.0, 200.0, 205.0)),
        *(Part(s * 0.4 * w, -l / 2 - 0.03, style="tail", colour=TAIL, **lamp) for s in (-1, 1)),
        *(Part(s * 0.38 * w, l / 2 + 0.03, style="head", colour=HEAD, **lamp) for s in (-1, 1)),
    ]


def bike(w: float, h: float, l: float, colour) -> list[Part]:
    """Two-wheeler: wheels, rider's legs, torso and head (helmet), one tail lamp."""
    return [
        Part(0, 0, w * 1.2, l, 0.0, 0.02, DARK, "shadow"),
        Part(0, 0, 0.14, l, 0.0, 0.65, DARK),
        Part(0, -0.05, w * 0.7, 0.5, 0.55, 0.95, (50.0, 50.0, 60.0)),
        Part(0, -0.1, w, 0.38, 0.95, h - 0.28, colour),
        Part(0, -0.08, 0.28, 0.28, h - 0.3, h, (40.0, 40.0, 45.0)),
        Part(0, -l / 2 - 0.03, 0.12, 0.05, 0.7, 0.8, TAIL, "tail"),
        Part(0, l / 2 + 0.03, 0.14, 0.05, 0.7, 0.82, HEAD, "head"),
    ]


def scooter(w: float, h: float, l: float, colour) -> list[Part]:
    """Step-through scooter: small wheels, a body shell with leg shield, seated rider with a helmet."""
    return [
        Part(0, 0, w * 1.2, l, 0.0, 0.02, DARK, "shadow"),
        Part(0, 0, 0.12, l * 0.9, 0.0, 0.4, DARK),
        Part(0, -0.15 * l, w * 0.65, 0.45 * l, 0.3, 0.72, colour),
        Part(0, 0.3 * l, w * 0.55, 0.12, 0.3, 1.0, colour),  # leg shield and steering column
        Part(0, -0.1 * l, w * 0.8, 0.34, 0.72, h - 0.3, RIDER),
        Part(0, -0.05 * l, 0.27, 0.28, h - 0.3, h, colour),  # helmet
        Part(0, -l / 2 - 0.03, 0.12, 0.05, 0.62, 0.72, TAIL, "tail"),
        Part(0, l / 2 + 0.03, 0.14, 0.05, 0.85, 0.97, HEAD, "head"),
    ]


def motorcycle(w: float, h: float, l: float, colour) -> list[Part]:
    """Motorcycle: big wheels, tank and engine, rider leaning forward, helmet, lamps."""
    return [
        Part(0, 0, w * 1.2, l, 0.0, 0.02, DARK, "shadow"),
        Part(0, 0, 0.16, l * 0.95, 0.0, 0.62, DARK),
        Part(0, 0.05 * l, w * 0.55, 0.5 * l, 0.35, 0.8, (60.0, 60.0, 65.0)),  # engine
        Part(0, 0.12 * l, w * 0.6, 0.3 * l, 0.75, 1.0, colour),  # tank
        Part(0, -0.12 * l, w * 0.85, 0.4, 0.85, h - 0.3, RIDER),
        Part(0, -0.02 * l, 0.28, 0.3, h - 0.32, h, colour),
        Part(0, -l / 2 - 0.03, 0.14, 0.05, 0.75, 0.85, TAIL, "tail"),
        Part(0, l / 2 + 0.03, 0.18, 0.05, 0.85, 1.0, HEAD, "head"),
    ]


def pedestrian(w: float, h: float, l: float, colour) -> list[Part]:
    """Legs, torso in the clothing colour, head."""
    return [
        Part(0, 0, w * 1.4, l * 2.0, 0.0, 0.02, DARK, "shadow"),
        Part(0, 0, w * 0.7, l * 0.8, 0.0, 0.48 * h, (60.0, 45.0, 40.0)),
        Part(0, 0, w, l, 0.48 * h, 0.86 * h, colour),
        Part(0, 0, 0.2, 0.22, 0.86 * h, h, SKIN),
    ]


def pole(w: float, h: float, l: float, colour) -> list[Part]:
    """Street light: mast and lamp head."""
    return [Part(0, 0, w, l, 0.0, h, colour), Part(0, 0, 0.5, 0.3, h - 0.2, h, (200.0, 230.0, 240.0), "lamp")]


def tree(w: float, h: float, l: float, colour) -> list[Part]:
    """Trunk and a crown of overlapping leaf clumps."""
    return [Part(0, 0, w, l, 0.0, 0.55 * h, (40.0, 60.0, 80.0)),
            Part(0, 0, 0.3 * h, 0.3 * h, 0.4 * h, h, colour, "crown")]


def bush(w: float, h: float, l: float, colour) -> list[Part]:
    """A low clump of leaves."""
    return [Part(0, 0, w, l, 0.0, h, colour, "crown")]


def building(w: float, h: float, l: float, colour) -> list[Part]:
    """A block with a shop front at street level and, above it, windows on every storey: a grid of
    windows or ribbon windows (one band per storey), chosen by the block's height."""
    shop = tuple(float(c) * 0.55 for c in colour)
    facade = ("building", "ribbon")[int(h * 7) % 2]
    return [Part(0, 0, w, l, 3.2, h, colour, facade), Part(0, 0, w * 0.995, l * 0.995, 0.0, 3.2, shop, "shop")]


def box(w: float, h: float, l: float, colour) -> list[Part]:
    """Street clutter: a bin, kiosk or bollard."""
    return [Part(0, 0, w, l, 0.0, h, colour)]


def light(w: float, h: float, l: float, colour) -> list[Part]:
    """Traffic light: post, housing, one lamp lit (``colour``)."""
    return [Part(0, 0, 0.12, 0.12, 0.0, h - 0.9, (70.0, 70.0, 72.0)),
            Part(0, 0, w, l, h - 1.0, h, (25.0, 25.0, 28.0)),
            Part(0, -l / 2 - 0.02, 0.2, 0.04, h - 0.95, h - 0.75, colour, "lamp")]


def sign(w: float, h: float, l: float, colour) -> list[Part]:
    """Post and board."""
    return [Part(0, 0, 0.08, 0.08, 0.0, h - 0.7, (120.0, 120.0, 125.0)), Part(0, 0, w, l, h - 0.9, h, colour)]


SHAPES = {"car": car, "parked_car": parked_car, "truck": truck, "bike": bike, "scooter": scooter,
          "motorcycle": motorcycle,
          "pedestrian": pedestrian, "pole": pole, "tree": tree, "bush": bush, "building": building, "sign": sign,
          "box": box, "light": light}
