"""A hand-made DADA-2000 layout for tests: tiny videos whose frames encode their own index.

Frame k of every video is filled with grey level ``8 * k`` (mod 256) and its coordinate line k+1 is
``"<10 + k>,<20 + k>"``, so a test can check which frame and which fixation a reader paired.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np


def write_video(path: Path, n_frames: int, size_wh=(64, 32), fps: float = 30.0, value=lambda k: 8 * k % 256):
    path.parent.mkdir(parents=True, exist_ok=True)
    w, h = size_wh
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), fps, (w, h))
    assert writer.isOpened()
    for k in range(n_frames):
        writer.write(np.full((h, w, 3), value(k), np.uint8))
    writer.release()


def read_all_frames(path: Path) -> list[np.ndarray]:
    """Every BGR frame OpenCV decodes from ``path``."""
    cap, frames = cv2.VideoCapture(str(path)), []
    while True:
        ok, img = cap.read()
        if not ok:
            return frames
        frames.append(img)


def make_dada(root: Path, lines_by_split: dict[str, list[str]] | None = None, n_frames: int = 30,
              size_wh=(64, 32), salmaps: bool = True) -> Path:
    """Write a DADA layout with one video per distinct ``acc/vid`` in the phase lines."""
    lines_by_split = lines_by_split or {
        "training": ["1/001 1 0 29 20", "1/001 1 5 29 20", "2/003 0 0 24 -1"],
        "testing": ["1/002 1 2 27 15"],
    }
    for split, lines in lines_by_split.items():
        split_dir = root / split
        split_dir.mkdir(parents=True, exist_ok=True)
        (split_dir / f"{split}.txt").write_text("\n".join(lines) + "\n")
        for clip_id in {ln.split()[0] for ln in lines}:
            acc, vid = clip_id.split("/")
            write_video(split_dir / "rgb_videos" / acc / f"{vid}.avi", n_frames, size_wh)
            if salmaps:
                write_video(split_dir / "salmap_videos" / acc / f"{vid}.avi", n_frames, size_wh,
                            value=lambda k: 255 if k % 2 else 0)
            coord = split_dir / "coordinate" / acc / f"{vid}_coordinate.txt"
            coord.parent.mkdir(parents=True, exist_ok=True)
            coord.write_text("".join(f"{10 + k},{20 + k}\n" if k % 7 else "0,0\n" for k in range(n_frames)))
    return root
