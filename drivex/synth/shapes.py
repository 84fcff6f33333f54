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


def car(w: float, h: float, l: float, colour) -> list[Part]:
    """Shadow, wheels, body, cabin with windows, tail and head lights."""
    lamp = dict(width=0.2 * w, length=0.06, y0=0.48 * h, y1=0.58 * h)
    return [
        Part(0, 0, w * 1.1, l * 1.04, 0.0, 0.02, DARK, "shadow"),
        Part(0, 0, w * 0.94, l * 0.8, 0.0, 0.36, DARK),
        Part(0, 0, w, l, 0.22, 0.62 * h, colour),
        Part(0, -0.06 * l, w * 0.86, l * 0.52, 0.62 * h, h, colour, "glass"),
        *(Part(s * 0.38 * w, -l / 2 - 0.03, style="tail", colour=TAIL, **lamp) for s in (-1, 1)),
        *(Part(s * 0.36 * w, l / 2 + 0.03, style="head", colour=HEAD, **lamp) for s in (-1, 1)),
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
    """Trunk and a round crown."""
    return [Part(0, 0, w, l, 0.0, 0.55 * h, (40.0, 60.0, 80.0)),
            Part(0, 0, 0.3 * h, 0.3 * h, 0.4 * h, h, colour, "crown")]


def building(w: float, h: float, l: float, colour) -> list[Part]:
    """A block with rows of windows."""
    return [Part(0, 0, w, l, 0.0, h, colour, "building")]


def sign(w: float, h: float, l: float, colour) -> list[Part]:
    """Post and board."""
    return [Part(0, 0, 0.08, 0.08, 0.0, h - 0.7, (120.0, 120.0, 125.0)), Part(0, 0, w, l, h - 0.9, h, colour)]


SHAPES = {"car": car, "truck": truck, "bike": bike, "pedestrian": pedestrian, "pole": pole, "tree": tree,
          "building": building, "sign": sign}
