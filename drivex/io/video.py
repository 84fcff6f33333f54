"""Streaming video input on OpenCV.

:class:`VideoReader` yields RGB frames one at a time with their index and time, never holding the
video in memory. It can start at a frame and step by an interval; skipped frames are only *grabbed*
(no colour conversion, no copy), and intra-only codecs (MJPG, as in DADA-2000's AVIs) are seeked.

FFmpeg's own log lines (``[h264 @ 0x...] Invalid NAL unit size``, ``moov atom not found``) are silenced:
every such failure is reported as one :class:`VideoError` or :class:`TruncatedVideoWarning` instead.
"""

from __future__ import annotations

import functools
import os
import warnings
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

# OpenCV reads this once, when its FFmpeg backend starts (the process's first capture or writer), and then
# sets FFmpeg's log level (-8 = AV_LOG_QUIET); OPENCV_LOG_LEVEL=SILENT does not reach FFmpeg's log. It must
# be set before that first use, hence at import. A value the user set (to debug a file) wins.
os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")

import cv2  # noqa: E402
import numpy as np  # noqa: E402

from drivex.errors import TruncatedVideoWarning, VideoError  # noqa: E402
from drivex.io.timing import check_timing  # noqa: E402

#: File name endings taken for videos where a folder is searched (case-insensitive).
VIDEO_SUFFIXES = (".mp4", ".avi", ".mov", ".mkv", ".webm", ".m4v", ".mpg", ".mpeg", ".wmv", ".ts")

#: Codecs whose every frame is a key frame, so seeking is exact and cheap.
_INTRA_ONLY_FOURCCS = {"MJPG", "mjpg", "MJPEG", "jpeg", "PNG ", "png ", "FFV1"}
#: Containers whose frame count OpenCV estimates from the stream's size and rate (MPEG program streams, where it
#: came out 5 to 15 % short): their frames are counted, or the last of them would be left out without a word.
_ESTIMATED_COUNT_SUFFIXES = {".mpg", ".mpeg", ".m2p", ".vob"}


class Frame(NamedTuple):
    """One decoded frame."""

    index: int
    """0-based frame index in the video."""
    time_s: float
    """Presentation time, ``index / fps`` seconds."""
    rgb: np.ndarray
    """(H, W, 3) uint8, RGB order."""


@dataclass(frozen=True)
class VideoInfo:
    """What the container says about a video."""

    path: Path
    width: int
    height: int
    fps: float
    frame_count: int
    fourcc: str

    @property
    def size(self) -> tuple[int, int]:
        """(width, height) in pixels."""
        return self.width, self.height

    @property
    def duration_s(self) -> float:
        return self.frame_count / self.fps if self.fps > 0 else 0.0


def _open(path: Path) -> cv2.VideoCapture:
    if not path.exists():
        raise VideoError(f"{path}: no such video file")
    if path.is_dir():
        raise VideoError(f"{path}: is a folder, not a video file")
    if not os.access(path, os.R_OK):
        raise VideoError(f"{path}: video file is not readable (permissions)")
    if path.stat().st_size == 0:
        raise VideoError(f"{path}: video file is empty")
    cap = cv2.VideoCapture(str(path))
    if not cap.isOpened():
        raise VideoError(f"{path}: cannot decode video (unknown format or corrupt file)")
    return cap


def _fourcc(cap: cv2.VideoCapture) -> str:
    code = int(cap.get(cv2.CAP_PROP_FOURCC))
    return "".join(chr((code >> (8 * i)) & 0xFF) for i in range(4))


def _version(path: Path) -> tuple[int, int]:
    """(modification time in ns, size): what tells one version of a file from the next, in one stat."""
    st = path.stat()
    return st.st_mtime_ns, st.st_size


@functools.lru_cache(maxsize=64)
def _count_frames(path: str, mtime_ns: int, size: int) -> int:
    """Frames the video gives to its end (grabbed, not converted); kept per file version, as `drivex explain`
    probes a video more than once."""
    cap = cv2.VideoCapture(path)
    count = 0
    try:
        while cap.grab():
            count += 1
    finally:
        cap.release()
    return count


def probe(path: str | Path) -> VideoInfo:
    """Read a video's size, frame rate and frame count without decoding it (an MPEG program stream's frames are
    counted, its header only estimates them)."""
    path = Path(path)
    cap = _open(path)
    estimated = path.suffix.lower() in _ESTIMATED_COUNT_SUFFIXES
    try:
        info = VideoInfo(
            path=path,
            width=int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)),
            height=int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT)),
            fps=float(cap.get(cv2.CAP_PROP_FPS)),
            frame_count=(_count_frames(str(path), *_version(path)) if estimated
                         else int(cap.get(cv2.CAP_PROP_FRAME_COUNT))),
            fourcc=_fourcc(cap),
        )
    finally:
        cap.release()
    if info.width <= 0 or info.height <= 0:
        raise VideoError(f"{path}: cannot decode video (no frame size in the container)")
    if info.frame_count <= 0:
        raise VideoError(f"{path}: video has no frames")
    if not np.isfinite(info.fps) or info.fps <= 0:
        raise VideoError(f"{path}: video has no valid frame rate")
    check_timing(path)  # a rate OpenCV guessed, or an average over a variable one, would skew every time
    return info


