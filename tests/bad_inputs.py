"""Builders of bad (and odd but valid) inputs for the bad-input suite: small videos made with OpenCV/numpy.

Every builder writes one file and returns its path. Videos are a few frames of a few pixels unless the
case is about size, so the whole suite stays fast.
"""

from __future__ import annotations

import struct
from pathlib import Path

import cv2
import numpy as np

#: MP4 boxes that hold other boxes, down to the sample table.
_CONTAINERS = {b"moov", b"trak", b"edts", b"mdia", b"minf", b"stbl"}

#: Byte offset of the (version 0, 32-bit) duration field in the payload of the boxes that hold one.
_DURATION_AT = {b"mvhd": 16, b"tkhd": 20, b"mdhd": 16, b"elst": 8}


def moving_frames(n: int, size_wh: tuple[int, int], channels: int = 3, dtype=np.uint8) -> list[np.ndarray]:
    """``n`` frames with a bright square that moves, so a saliency model has something to look at."""
    w, h = size_wh
    top = 255 if dtype == np.uint8 else 65535
    frames = []
    for k in range(n):
        f = np.full((h, w) if channels == 1 else (h, w, channels), top // 5, dtype)
        x = int((w - max(1, w // 4)) * k / max(1, n - 1))
        f[h // 3:h // 3 + max(1, h // 4), x:x + max(1, w // 4)] = top
        frames.append(f)
    return frames


def write_avi(path: Path, n: int = 8, size_wh=(96, 54), fps: float = 6.0, color: bool = True) -> Path:
    """A Motion-JPEG AVI (``n`` may be 0: a container with no frames)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), fps, size_wh, color)
    assert writer.isOpened(), path
    for f in moving_frames(n, size_wh, 3 if color else 1):
        writer.write(f)
    writer.release()
    return path


def write_16bit(path: Path, n: int = 8, size_wh=(96, 54), fps: float = 6.0) -> Path:
    """A one-channel 16-bit FFV1 video in Matroska."""
    writer = cv2.VideoWriter(str(path), cv2.CAP_FFMPEG, cv2.VideoWriter_fourcc(*"FFV1"), fps, size_wh,
                             [cv2.VIDEOWRITER_PROP_DEPTH, cv2.CV_16U, cv2.VIDEOWRITER_PROP_IS_COLOR, 0])
    assert writer.isOpened(), path
    for f in moving_frames(n, size_wh, 1, np.uint16):
        writer.write(f)
    writer.release()
    return path


def write_avi_without_fps(path: Path, n: int = 8, size_wh=(96, 54)) -> Path:
    """An AVI whose headers give no frame rate (dwMicroSecPerFrame, dwRate and dwScale zeroed)."""
    write_avi(path, n, size_wh)
    data = bytearray(path.read_bytes())
    avih = data.find(b"avih")
    data[avih + 8:avih + 12] = b"\0\0\0\0"  # dwMicroSecPerFrame
    strh = data.find(b"strh")
    data[strh + 28:strh + 36] = b"\0" * 8  # dwScale, dwRate
    path.write_bytes(bytes(data))
    return path


def _boxes(data: bytes) -> list[tuple[bytes, bytes]]:
    out, pos = [], 0
    while pos + 8 <= len(data):
        size, kind = struct.unpack(">I4s", data[pos:pos + 8])
        out.append((kind, data[pos + 8:pos + size]))
        pos += size
    return out


def _rewrite(data: bytes, stts: bytes, stretch: float) -> bytes:
    """``data``'s boxes with ``stts`` replaced and every duration multiplied by ``stretch``."""
    parts = []
    for kind, payload in _boxes(data):
        if kind in _CONTAINERS:
            payload = _rewrite(payload, stts, stretch)
        elif kind == b"stts":
            payload = stts
        elif kind in _DURATION_AT and payload[0] == 0:
            at = _DURATION_AT[kind]
            (duration,) = struct.unpack(">I", payload[at:at + 4])
            payload = payload[:at] + struct.pack(">I", round(duration * stretch)) + payload[at + 4:]
        parts.append(struct.pack(">I4s", len(payload) + 8, kind) + payload)
    return b"".join(parts)


def write_vfr_mp4(path: Path, n: int = 12, size_wh=(96, 54)) -> Path:
    """An MP4 whose frames are 1/30 s apart for the first half and 1/5 s apart after (variable frame rate).

    OpenCV writes one ``stts`` entry (constant rate); it is replaced by one entry per frame. The movie
    box comes after the media data, so no chunk offset moves.
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 30.0, size_wh)
    assert writer.isOpened(), path
    for f in moving_frames(n, size_wh):
        writer.write(f)
    writer.release()
    data = path.read_bytes()
    boxes = _boxes(data)
    stts_at = data.find(b"stts")
    _, _, _, count, _, delta = struct.unpack(">I4sIIII", data[stts_at - 4:stts_at + 20])
    assert count == 1, "expected OpenCV's constant-rate stts"
    deltas = [delta] * (n // 2) + [delta * 6] * (n - n // 2)
    stts = struct.pack(">II", 0, len(deltas)) + b"".join(struct.pack(">II", 1, d) for d in deltas)
    assert [k for k, _ in boxes].index(b"moov") > [k for k, _ in boxes].index(b"mdat")
    path.write_bytes(_rewrite(data, stts, sum(deltas) / (delta * n)))
    return path


def write_truncated(path: Path, n: int = 20, size_wh=(96, 54)) -> Path:
    """An AVI cut to half its bytes: the header promises frames the file does not hold."""
    write_avi(path, n, size_wh)
    data = path.read_bytes()
    path.write_bytes(data[:len(data) // 2])
    return path


def bad_videos(folder: Path) -> dict[str, Path]:
    """Every bad video of the suite by case name (all must be refused with one line)."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "empty.mp4").write_bytes(b"")
    (folder / "text.mp4").write_text("this is not a video\n")
    return {
        "empty file": folder / "empty.mp4",
        "text file named .mp4": folder / "text.mp4",
        "zero-frame video": write_avi(folder / "zero.avi", 0),
        "no frame-rate field": write_avi_without_fps(folder / "nofps.avi"),
        "truncated video": write_truncated(folder / "cut.avi"),
    }


def odd_videos(folder: Path) -> dict[str, Path]:
    """Odd but valid videos by case name (must be explained, or refused with one line)."""
    folder.mkdir(parents=True, exist_ok=True)
    return {
        "one-channel video": write_avi(folder / "gray.avi", color=False),
        "16-bit video": write_16bit(folder / "deep.mkv"),
        "16x16 frames": write_avi(folder / "tiny.avi", size_wh=(16, 16)),
        "4K frames": write_avi(folder / "uhd.avi", n=2, size_wh=(3840, 2160)),
        "variable frame rate": write_vfr_mp4(folder / "vfr.mp4"),
    }
