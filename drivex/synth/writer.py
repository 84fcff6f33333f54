"""Files of one clip in the DADA-2000-small layout (SPEC §1.1), plus drivex's annotation JSON."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from drivex.errors import VideoError
from drivex.io.atomic import write_json

FOURCC = cv2.VideoWriter_fourcc(*"MJPG")
BITS_PER_PIXEL = 11.5
"""Target bitrate per pixel and second: 3 Mbit/s at 792x330 (about 13 kB a frame, sharp enough, and the
encoder works half as hard as at FFmpeg's default quality)."""


class ClipPaths:
    """Where the files of clip ``<acc>/<vid>`` of a split live under ``root``."""

    def __init__(self, root: Path, split: str, acc: str, vid: str):
        base = Path(root) / split
        self.rgb = base / "rgb_videos" / acc / f"{vid}.avi"
        self.salmap = base / "salmap_videos" / acc / f"{vid}.avi"
        self.coordinate = base / "coordinate" / acc / f"{vid}_coordinate.txt"
        self.annotation = base / "annotations" / acc / f"{vid}.json"


def open_video(path: Path, fps: int, size: tuple[int, int], colour: bool) -> cv2.VideoWriter:
    """An MJPG-in-AVI writer. FFmpeg's MJPG encoder is deterministic (same frames -> same bytes) and
    about twice as fast as OpenCV's built-in one; a grayscale writer makes the attention video, which
    every reader decodes as three equal channels."""
    path.parent.mkdir(parents=True, exist_ok=True)
    params = [cv2.VIDEOWRITER_PROP_IS_COLOR, int(colour),
              cv2.VIDEOWRITER_PROP_BITRATE, int(BITS_PER_PIXEL * size[0] * size[1])]
    writer = cv2.VideoWriter(str(path), cv2.CAP_FFMPEG, FOURCC, float(fps), size, params)
    if not writer.isOpened():
        raise VideoError(f"cannot open an MJPG video writer for {path} (OpenCV built without FFmpeg?)")
    return writer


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
