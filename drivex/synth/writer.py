"""Files of one clip in the DADA-2000-small layout (SPEC §1.1), plus drivex's annotation JSON."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from drivex.io.atomic import write_json
from drivex.io.avi import MjpegAviWriter

JPEG_QUALITY = 80
"""JPEG quality of every frame (about 20-30 kB a frame at 792x330)."""


class ClipPaths:
    """Where the files of clip ``<acc>/<vid>`` of a split live under ``root``."""

    def __init__(self, root: Path, split: str, acc: str, vid: str):
        base = Path(root) / split
        self.rgb = base / "rgb_videos" / acc / f"{vid}.avi"
        self.salmap = base / "salmap_videos" / acc / f"{vid}.avi"
        self.coordinate = base / "coordinate" / acc / f"{vid}_coordinate.txt"
        self.annotation = base / "annotations" / acc / f"{vid}.json"


def open_video(path: Path, fps: int, size: tuple[int, int], colour: bool,
               quality: int = JPEG_QUALITY) -> MjpegAviWriter:
    """An MJPG-in-AVI writer (:mod:`drivex.io.avi`): libjpeg-turbo frames in a RIFF AVI, deterministic and
    about twice as fast as OpenCV's FFmpeg MJPG writer. Grayscale frames make the attention video, which
    every reader decodes as three equal channels (``colour`` only documents which one is meant). The
    dashcam video takes its camera's ``quality`` (:mod:`drivex.synth.sensor`)."""
    return MjpegAviWriter(path, fps, size, quality=quality)


def write_coordinates(path: Path, xy: np.ndarray, recorded: np.ndarray) -> None:
    """One "x,y" line per frame (line k+1 = frame k); "0,0" where no fixation is recorded."""
    lines = [f"{int(x)},{int(y)}" if keep else "0,0" for (x, y), keep in zip(xy, recorded, strict=True)]
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


def write_annotation(path: Path, annotation: dict) -> None:
    """The per-clip JSON (hazard boxes as [x1, y1, x2, y2] ints or null per frame)."""
    write_json(path, annotation, indent=None)


def boxes_to_json(boxes: np.ndarray) -> list[list[int] | None]:
    """(T, 4) float boxes with NaN rows -> JSON-ready list."""
    return [None if np.isnan(b[0]) else [int(round(v)) for v in b] for b in boxes]
