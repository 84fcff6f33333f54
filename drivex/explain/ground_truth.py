"""Ground truth for an explained video, from a DADA-layout clip or a DAD clip.

``--annotations`` names a DADA-layout clip either as ``ROOT/<split>/<acc>/<vid>`` (the way DADA-2000 users
name clips) or by one of its files: its rgb or salmap video, its coordinate file, or drivex's annotation
JSON. What is found is used: the time of accident from the phase file, human fixations from the
coordinate file, hazard boxes from the synthetic benchmark's annotation. A DAD clip is named by its video,
``ROOT/<split>/positive/<name>.mp4`` or ``.../negative/...``: its label, and for a positive clip DAD's
accident frame (DAD has no fixations or boxes).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from drivex.data.dad import dad_clip_label, dad_toa_frame
from drivex.data.dada import SPLITS, parse_phase_file, read_coordinates
from drivex.errors import DataError
from drivex.explain.records import GroundTruth


@dataclass(frozen=True)
class ClipAnnotations:
    """Per-video-frame ground truth of one clip (frame-indexed, not step-indexed)."""

    label: int | None
    toa_frame: int | None
    fixations: np.ndarray | None
    """(frames, 2) video pixels, (0, 0) = none."""
    hazard_boxes: list | None
    """One [x1, y1, x2, y2] or None per video frame."""

    def ground_truth(self, fps: float) -> GroundTruth:
        toa_s = self.toa_frame / fps if self.toa_frame is not None and self.toa_frame >= 0 else None
        return GroundTruth(toa_s=toa_s, label=self.label)

    def fixation_at(self, frame: int) -> tuple[float, float] | None:
        if self.fixations is None or frame >= len(self.fixations):
            return None
        x, y = self.fixations[frame]
        return (float(x), float(y)) if x > 0 and y > 0 else None

    def box_at(self, frame: int) -> tuple[float, float, float, float] | None:
        if self.hazard_boxes is None or frame >= len(self.hazard_boxes) or self.hazard_boxes[frame] is None:
            return None
        return tuple(float(v) for v in self.hazard_boxes[frame])


_CLIP_FOLDERS = ("rgb_videos", "salmap_videos", "focus_videos", "coordinate", "annotations")


def _require_same_video(own: Path | None, video: Path, clip_id: str) -> None:
    """``own`` (the clip's own video, None when the layout lacks it) and ``video`` must be the same footage."""
    from drivex.io.video import probe

    if own is None or own.resolve() == video.resolve():
        return
    mine, theirs = probe(own), probe(video)
    same = (mine.frame_count == theirs.frame_count and (mine.width, mine.height) == (theirs.width, theirs.height)
            and abs(mine.fps - theirs.fps) < 0.01)
    if not same:
        def what(i):
            return f"{i.frame_count} frames of {i.width}x{i.height} at {i.fps:g} fps"
        raise DataError(f"the annotations are clip {clip_id}'s ({what(mine)}), not this video's ({what(theirs)})",
                        video)


def _locate(path: Path) -> tuple[Path, str, str]:
    """(split folder, acc, vid) of a clip named by ``ROOT/split/acc/vid`` or by one of its files."""
    parts = path.parts
    for i, part in enumerate(parts):
        if part in SPLITS and len(parts) > i + 2:
            split_dir = Path(*parts[: i + 1])
            rest = parts[i + 1:]
            if rest[0] in _CLIP_FOLDERS and len(rest) == 3:
                acc, name = rest[1], rest[2]
                vid = Path(name).stem.removesuffix("_coordinate")
                return split_dir, acc, vid
            if len(rest) == 2:
                return split_dir, rest[0], Path(rest[1]).stem
    if not path.exists():
        raise DataError("no such file or folder", path)
    raise DataError("cannot tell which DADA clip this is: expected ROOT/<split>/<acc>/<vid> or one of the clip's "
                    "files (rgb_videos/<acc>/<vid>.avi, coordinate/<acc>/<vid>_coordinate.txt, ...)", path)


def load_clip_annotations(path: str | Path, video: str | Path | None = None) -> ClipAnnotations:
    """Read whatever ground truth the DADA layout holds for the clip named by ``path``.

    Given the ``video`` it is to annotate, the clip's own video (when the layout has it) must have the same
    frame count, frame rate and size: the annotations of another clip would put every time and point wrong."""
    if dad_clip_label(Path(path)) is not None:
        return _dad_annotations(Path(path), video)
    split_dir, acc, vid = _locate(Path(path))
    clip_id = f"{acc}/{vid}"
    if video is not None:
        folder = split_dir / "rgb_videos" / acc
        own = sorted(folder.glob(f"{vid}.*")) if folder.is_dir() else []
        _require_same_video(own[0] if own else None, Path(video), clip_id)
    label, toa = None, None
    phase = split_dir / f"{split_dir.name}.txt"
    if phase.exists():
        for line in parse_phase_file(phase):
            if line.clip_id == clip_id:
                label, toa = line.label, line.toa
                break
    coord = split_dir / "coordinate" / acc / f"{vid}_coordinate.txt"
    fixations = None
    if coord.exists():
        n = len([r for r in coord.read_text().splitlines() if r.strip()])
        fixations = read_coordinates(coord, n)
    boxes = None
    ann = split_dir / "annotations" / acc / f"{vid}.json"
    if ann.exists():
        try:
            data = json.loads(ann.read_text())
        except json.JSONDecodeError as e:
            raise DataError(f"not valid JSON ({e.msg})", ann, e.lineno) from None
        boxes = data.get("hazard_boxes")
        if label is None:
            label = data.get("label")
            toa = data.get("toa_frame")
    if label is None and fixations is None and boxes is None:
        raise DataError(f"no ground truth found for clip {clip_id} (no phase line, coordinates or annotation)",
                        path)
    return ClipAnnotations(label=label, toa_frame=toa if toa is not None and toa >= 0 else None,
                           fixations=fixations, hazard_boxes=boxes)


def _dad_annotations(path: Path, video: str | Path | None) -> ClipAnnotations:
    """A DAD clip named by its video (``ROOT/<split>/positive/<name>.mp4``, or without the ending)."""
    from drivex.io.video import VIDEO_SUFFIXES, probe

    if path.is_file():
        if path.suffix.lower() not in VIDEO_SUFFIXES:
            raise DataError("not a video: a DAD clip's ground truth is the folder it is in, give the clip's video",
                            path)
        own = path
    else:
        named = [p for p in sorted(path.parent.glob(f"{path.name}.*")) if p.suffix.lower() in VIDEO_SUFFIXES]
        if len(named) != 1:
            raise DataError("no video of this name in the DAD folder (a DAD clip's ground truth is the folder it "
                            "is in: give the clip's video)" if not named else
                            f"{len(named)} videos of this name ({', '.join(p.name for p in named)}): give one", path)
        own = named[0]
    if video is not None:
        _require_same_video(own, Path(video), f"{own.parent.name}/{own.stem}")
    label = dad_clip_label(own)
    toa = dad_toa_frame(label, probe(own).frame_count, own)
    return ClipAnnotations(label=label, toa_frame=toa if toa >= 0 else None, fixations=None, hazard_boxes=None)
