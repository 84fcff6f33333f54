"""Contact sheet of the generator: 4x4 frames across scenarios, weather and light
(``docs/synth_contact_sheet.jpg``), and synthetic frames beside real dashcam frames (``docs/synth_vs_real.jpg``).

Run ``python -m drivex.synth.contact_sheet [OUT.jpg]``,
``python -m drivex.synth.contact_sheet --vs-real REAL_DIR [OUT.jpg]`` and, for a benchmark made with
``drivex synth --backgrounds``, ``python -m drivex.synth.contact_sheet --over-real BENCH [OUT.jpg]``
(``docs/synth_over_real.jpg``). The hazard box (red) and the gaze
point (green) are drawn on the tiles of the bottom two rows of the contact sheet.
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


# Synthetic scenes shown beside the real clips: daylight roads like theirs, then what they lack.
VS_REAL = [
    ("rear_end", 0, False, "clear", "day", "before", "highway"),
    ("cut_in", 1, False, "clear", "day", "during", "highway"),
    ("rear_end", 0, True, "clear", "day", "during", "suburb"),
    ("cut_in", 0, False, "clear", "day", "before", "highway"),
    ("junction", 1, False, "clear", "day", "during", "city"),
    ("pedestrian", 1, False, "rain", "dusk", "during", "city"),
]


def _label(img: np.ndarray, text: str) -> np.ndarray:
    cv2.putText(img, text, (6, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 3, cv2.LINE_AA)
    cv2.putText(img, text, (6, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 255), 1, cv2.LINE_AA)
    return img


def synth_vs_real(real_dir: Path, out: Path, size: tuple[int, int] = (480, 270)) -> Path:
    """Rows of (synthetic frame, real frame): the synthetic ones rendered at the real clips' 16:9."""
    from drivex.io.video import VideoReader

    videos = sorted(Path(real_dir).glob("*.mp4"))
    if not videos:
        raise FileNotFoundError(f"{real_dir}: no .mp4 clips")
    rows = []
    for i, spec in enumerate(VS_REAL):
        synth = _label(tile(100 + i, spec, size=size, caption=False),
                       f"synthetic: {spec[6]}, {spec[3]}/{spec[4]}")
        reader = VideoReader(videos[i % len(videos)], partial_ok=True)
        frame = next(iter(VideoReader(reader.path, start=min(30 + 20 * i, len(reader) - 1), partial_ok=True)))
        real = cv2.resize(cv2.cvtColor(frame.rgb, cv2.COLOR_RGB2BGR), size, interpolation=cv2.INTER_AREA)
        rows.append(np.hstack([synth, _label(real, f"real: {reader.path.name}"[:58])]))
    sheet = np.vstack(rows)
    out.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(out), sheet, [cv2.IMWRITE_JPEG_QUALITY, 88])
    return out


def over_real(bench: Path, out: Path, rows: int = 4, width: int = 396) -> Path:
    """Accident clips of a ``--backgrounds`` benchmark's testing split, one background each: a row of frames
    1 s and 0.4 s before contact and 0.3 s after it."""
    import json

    from drivex.io.video import read_frames

    clips = [(p, json.loads(p.read_text(encoding="utf-8")))
             for p in sorted((Path(bench) / "testing" / "annotations").rglob("*.json"))]
    clips = [(p, a) for p, a in clips if a["label"] == 1 and "background" in a]
    picked, videos = [], set()
    for _ in range(rows):  # one clip per background, taking the scenarios in turn
        scenarios = [a["scenario"] for _, a in picked]
        fresh = [c for c in clips if c[1]["background"]["video"] not in videos and c not in picked]
        if not fresh:
            break
        choice = min(fresh, key=lambda c: scenarios.count(c[1]["scenario"]))
        picked.append(choice)
        videos.add(choice[1]["background"]["video"])
    if not picked:
        raise FileNotFoundError(f"{bench}: no accident clip made with --backgrounds in its testing split")
    strips = []
    for ann_path, ann in picked[:rows]:
        fps, toa = ann["fps"], ann["toa_frame"]
        rgb = ann_path.parents[2] / "rgb_videos" / ann_path.parent.name / f"{ann_path.stem}.avi"
        moments = [(max(toa - fps, 0), "-1.0 s"), (max(toa - round(0.4 * fps), 0), "-0.4 s"),
                   (min(toa + round(0.3 * fps), len(ann["hazard_boxes"]) - 1), "+0.3 s")]
        frames = read_frames(rgb, [t for t, _ in moments])
        tiles = []
        for frame, (_, when) in zip(frames, moments, strict=True):
            img = cv2.cvtColor(frame.rgb, cv2.COLOR_RGB2BGR)
            img = cv2.resize(img, (width, round(img.shape[0] * width / img.shape[1])), interpolation=cv2.INTER_AREA)
            tiles.append(_label(img, f"{ann['scenario']} {when} | {ann['background']['video']}"[:52]))
        strips.append(np.hstack(tiles))
    sheet = np.vstack(strips)
    out.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(out), sheet, [cv2.IMWRITE_JPEG_QUALITY, 88])
    return out


if __name__ == "__main__":
    args = sys.argv[1:]
    if args[:1] in (["--over-real"], ["--vs-real"]) and len(args) < 2:
        what = "BENCH" if args[0] == "--over-real" else "REAL_DIR"
        sys.exit(f"usage: python -m drivex.synth.contact_sheet {args[0]} {what} [OUT.jpg]")
    if args[:1] == ["--over-real"]:
        over_real(Path(args[1]), Path(args[2] if len(args) > 2 else "docs/synth_over_real.jpg"))
    elif args[:1] == ["--vs-real"]:
        synth_vs_real(Path(args[1]), Path(args[2] if len(args) > 2 else "docs/synth_vs_real.jpg"))
    else:
        contact_sheet(Path(args[0] if args else "docs/synth_contact_sheet.jpg"))
