"""Reader for DAD (Chan et al., ACCV 2016; SPEC §1.2).

``ROOT/{training,testing}/{positive,negative}/*.mp4`` (or another video ending, in any case): clips of 100
frames at 20 fps; in positive clips the accident happens at frame 90. DAD has no fixations, so fixation
rewards and metrics are off.
"""

from __future__ import annotations

from pathlib import Path

from drivex.data.clip import Clip, ClipSet, check_offset, phase_fits
from drivex.errors import DataError
from drivex.io.video import VIDEO_SUFFIXES, probe

DAD_TOA_FRAME = 90
DAD_SPLITS = ("training", "testing")
DAD_FOLDERS = {"positive": 1, "negative": 0}


def dad_toa_frame(label: int, frame_count: int, video: Path) -> int:
    """A DAD clip's accident frame (-1 for a negative clip); a positive clip too short to hold it is refused."""
    if label == 0:
        return -1
    if DAD_TOA_FRAME >= frame_count:
        raise DataError(f"positive clip has {frame_count} frames, DAD's accident frame is {DAD_TOA_FRAME}", video)
    return DAD_TOA_FRAME


def dad_clip_label(video: Path) -> int | None:
    """1 / 0 for a video at DAD's ``<split>/positive/`` / ``<split>/negative/``, None for any other path (a
    DADA-layout split, which has ``rgb_videos/``, is not DAD's whatever its category folders are called)."""
    parent = Path(video).absolute().parent
    split = parent.parent
    if split.name not in DAD_SPLITS or (split / "rgb_videos").is_dir():
        return None
    return DAD_FOLDERS.get(parent.name)


class DadDataset(ClipSet):
    """The clips of one DAD split, positives first, each folder in file-name order."""

    name = "dad"

    def __init__(self, root: str | Path, split: str = "training", interval: int = 1, offset: int = 0):
        self.root, self.split, self.interval, self.offset = Path(root), split, interval, offset
        if interval < 1:
            raise DataError(f"frame interval must be >= 1, got {interval}")
        check_offset(offset, interval)
        split_dir = self.root / split
        if not split_dir.is_dir():
            raise DataError(f"DAD split folder '{split}' not found (expected {' or '.join(DAD_SPLITS)})",
                            split_dir)
        self.clips: list[Clip] = []
        for folder, label in DAD_FOLDERS.items():
            videos = [p for p in (split_dir / folder).glob("*") if p.is_file() and p.suffix.lower() in VIDEO_SUFFIXES]
            for video in sorted(videos):
                info = probe(video)
                toa = dad_toa_frame(label, info.frame_count, video)
                if not phase_fits(0, info.frame_count - 1, toa if label == 1 else None, offset):
                    continue
                self.clips.append(Clip(dataset=self.name, split=split, clip_id=f"{folder}/{video.stem}",
                                       label=label, start=offset, end=info.frame_count - 1, toa_frame=toa,
                                       interval=interval, video=info))
        if not self.clips:
            raise DataError(f"no videos directly in positive/ or negative/ (looked for {', '.join(VIDEO_SUFFIXES)})",
                            split_dir)