class VideoReader:
    """Iterate over ``start, start + interval, ...`` frames (``<= stop`` when given) of a video.

    >>> for f in VideoReader("clip.avi", start=10, interval=5):  # doctest: +SKIP
    ...     f.index, f.time_s, f.rgb.shape
    (10, 0.333, (330, 792, 3))

    A file that ends before its container's frame count (truncated) raises :class:`VideoError`
    when iteration reaches the missing frame, naming the file and the frame. With ``partial_ok`` it
    ends the iteration there instead, with one :class:`TruncatedVideoWarning` saying how many frames
    decoded (dashcams lose the end of a file when power is cut); a file whose first wanted frame does
    not decode still raises.
    """

    def __init__(self, path: str | Path, start: int = 0, interval: int = 1, stop: int | None = None,
                 partial_ok: bool = False):
        self.info = probe(path)
        self.path = self.info.path
        if interval < 1:
            raise VideoError(f"{self.path}: frame interval must be >= 1, got {interval}")
        last = self.info.frame_count - 1
        if not 0 <= start <= last:
            raise VideoError(f"{self.path}: start frame {start} is outside the video's frames 0..{last}")
        if stop is not None and not start <= stop <= last:
            raise VideoError(f"{self.path}: last frame {stop} is outside the video's frames {start}..{last}")
        self.start, self.interval, self.partial_ok = start, interval, partial_ok
        self.stop = last if stop is None else stop

    @property
    def indices(self) -> range:
        """Indices of the frames this reader yields."""
        return range(self.start, self.stop + 1, self.interval)

    def __len__(self) -> int:
        return len(self.indices)

    def __iter__(self) -> Iterator[Frame]:
        frames = _decode(self.info, self.indices)
        if not self.partial_ok:
            return frames
        return _until_truncated(self.info, frames)


def _until_truncated(info: VideoInfo, frames: Iterator[Frame]) -> Iterator[Frame]:
    """``frames`` up to the first that does not decode, then one warning (or the error if none decoded)."""
    yielded = False
    try:
        for frame in frames:
            yielded = True
            yield frame
    except _Truncated as e:
        if not yielded:
            raise
        warnings.warn(TruncatedVideoWarning(
            f"{info.path}: only {e.index} of the {info.frame_count} frames its header promises decode "
            f"(the end of the file is damaged); using frames up to {e.index - 1}", decoded=e.index), stacklevel=2)


class _Truncated(VideoError):
    """The frame at ``index`` (and so every later one) does not decode."""

    def __init__(self, info: VideoInfo, index: int):
        super().__init__(
            f"{info.path}: video is truncated or corrupt: cannot decode frame {index} of {info.frame_count}")
        self.index = index


def _decode(info: VideoInfo, indices: range | list[int]) -> Iterator[Frame]:
    """Decode the frames at increasing ``indices``; skipped frames are seeked or only grabbed."""
    cap = _open(info.path)
    seekable = info.fourcc in _INTRA_ONLY_FOURCCS
    pos = decoded = 0  # next frame the capture gives; frames known to decode
    try:
        for index in indices:
            if seekable and index - pos > 1:
                cap.set(cv2.CAP_PROP_POS_FRAMES, index)
                pos = index
            while pos < index:  # grab without converting: a cheap skip for inter-coded video
                if not cap.grab():
                    raise _Truncated(info, pos)
                pos += 1
            ok, bgr = cap.read()
            if not ok or bgr is None:
                raise _Truncated(info, _first_bad(cap, decoded, index) if seekable else index)
            pos = decoded = index + 1
            yield Frame(index, index / info.fps, cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB))
    finally:
        cap.release()


def _first_bad(cap: cv2.VideoCapture, decoded: int, failed: int) -> int:
    """The first frame in ``decoded..failed`` that does not decode, after a seek jumped over them."""
    cap.set(cv2.CAP_PROP_POS_FRAMES, decoded)
    while decoded < failed and cap.grab():
        decoded += 1
    return decoded


def read_frames(path: str | Path, indices: list[int] | range) -> Iterator[Frame]:
    """Yield the frames at the given increasing ``indices``."""
    indices = list(indices)
    if not indices:
        return
    if any(b <= a for a, b in zip(indices, indices[1:], strict=False)):
        raise ValueError("frame indices must be strictly increasing")
    reader = VideoReader(path, start=indices[0], stop=indices[-1])  # validates the range
    yield from _decode(reader.info, indices)
