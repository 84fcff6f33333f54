"""Checks of a generated benchmark computed from the written files only (what a user can verify)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from drivex.synth.config import SPLITS


def read_split(root: Path, split: str) -> list[tuple[str, int, int, int, int]]:
    """Rows (clip, label, start, end, toa) of ``{split}/{split}.txt``."""
    rows = []
    for line in (Path(root) / split / f"{split}.txt").read_text().splitlines():
        clip, *nums = line.split()
        rows.append((clip, *map(int, nums)))
    return rows  # type: ignore[return-value]


def gaze_on_hazard(root: Path, fps: int = 30, reaction_s: float = 0.5) -> tuple[int, int]:
    """(frames with the fixation inside the hazard box, frames checked) over all accident clips.

    Checked frames: from hazard onset + the longest reaction delay up to (not including) the toa, where
    the hazard box is visible and a fixation is recorded.
    """
    inside = total = 0
    for split in SPLITS:
        for clip, label, _start, _end, toa in read_split(root, split):
            if label != 1:
                continue
            acc, vid = clip.split("/")
            ann = json.loads((Path(root) / split / "annotations" / acc / f"{vid}.json").read_text())
            xy = np.loadtxt(Path(root) / split / "coordinate" / acc / f"{vid}_coordinate.txt", delimiter=",", ndmin=2)
            for t in range(ann["hazard_onset_frame"] + int(round(reaction_s * fps)), toa):
                box = ann["hazard_boxes"][t]
                if box is None or not xy[t].any():
                    continue
                total += 1
                inside += box[0] <= xy[t, 0] <= box[2] and box[1] <= xy[t, 1] <= box[3]
    return inside, total
