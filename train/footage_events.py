"""Benign footage with an event written into it: does a model alarm at a stop, a bump, a collision's signature?

    python train/footage_events.py CLIPS OUT [--events stop,bump,crash,jolt,loom] [--seed 0]
    drivex explain OUT/stop --out OUT_EXPLAINED/stop      # then read summary.json's max_score per clip

Each video of CLIPS (a file, or the videos in a folder and below it; a damaged end is cut at its last good
frame) is copied into ``OUT/<event>/<name>.avi`` (Motion-JPEG, the video's frame rate) with one event:

- ``stop``: the car brakes to a standstill: the playback rate falls from 1 to 0 over 4.5 s (6 m/s^2 from
  100 km/h) from 40 % into the clip (earlier where the clip is short), then the last frame holds for 1 s
  with sensor noise and a camera that is not quite still. A stop at a light, not a crash.
- ``bump``: a pothole: four frames 60 % in are shaken by 1.5 % of the width, and the drive goes on.
- ``crash``: a rear-end collision's signature made of the clip's own pixels: for 1.2 s before "contact"
  (60 % in) the picture looms about the road ahead (a zoom from 1x to 2.4x about the point half way
  across and 62 % down), then a jolt (6 % of the width, decaying over about three frames) and the stop
  (the last frame held for at least 1 s). It has no other vehicle of its own: what looms is whatever the
  camera saw ahead.
- ``jolt``: the crash's jolt and stop without the loom; ``loom``: the loom and stop without the jolt.

None of it is real crash footage; it tells what a model reads on a real camera's pixels: the ego car's
halt (``stop``, ``jolt``), a camera shake (``bump``), looming (``loom``). A model that alarms on ``stop``
reads the halt after a crash as the crash (docs/experiments.md, "Standing still reads as a crash").
"""

from __future__ import annotations

import argparse
import sys
import warnings
import zlib
from pathlib import Path

import cv2
import numpy as np

from drivex.errors import DrivexError
from drivex.explain.bulk import find_videos

EVENTS = ("stop", "bump", "crash", "jolt", "loom")
BRAKE_S, HOLD_S, LOOM_S = 4.5, 1.0, 1.2
LOOM_SCALE, LOOM_CENTRE = 2.4, (0.5, 0.62)
JOLT, JOLT_FRAMES, STILL = 0.06, 3.0, 0.002
BUMP, BUMP_FRAMES = 0.015, 4
SENSOR_NOISE = 2.0


def read_clip(path: Path) -> tuple[list[np.ndarray], float]:
    """The BGR frames that decode, and the frame rate."""
    from drivex.io.video import VideoReader

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # a damaged end: the frames before it are the clip
        reader = VideoReader(path, partial_ok=True)
        frames = [cv2.cvtColor(f.rgb, cv2.COLOR_RGB2BGR) for f in reader]
    return frames, reader.info.fps


def _warp(frame: np.ndarray, scale: float, centre: tuple[float, float], shift=(0.0, 0.0)) -> np.ndarray:
    (cx, cy), (dx, dy) = centre, shift
    m = np.float32([[scale, 0, cx - scale * cx + dx], [0, scale, cy - scale * cy + dy]])
    return cv2.warpAffine(frame, m, (frame.shape[1], frame.shape[0]), borderMode=cv2.BORDER_REFLECT)


def _held(frame: np.ndarray, n: int, shake: float, rng: np.random.Generator, decay: float | None = None,
          noise: float = 0.0) -> list[np.ndarray]:
    """``n`` copies of ``frame`` shifted by ``shake`` x the width (decaying with time constant ``decay``
    frames, on top of a camera that is never quite still), with Gaussian sensor noise."""
    w, h = frame.shape[1], frame.shape[0]
    out = []
    for k in range(n):
        amp = shake * (np.exp(-k / decay) if decay else 1.0)
        shift = (rng.normal(0, amp, 2) + rng.normal(0, STILL, 2)) * w
        f = _warp(frame, 1.0, (w / 2, h / 2), tuple(shift))
        if noise:
            f = np.clip(f + rng.normal(0, noise, f.shape), 0, 255).astype(np.uint8)
        out.append(f)
    return out


