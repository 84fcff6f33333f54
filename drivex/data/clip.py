"""A clip: one annotated stretch of a dashcam video, sampled every ``interval`` frames.

Readers (:mod:`drivex.data.dada`, :mod:`drivex.data.dad`) produce :class:`Clip` objects that hold
paths and annotations only; frames and attention maps are decoded on demand, and only the sampled
frames are decoded.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, replace
from functools import cached_property
from pathlib import Path

import cv2
import numpy as np

from drivex.data.preprocess import Letterbox, crop_to_aspect, has_fixation, mirror_box
from drivex.errors import DataError
from drivex.io.video import Frame, VideoInfo, read_frames


def check_offset(offset: int, interval: int) -> None:
    """A sampling phase must lie in ``[0, interval)``: larger offsets repeat a phase with a frame fewer."""
    if not 0 <= offset < interval:
        raise DataError(f"frame offset must lie in [0, {interval - 1}] for interval {interval}, got {offset}")


def phase_fits(start: int, end: int, toa: int | None, offset: int) -> bool:
    """Whether a clip can start ``offset`` frames later: not past its end nor, for an accident (``toa``
    its first frame), past the accident."""
    shifted = start + offset
    return shifted <= end and (toa is None or shifted <= toa)


@dataclass(frozen=True)
class Clip:
    """One clip. Frame indices are 0-based and inclusive; steps are sampled frames.

    ``fixations`` are (T, 2) source-video pixels per step ((0, 0) = none), or None when the dataset
    has no fixations (DAD).
    """

    dataset: str
    """Reader that produced it: "dada" or "dad"."""
    split: str
    clip_id: str
    """"acc/vid" for DADA, "positive/000123" for DAD."""
    label: int
    """1 accident, 0 none."""
    start: int
    end: int
    toa_frame: int
    """Frame where the accident begins, -1 if none."""
    interval: int
    video: VideoInfo
    fixations: np.ndarray | None = None
    salmap_path: Path | None = None
    annotation_path: Path | None = None
    source_line: int | None = None
    """Line of the phase file this clip came from (1-based), for error messages."""
    mirrored: bool = False
    """The clip as seen in a mirror (a training augmentation, :meth:`mirror`): its frames, attention maps
    and hazard boxes are flipped left-right as they are read, and ``fixations`` hold the flipped points."""

    def mirror(self) -> Clip:
        """The same clip flipped left-right (and a mirrored clip's mirror is the clip): the same event with
        the traffic on the other side. Fixations move to ``width - x``; none stays none."""
        fix = self.fixations
        if fix is not None:
            fix = np.array(fix, dtype=np.float64, copy=True)
            seen = has_fixation(fix)
            # a point on the right edge would land on x = 0, which reads as "no fixation"
            fix[seen, 0] = np.clip(self.video_size[0] - fix[seen, 0], 1.0, self.video_size[0])
        return replace(self, mirrored=not self.mirrored, fixations=fix)

    # -- sampling --------------------------------------------------------------------------------
    @property
    def frame_indices(self) -> range:
        """Video frame of each step: start, start + interval, ..., <= end."""
        return range(self.start, self.end + 1, self.interval)

    @property
    def num_steps(self) -> int:
        return len(self.frame_indices)

    @property
    def fps(self) -> float:
        """Frame rate of the video."""
        return self.video.fps

    @property
    def step_fps(self) -> float:
        """Steps per second: video fps / interval."""
        return self.video.fps / self.interval

    @property
    def toa_step(self) -> int:
        """Step at which the accident begins, ``(toa - start) // interval``; -1 if none."""
        return (self.toa_frame - self.start) // self.interval if self.label == 1 and self.toa_frame >= 0 else -1

    @property
    def toa_s(self) -> float:
        """Accident time in seconds of step time (``toa_step / step_fps``); DRIVE's -1/fps convention
        (one step before the start) for non-accident clips."""
        return self.toa_step / self.step_fps if self.toa_step >= 0 else -1.0 / self.step_fps

    @property
    def distinct_step(self) -> int | None:
        """First step whose frame is at or after the synthetic annotation's ``distinct_frame`` (from there an
        accident and its near-miss twin move apart: ``drivex oracle``'s committed and aborted phases); None
        where the annotation does not give it."""
        frame = (self.annotation or {}).get("distinct_frame")
        return None if frame is None else max(0, -(-(int(frame) - self.start) // self.interval))

    @property
    def committed_s(self) -> float:
        """Step time (s) of the first step from which this accident can no longer turn out a near miss
        (:attr:`distinct_step`). 0 where that is not known (a non-accident clip, or data without the
        annotation, e.g. DADA-2000 or DAD)."""
        step = self.distinct_step if self.label == 1 else None
        return 0.0 if step is None else step / self.step_fps

    @property
    def video_size(self) -> tuple[int, int]:
        """(width, height) of the source video."""
        return self.video.size

    # -- content ---------------------------------------------------------------------------------
    def frames(self) -> Iterator[Frame]:
        """Decode the sampled frames (RGB uint8), one at a time, as the clip shows them (:meth:`read`)."""
        return self.read(self.frame_indices)

    def read(self, indices: Sequence[int]) -> Iterator[Frame]:
        """Decode the video's frames ``indices`` (RGB uint8), one at a time, flipped left-right for a
        mirrored clip."""
        frames = read_frames(self.video.path, indices)
        return (f._replace(rgb=np.ascontiguousarray(f.rgb[:, ::-1])) for f in frames) if self.mirrored else frames

    def letterbox(self, input_hw: tuple[int, int], aspect_hw: tuple[int, int] | None = None) -> Letterbox:
        """The geometry that fits this clip's video into an (H, W) model input; with ``aspect_hw`` a video of
        another aspect ratio is cut, centred, to that one first (:func:`crop_to_aspect`)."""
        width, height = self.video_size
        crop = None if aspect_hw is None else crop_to_aspect(height, width, aspect_hw)
        return Letterbox(height, width, *input_hw, crop=crop)

    def letterboxed_frames(self, letterbox: Letterbox) -> np.ndarray:
        """(T, H, W, 3) uint8: every sampled frame decoded and fitted into the input by ``letterbox``."""
        return np.stack([letterbox.pad_image(f.rgb) for f in self.frames()])

    def fixations_input(self, letterbox: Letterbox) -> np.ndarray | None:
        """(T, 2) fixations in model-input pixels, (0, 0) = none."""
        return None if self.fixations is None else letterbox.to_input(self.fixations)

    @property
    def has_fixation(self) -> np.ndarray:
        """(T,) bool: steps with a ground-truth fixation."""
        if self.fixations is None:
            return np.zeros(self.num_steps, dtype=bool)
        return has_fixation(self.fixations)

    def attention_maps(self, size_hw: tuple[int, int] | None = None) -> np.ndarray:
        """(T, h, w) float32 in [0, 1]: the driver-attention video at the sampled frames.

        ``size_hw`` resizes each map (area interpolation); by default the video's own size.
        """
        if self.salmap_path is None:
            raise DataError("this clip has no attention maps (salmap_videos)", self.video.path)
        maps = []
        for frame in read_frames(self.salmap_path, self.frame_indices):
            gray = frame.rgb.max(axis=2) if frame.rgb.ndim == 3 else frame.rgb
            if size_hw is not None:
                gray = cv2.resize(gray, (size_hw[1], size_hw[0]), interpolation=cv2.INTER_AREA)
            maps.append(gray.astype(np.float32) / 255.0)
        maps = np.stack(maps)
        return np.ascontiguousarray(maps[:, :, ::-1]) if self.mirrored else maps

    @cached_property
    def annotation(self) -> dict | None:
        """The synthetic benchmark's per-clip annotation (scenario, hazard boxes), if present."""
        if self.annotation_path is None or not self.annotation_path.exists():
            return None
        try:
            return json.loads(self.annotation_path.read_text())
        except (OSError, json.JSONDecodeError) as e:
            raise DataError(f"cannot read annotation: {e}", self.annotation_path) from None

    def hazard_boxes(self) -> list[tuple[float, float, float, float] | None] | None:
        """Hazard box per *step* in video pixels (None where not visible), or None without annotation."""
        ann = self.annotation
        if ann is None or "hazard_boxes" not in ann:
            return None
        boxes, width = ann["hazard_boxes"], self.video_size[0]

        def step_box(b):
            if b is None or not self.mirrored:
                return None if b is None else tuple(b)
            return mirror_box(b, width)

        frames = self.frame_indices
        if not isinstance(boxes, list) or (len(frames) and len(boxes) <= max(frames)):
            count = len(boxes) if isinstance(boxes, list) else type(boxes).__name__
            raise DataError(f"hazard_boxes holds {count} entries, and the clip's steps read frames up to "
                            f"{max(frames) if len(frames) else 0}: one entry per video frame", self.annotation_path)
        for i in frames:
            b = boxes[i]
            if b is not None and not (isinstance(b, list) and len(b) == 4
                                      and all(isinstance(v, int | float) and math.isfinite(v) for v in b)):
                raise DataError(f"hazard_boxes[{i}] is {b!r}, not null or [x0, y0, x1, y1]", self.annotation_path)
        return [step_box(boxes[i]) for i in frames]


def check_hazard_boxes(clips: Sequence[Clip]) -> None:
    """Read every clip's hazard boxes, so that an annotation that does not cover its clip fails now (a
    :class:`DataError` naming it) rather than after the work."""
    for clip in clips:
        clip.hazard_boxes()


class ClipSet:
    """A dataset split: its clips in a list, indexable and iterable (readers fill ``self.clips``)."""

    clips: list[Clip]

    def __len__(self) -> int:
        return len(self.clips)

    def __getitem__(self, i: int) -> Clip:
        return self.clips[i]

    def __iter__(self) -> Iterator[Clip]:
        return iter(self.clips)
