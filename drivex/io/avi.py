"""A minimal Motion-JPEG AVI writer: frames JPEG-encoded by OpenCV (libjpeg-turbo), muxed in RIFF AVI.

About twice as fast as OpenCV's FFmpeg MJPG writer at the same size, deterministic (same frames give
the same bytes), and readable by OpenCV/FFmpeg like DADA-2000's own AVIs. Grayscale frames are stored
as grayscale JPEGs, which decoders return as three equal channels.
"""

from __future__ import annotations

import struct
from pathlib import Path

import cv2
import numpy as np

from drivex.errors import VideoError
from drivex.io.atomic import atomic_path

_AVIF_HASINDEX = 0x10
_AVIIF_KEYFRAME = 0x10


def _chunk(fourcc: bytes, data: bytes) -> bytes:
    return fourcc + struct.pack("<I", len(data)) + data + (b"\0" if len(data) % 2 else b"")


def _list(kind: bytes, data: bytes) -> bytes:
    return b"LIST" + struct.pack("<I", len(data) + 4) + kind + data


class MjpegAviWriter:
    """``write(frame)`` BGR (H, W, 3) or gray (H, W) uint8 frames, then ``close()`` (or use ``with``)."""

    def __init__(self, path: str | Path, fps: float, size: tuple[int, int], quality: int = 80):
        self.path, self.fps, self.size, self.quality = Path(path), float(fps), tuple(size), int(quality)
        self.frames: list[bytes] = []

    def write(self, frame: np.ndarray) -> None:
        if frame.shape[1::-1] != self.size:
            raise VideoError(f"{self.path}: frame is {frame.shape[1]}x{frame.shape[0]}, the video {self.size}")
        ok, data = cv2.imencode(".jpg", frame, [cv2.IMWRITE_JPEG_QUALITY, self.quality])
        if not ok:
            raise VideoError(f"{self.path}: JPEG encoding failed")
        self.frames.append(data.tobytes())

    def repeat(self) -> None:
        """Write the previous frame again (as its JPEG bytes: no second encode)."""
        if not self.frames:
            raise VideoError(f"{self.path}: no frame to repeat yet")
        self.frames.append(self.frames[-1])

    def _header(self, largest: int) -> bytes:
        w, h = self.size
        n = len(self.frames)
        rate, scale = (int(round(self.fps * 1000)), 1000)
        avih = struct.pack("<10I4I", int(round(1e6 / self.fps)), int(largest * self.fps), 0, _AVIF_HASINDEX, n, 0,
                           1, largest, w, h, 0, 0, 0, 0)
        strh = struct.pack("<4s4sI2H8I4h", b"vids", b"MJPG", 0, 0, 0, 0, scale, rate, 0, n, largest,
                           0xFFFFFFFF, 0, 0, 0, w, h)
        strf = struct.pack("<IiiHH4sIiiII", 40, w, h, 1, 24, b"MJPG", w * h * 3, 0, 0, 0, 0)
        strl = _list(b"strl", _chunk(b"strh", strh) + _chunk(b"strf", strf))
        return _list(b"hdrl", _chunk(b"avih", avih) + strl)

    def close(self) -> None:
        """Write the file (atomically: a temporary file renamed over ``path``)."""
        largest = max((len(f) for f in self.frames), default=0)
        movi_data, index, offset = [], [], 4  # offsets count from the 'movi' fourcc
        for data in self.frames:
            chunk = _chunk(b"00dc", data)
            index.append(struct.pack("<4sIII", b"00dc", _AVIIF_KEYFRAME, offset, len(data)))
            movi_data.append(chunk)
            offset += len(chunk)
        body = self._header(largest) + _list(b"movi", b"".join(movi_data)) + _chunk(b"idx1", b"".join(index))
        self.path.parent.mkdir(parents=True, exist_ok=True)
        with atomic_path(self.path) as tmp:
            tmp.write_bytes(b"RIFF" + struct.pack("<I", len(body) + 4) + b"AVI " + body)
        self.frames = []

    # cv2.VideoWriter compatibility, so callers can swap writers
    def release(self) -> None:
        self.close()

    def __enter__(self) -> MjpegAviWriter:
        return self

    def __exit__(self, *exc) -> None:
        if exc[0] is None:
            self.close()