def with_event(frames: list[np.ndarray], fps: float, event: str, rng: np.random.Generator) -> list[np.ndarray]:
    """The clip's frames with ``event`` (one of :data:`EVENTS`) written in."""
    n, (h, w) = len(frames), frames[0].shape[:2]
    hold = max(1, round(HOLD_S * fps))
    if event == "stop":
        brake = round(BRAKE_S * fps)
        start = max(1, min(int(0.4 * n), n - brake // 2 - 1))  # braking consumes about brake / 2 frames
        out, pos = list(frames[:start]), float(start)
        for k in range(brake):
            pos += 1 - k / brake
            out.append(frames[min(int(pos), n - 1)])
        return out + _held(out[-1], hold, 0.0, rng, noise=SENSOR_NOISE)
    if event not in EVENTS:
        raise ValueError(f"unknown event {event!r} (of {', '.join(EVENTS)})")
    if event == "bump":
        at = int(0.6 * n)
        return [_held(f, 1, BUMP, rng)[0] if at <= t < at + BUMP_FRAMES else f for t, f in enumerate(frames)]
    loom = round(LOOM_S * fps)
    contact = min(n - 1, max(loom + 1, int(0.6 * n)))
    centre = (LOOM_CENTRE[0] * w, LOOM_CENTRE[1] * h)
    out = []
    for t in range(contact):
        u = (t - (contact - loom)) / loom
        grow = event in ("crash", "loom") and u >= 0
        out.append(_warp(frames[t], 1 + (LOOM_SCALE - 1) * u * u, centre) if grow else frames[t])
    after = max(hold, n - contact)
    if event == "loom":
        return out + _held(out[-1], after, 0.0, rng)
    return out + _held(out[-1], after, JOLT, rng, decay=JOLT_FRAMES)


def write_avi(path: Path, frames: list[np.ndarray], fps: float) -> None:
    tmp = path.with_name(path.stem + ".partial.avi")
    writer = cv2.VideoWriter(str(tmp), cv2.VideoWriter_fourcc(*"MJPG"), fps, (frames[0].shape[1], frames[0].shape[0]))
    if not writer.isOpened():
        raise SystemExit(f"error: {path}: cannot write a Motion-JPEG AVI here")
    for f in frames:
        writer.write(f)
    writer.release()
    tmp.replace(path)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("clips", type=Path, help="a video, or a folder of videos (searched below, as drivex explain does)")
    ap.add_argument("out", type=Path, help="new folder: OUT/<event>/<name>.avi")
    ap.add_argument("--events", default=",".join(EVENTS), help=f"comma-separated, of {', '.join(EVENTS)}")
    ap.add_argument("--seed", type=int, default=0,
                    help="seed of the shakes and the sensor noise (each clip and event draws its own from it)")
    args = ap.parse_args(argv)
    events = [e for e in args.events.split(",") if e]
    if not events or any(e not in EVENTS for e in events):
        ap.error(f"--events: give some of {', '.join(EVENTS)}")
    if not args.clips.exists():
        ap.error(f"{args.clips}: no such file or folder")
    if args.out.exists() and (not args.out.is_dir() or any(args.out.iterdir())):
        ap.error(f"{args.out} exists and is not an empty folder: give a new one")
    try:
        videos = find_videos([args.clips])
    except DrivexError as e:
        ap.error(str(e))
    stems = [v.stem for v in videos]
    if len(set(stems)) < len(stems):
        twice = sorted({n for n in stems if stems.count(n) > 1})
        ap.error(f"several videos named {', '.join(twice)}: OUT/<event>/<name>.avi would hold only one of each")
    for video in videos:
        try:
            frames, fps = read_clip(video)
        except DrivexError as e:  # one unreadable clip is said and skipped
            print(f"skipped {video}: {e}", file=sys.stderr)
            continue
        if len(frames) < 2:
            print(f"skipped {video}: fewer than 2 frames decode", file=sys.stderr)
            continue
        for event in events:
            rng = np.random.default_rng([args.seed, zlib.crc32(f"{video.stem}/{event}".encode())])
            (args.out / event).mkdir(parents=True, exist_ok=True)
            write_avi(args.out / event / f"{video.stem}.avi", with_event(frames, fps, event, rng), fps)
        print(f"{video.name}: {len(frames)} frames at {fps:g} fps -> {', '.join(events)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
