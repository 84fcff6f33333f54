"""Contact sheet of the generator: 4x4 frames across scenarios, weather and light (``docs/synth_contact_sheet.jpg``).

Run ``python -m drivex.synth.contact_sheet [OUT.jpg]``. The hazard box (red) and the gaze point (green)
are drawn on the tiles of the bottom two rows.
"""

from __future__ import annotations

import sys
from pathlib import Path

import cv2
import numpy as np

from drivex.synth.camera import actor_boxes, draw_camera
from drivex.synth.gaze import simulate_scanpath
from drivex.synth.render import Renderer, camera_offsets
from drivex.synth.world import build_world

# (scenario, label, near miss, weather, light, which moment: "before" onset, "during", "after" contact, scene)
TILES = [
    ("rear_end", 1, False, "clear", "day", "during", "highway"),
    ("cut_in", 1, False, "rain", "day", "during", "city"),
    ("junction", 1, False, "clear", "dusk", "during", "city"),
    ("pedestrian", 1, False, "fog", "day", "during", "suburb"),
    ("oncoming", 1, False, "clear", "night", "during", "suburb"),
    ("rear_end", 0, True, "snow", "day", "during", "city"),
    ("cut_in", 0, True, "clear", "night", "during", "highway"),
    ("pedestrian", 0, False, "rain", "dusk", "before", "city"),
    ("junction", 1, False, "snow", "night", "after", "suburb"),
    ("rear_end", 1, False, "rain", "dusk", "after", "city"),
    ("pedestrian", 1, False, "clear", "day", "after", "city"),
    ("oncoming", 1, False, "fog", "dusk", "after", "suburb"),
    ("cut_in", 1, False, "clear", "dusk", "during", "highway"),
    ("junction", 0, True, "clear", "day", "during", "city"),
    ("oncoming", 0, True, "rain", "night", "during", "city"),
    ("pedestrian", 1, False, "clear", "day", "during", "city"),
]


def _moment(world, when: str) -> int:
    toa = world.toa if world.toa >= 0 else (world.closest or world.frames - 40)
    onset = world.onset if world.onset is not None else world.frames // 2
    return {"before": max(onset - 10, 0), "during": min(toa - 8, world.frames - 1),
            "after": min(toa + 6, world.frames - 1)}[when]


def tile(index: int, spec: tuple, size: tuple[int, int] = (792, 330), overlay: bool = False,
         caption: bool = True, seed: int = 7) -> np.ndarray:
    """One frame for a tile spec, as ``drivex synth`` renders it (camera drawn, sensor at strength 1)."""
    scenario, label, near, weather, light, when, scene = spec
    rng = np.random.default_rng((seed, index))
    world = build_world(scenario, label, near, 150, 30, weather, light, 1.0, 1.0, rng, scene)
    camera = draw_camera(size, rng)
    t = _moment(world, when)
    img = Renderer(world, camera, rng, sensor=1.0).frame(t)
    if overlay:
        boxes = actor_boxes(world, camera)
        vanishing = np.array([camera.cx, camera.cy]) + camera_offsets(world, camera)
        gaze = simulate_scanpath(world, boxes, vanishing, size, rng)
        box = boxes[world.hazard, t]
        if not np.isnan(box[0]):
            cv2.rectangle(img, (int(box[0]), int(box[1])), (int(box[2]), int(box[3])), (0, 0, 255), 2)
        cv2.circle(img, tuple(int(v) for v in gaze.xy[t]), 9, (0, 255, 0), 2)
    if caption:
        text = (f"{scenario} {'accident' if label else 'near miss' if near else 'no hazard'} {weather}/{light} "
                f"{scene} t={t}")
        cv2.putText(img, text, (8, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (0, 0, 0), 3, cv2.LINE_AA)
        cv2.putText(img, text, (8, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (255, 255, 255), 1, cv2.LINE_AA)
    return img


def contact_sheet(out: Path, scale: float = 0.5) -> Path:
    """Write the 4x4 sheet (tiles scaled by ``scale``) to ``out``."""
    tiles = [tile(i, spec, overlay=i >= 8) for i, spec in enumerate(TILES)]
    small = [cv2.resize(t, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA) for t in tiles]
    sheet = np.vstack([np.hstack(small[r * 4:(r + 1) * 4]) for r in range(4)])
    out.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(out), sheet, [cv2.IMWRITE_JPEG_QUALITY, 90])
    return out


if __name__ == "__main__":
    contact_sheet(Path(sys.argv[1] if len(sys.argv) > 1 else "docs/synth_contact_sheet.jpg"))
