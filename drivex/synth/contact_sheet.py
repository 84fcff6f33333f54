"""Contact sheet of the generator: 4x4 frames across scenarios, weather and light (``docs/synth_contact_sheet.jpg``).

Run ``python -m drivex.synth.contact_sheet [OUT.jpg]``. The hazard box (red) and the gaze point (green)
are drawn on the tiles of the bottom two rows.
"""

from __future__ import annotations

import sys
from pathlib import Path

import cv2
import numpy as np

from drivex.synth.camera import Camera, actor_boxes
from drivex.synth.gaze import simulate_scanpath
from drivex.synth.render import Renderer, camera_offsets
from drivex.synth.world import build_world

# (scenario, label, near miss, weather, light, which moment: "before" onset, "during", "after" contact)
TILES = [
    ("rear_end", 1, False, "clear", "day", "during"), ("cut_in", 1, False, "rain", "day", "during"),
    ("junction", 1, False, "clear", "dusk", "during"), ("pedestrian", 1, False, "fog", "day", "during"),
    ("oncoming", 1, False, "clear", "night", "during"), ("rear_end", 0, True, "snow", "day", "during"),
    ("cut_in", 0, True, "clear", "night", "during"), ("pedestrian", 0, False, "rain", "dusk", "before"),
    ("junction", 1, False, "snow", "night", "after"), ("rear_end", 1, False, "rain", "dusk", "after"),
    ("pedestrian", 1, False, "clear", "day", "after"), ("oncoming", 1, False, "fog", "dusk", "after"),
    ("cut_in", 1, False, "clear", "dusk", "during"), ("junction", 0, True, "clear", "day", "during"),
    ("oncoming", 0, True, "rain", "night", "during"), ("pedestrian", 1, False, "snow", "dusk", "during"),
]


def _moment(world, when: str) -> int:
    toa = world.toa if world.toa >= 0 else (world.closest or world.frames - 40)
    onset = world.onset if world.onset is not None else world.frames // 2
    return {"before": max(onset - 10, 0), "during": min(toa - 8, world.frames - 1),
            "after": min(toa + 6, world.frames - 1)}[when]


def tile(index: int, spec: tuple, size: tuple[int, int] = (792, 330), overlay: bool = False) -> np.ndarray:
    """One annotated frame for a tile spec."""
    scenario, label, near, weather, light, when = spec
    rng = np.random.default_rng((7, index))
    world = build_world(scenario, label, near, 150, 30, weather, light, 1.0, 1.0, rng)
    camera = Camera(*size)
    t = _moment(world, when)
    img = Renderer(world, camera, rng).frame(t)
    if overlay:
        boxes = actor_boxes(world, camera)
        vanishing = np.array([camera.cx, camera.cy]) + camera_offsets(world, camera)
        gaze = simulate_scanpath(world, boxes, vanishing, size, rng)
        box = boxes[world.hazard, t]
        if not np.isnan(box[0]):
            cv2.rectangle(img, (int(box[0]), int(box[1])), (int(box[2]), int(box[3])), (0, 0, 255), 2)
        cv2.circle(img, tuple(int(v) for v in gaze.xy[t]), 9, (0, 255, 0), 2)
    caption = f"{scenario} {'accident' if label else 'near miss' if near else 'no hazard'} {weather}/{light} t={t}"
    cv2.putText(img, caption, (8, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (0, 0, 0), 3, cv2.LINE_AA)
    cv2.putText(img, caption, (8, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (255, 255, 255), 1, cv2.LINE_AA)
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
